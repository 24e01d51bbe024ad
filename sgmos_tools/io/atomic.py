"""Atomic file writes: write to a temporary name in the same folder, then rename, so no reader ever sees a
half-written file and an interrupted job leaves nothing that looks complete."""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import IO

import numpy as np


def _current_umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


_UMASK = _current_umask()


@contextlib.contextmanager
def atomic_path(path: str | Path, suffix: str = ".tmp") -> Iterator[Path]:
    """A temporary file name beside ``path`` for writers that need a name (Open3D picks the format by
    ``suffix``); on success it is renamed to ``path``, on error removed."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix, dir=path.parent)
    os.fchmod(fd, 0o666 & ~_UMASK)  # mkstemp creates 0600; outputs get the usual permissions
    os.close(fd)
    tmp = Path(name)
    try:
        yield tmp
        tmp.replace(path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def discard_partial(folder: str | Path, names: Iterable[str], suffix: str = ".tmp") -> int:
    """Remove the temporaries that an interrupted `atomic_path` left in ``folder`` for the files ``names``, and
    return how many; a process killed while writing leaves its ``.NAME.XXXXXXXX.tmp`` behind. A resumed task
    calls this for the files it is about to write, which no other task writes, so another task's live
    temporaries are never touched."""
    folder = Path(folder)
    wanted = set(names)
    if not wanted or not folder.is_dir():
        return 0
    removed = 0
    with os.scandir(folder) as entries:
        for entry in entries:
            name = entry.name
            if not (name.startswith(".") and name.endswith(suffix)):
                continue
            # mkstemp's random part has no dots: what is left before it is the final name
            final = name[1 : len(name) - len(suffix)].rpartition(".")[0]
            if final in wanted:
                Path(entry.path).unlink(missing_ok=True)
                removed += 1
    return removed


@contextlib.contextmanager
def atomic_open(path: str | Path, mode: str = "wb") -> Iterator[IO]:
    """Open a temporary file beside ``path``; on success it is renamed to ``path``, on error removed."""
    with atomic_path(path) as tmp, tmp.open(mode) as f:
        yield f
        f.flush()


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    with atomic_open(path, "wb") as f:
        f.write(data)


def atomic_write_text(path: str | Path, text: str) -> None:
    with atomic_open(path, "w") as f:
        f.write(text)


def atomic_save_npy(path: str | Path, array: np.ndarray) -> None:
    """np.save through a temporary name (the .npy header makes the file memory-mappable)."""
    with atomic_open(path, "wb") as f:
        np.save(f, np.ascontiguousarray(array), allow_pickle=False)
