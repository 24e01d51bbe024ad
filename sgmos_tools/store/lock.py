"""One writer at a time per store: an OS file lock (``flock``) on ``STORE/writer.lock``.

The kernel drops the lock when the holder's process dies, so kill -9 leaves no stale lock to clean up; the file
stays behind, empty or holding a dead pid, and means nothing without the lock. The holder writes its pid and what
it runs into the file so that a second writer can say who holds it. Readers never take the lock: a store being
resumed is still readable (every finished file is written atomically).

Locks are re-entrant within a process (``run`` preprocesses and then segments the same store): a per-process
count per store, the OS lock released when the last holder releases it.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import os
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import IO

from ..errors import StoreError, StoreLockedError

LOCK_FILE = "writer.lock"

_held: dict[Path, tuple[IO[str], int]] = {}
_guard = threading.Lock()


def _holder(path: Path) -> tuple[int | None, str]:
    """(pid, what) the lock file names, as far as it can be read."""
    try:
        text = path.read_text().strip()
    except (OSError, UnicodeDecodeError):
        return None, ""
    pid, _, what = text.partition(" ")
    return (int(pid) if pid.isdigit() else None), what


class StoreLock:
    """A held writer lock on a store; :meth:`release` (or the end of a ``with`` block) lets it go."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self._released = False

    def release(self) -> None:
        """Let the lock go (once); the OS lock is dropped when this process holds it no more."""
        if self._released:
            return
        self._released = True
        with _guard:
            f, count = _held[self.root]
            if count > 1:
                _held[self.root] = (f, count - 1)
                return
            del _held[self.root]
            with contextlib.suppress(OSError):
                f.seek(0)
                f.truncate()
                f.flush()
            f.close()  # drops the flock

    def __enter__(self) -> StoreLock:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


def acquire(root: str | Path, what: str, *, wait: float = 0.0) -> StoreLock:
    """Take the writer lock of store folder ``root`` (created when missing) for ``what`` (e.g. 'preprocess');
    waits up to ``wait`` seconds for another holder, then raises :class:`StoreLockedError` naming its pid.
    A folder this process cannot write raises :class:`StoreError` (a read-only store)."""
    root = Path(root).resolve()
    with _guard:
        if root in _held:
            f, count = _held[root]
            _held[root] = (f, count + 1)
            return StoreLock(root)
        try:
            root.mkdir(parents=True, exist_ok=True)
            f = (root / LOCK_FILE).open("a+")
        except PermissionError:
            raise StoreError(
                root, "is read-only: cannot take its writer lock (write it from an account that may)"
            ) from None
        except OSError as e:
            if e.errno == errno.EROFS:
                raise StoreError(root, "is on a read-only file system: cannot write it") from None
            raise StoreError(root, f"cannot take its writer lock ({e.strerror})") from None
        deadline = time.monotonic() + max(wait, 0.0)
        while True:
            try:
                fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if time.monotonic() >= deadline:
                    f.close()
                    pid, other = _holder(root / LOCK_FILE)
                    who = f"process {pid}" if pid is not None else "another process"
                    doing = f" ({other})" if other else ""
                    raise StoreLockedError(
                        root,
                        f"is being written by {who}{doing}; wait for it to finish (or stop it) and run this again",
                        pid,
                    ) from None
                time.sleep(0.2)
        with contextlib.suppress(OSError):
            f.seek(0)
            f.truncate()
            f.write(f"{os.getpid()} {what}\n")
            f.flush()
        _held[root] = (f, 1)
        return StoreLock(root)


@contextlib.contextmanager
def store_lock(root: str | Path, what: str, *, wait: float = 0.0) -> Iterator[StoreLock]:
    """``with store_lock(store, 'segment'):`` holds the writer lock for the block (see :func:`acquire`)."""
    lock = acquire(root, what, wait=wait)
    try:
        yield lock
    finally:
        lock.release()


def writes_into(store_root: str | Path, out: str | Path | None) -> Path:
    """The folder whose lock a writer of ``out`` (None: the store's own predictions/) takes: the store's when
    ``out`` lies inside it, else ``out`` itself (a read-only shared store can still be segmented elsewhere)."""
    root = Path(store_root)
    if out is None:
        return root
    out = Path(out)
    return root if out.resolve().is_relative_to(root.resolve()) else out


def holder(root: str | Path) -> int | None:
    """The pid of the process writing store ``root`` now, or None when no process holds its lock."""
    path = Path(root) / LOCK_FILE
    try:
        f = path.open("r")
    except OSError:
        return None
    with f:
        try:
            fcntl.flock(f.fileno(), fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            return _holder(path)[0] or -1
        fcntl.flock(f.fileno(), fcntl.LOCK_UN)
    return None
