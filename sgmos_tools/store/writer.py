"""Writing a store scan by scan (:class:`StoreWriter`): atomic files, the range image last, resumable.

The writer holds the store's writer lock (lock.py) from construction to :meth:`StoreWriter.finalize`, records the
size and digest of every file it writes (files.py, ``digests.jsonl``), and on a resumed run re-checks the files of
each scan it would skip (:meth:`StoreWriter.is_done`), so that damaged ones are written again.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import StoreError
from ..io.atomic import atomic_write_text
from ..io.kitti import write_poses
from ..io.tum import write_tum
from ..sensors.model import Sensor
from ..version import __version__
from .files import (
    ALGORITHM,
    DIGEST_FILE,
    DigestJournal,
    Record,
    npy_bytes,
    problem,
    read_digests,
    scan_expect,
    scan_file,
)
from .lock import LOCK_FILE, acquire
from .manifest import MANIFEST, STORE_FORMAT, STORE_VERSION, params_digest, read_manifest
from .reader import SequenceStore

SCAN_KINDS = ("points", "raw_points", "labels", "point_times", "pixels", "index", "range")  # the order written


def _write_error(path: Path, e: OSError) -> StoreError:
    """A failed write (disk full, file size limit, read-only) as one line naming the file."""
    where = e.filename or path
    return StoreError(where, f"cannot write ({e.strerror or e}); free space or fix permissions and run it again")


@dataclass
class ScanRecord:
    name: str
    points: int


class StoreWriter:
    """Writes a store scan by scan; refuses a store made with other parameters unless ``force``; resumes."""

    def __init__(
        self,
        root: str | Path,
        *,
        sensor: Sensor,
        params: dict[str, Any],
        force: bool = False,
        points_ref: str | None = None,
    ) -> None:
        self.root = Path(root)
        self.sensor = sensor
        self.params = {"sensor": sensor.to_dict(), **params}
        self.digest = params_digest(self.params)
        self.points_ref = points_ref
        self.resumed = False
        self._carry: dict[str, Any] = {}  # manifest entries of later passes that a resumed run keeps
        self.repaired: list[tuple[str, str, str]] = []  # (scan, file, problem) of damaged scans written again
        self._journal = DigestJournal(self.root)
        self._records: dict[str, Record] = {}  # as recorded before this run: what is_done checks scans against
        if self.root.exists() and not self.root.is_dir():
            raise StoreError(self.root, "output exists and is not a folder")
        if not force and self._foreign():  # refused before the lock file is put into someone's folder
            raise StoreError(self.root, "output folder is not empty and holds no store; use --force or another --out")
        self._lock = acquire(self.root, "preprocess")
        try:
            self._prepare(force)
        except BaseException:
            self._lock.release()
            raise

    def _foreign(self) -> bool:
        """Whether ``root`` is a folder holding files but no store."""
        root = self.root
        return root.is_dir() and not (root / MANIFEST).exists() and any(p.name != LOCK_FILE for p in root.iterdir())

    def close(self) -> None:
        """Let the store's writer lock go (finalize does; call it when giving up on a store before that)."""
        self._lock.release()

    def _prepare(self, force: bool) -> None:
        root = self.root
        old: dict[str, Any] = {}
        if (root / MANIFEST).exists():
            try:
                old = read_manifest(root)
                same = old.get("params_digest") == self.digest
                why = "was written with other parameters"
            except StoreError as e:
                same, why = False, str(e).split(": ", 1)[-1]
            if not same:
                if not force:
                    raise StoreError(root, f"existing store {why}; use --force to overwrite it")
                self._wipe()
            else:
                self.resumed = True
                self._carry = {k: old[k] for k in ("residuals",) if k in old}
        elif force and root.is_dir():
            self._wipe()
        root.mkdir(parents=True, exist_ok=True)
        if self.resumed:
            got = read_digests(root)
            self._records = got[0] if got else {}
        try:
            if self._records:
                self._journal.rewrite(self._records)  # compacted; lines cut short by a kill dropped
            # a complete store resumed with the same parameters keeps its manifest until finalize: the scans it
            # rewrites (damaged ones) get the same content, and a resume that fails (a full disk) leaves it readable
            if not (self.resumed and old.get("complete") is True):
                self._write_manifest({"complete": False})
        except OSError as e:
            raise _write_error(root, e) from None

    def _wipe(self) -> None:
        for sub in ("range", "index", "pixels", "points", "raw_points", "labels", "point_times", "predictions",
                    "residuals"):  # fmt: skip
            shutil.rmtree(self.root / sub, ignore_errors=True)
        for f in ("poses.npy", "poses.txt", "poses.tum", "times.npy", DIGEST_FILE, MANIFEST):
            (self.root / f).unlink(missing_ok=True)

    def _write_manifest(self, extra: dict[str, Any]) -> None:
        m = {
            "format": STORE_FORMAT,
            "version": STORE_VERSION,
            "tool_version": __version__,
            "params_digest": self.digest,
            "sensor": self.sensor.to_dict(),
            "params": self.params,
            "points_ref": self.points_ref,
            **self._carry,
            **extra,
        }
        atomic_write_text(self.root / MANIFEST, json.dumps(m, indent=1, default=str) + "\n")

    def _put(self, rel: str, data: bytes) -> None:
        """Write ``data`` atomically to ``rel`` and record its size and digest."""
        try:
            self._journal.write(rel, data)
        except OSError as e:
            raise _write_error(self.root / rel, e) from None

    def is_done(self, name: str, points: int | None = None) -> bool:
        """A scan is complete once its range image exists (it is written last) and, on a resumed run, its files
        are whole: each is checked against its recorded size and digest (or, without a record, its header,
        dtype and shape; the point counts when ``points`` is given). A damaged scan is noted in ``repaired``,
        marked incomplete, and False returned so that it is written again."""
        records = self._records
        if not (self.root / scan_file("range", name)).is_file():
            if scan_file("range", name) in records:  # written once, gone since
                self.repaired.append((name, scan_file("range", name), "missing"))
            return False
        H, W = self.sensor.H, self.sensor.W
        for kind in SCAN_KINDS:
            rel = scan_file(kind, name)
            path = self.root / rel
            if not path.is_file() and rel not in records:
                continue  # an optional file this scan does not have
            try:
                data = path.read_bytes()
            except OSError as e:
                why: str | None = "missing" if isinstance(e, FileNotFoundError) else f"unreadable ({e.strerror})"
            else:
                n = points if points is not None else -1
                expect = scan_expect(kind, H, W, n)
                if n < 0 and kind in ("pixels", "point_times"):  # point count unknown: what the file says
                    expect = dataclasses.replace(expect, shape=None)
                elif n < 0:
                    expect = dataclasses.replace(expect, count=None)
                why = problem(data, expect, records.get(rel))
                if why is None and rel not in records:  # written before digests were recorded (or just before a kill)
                    try:
                        self._journal.record(rel, data)
                    except OSError as e:
                        raise _write_error(self._journal.path, e) from None
            if why is not None:
                self.repaired.append((name, rel, why))
                (self.root / scan_file("range", name)).unlink(missing_ok=True)
                return False
        return True

    def repair_note(self) -> str | None:
        """One line on the damaged scans a resumed run wrote again (None when there were none)."""
        if not self.repaired:
            return None
        first = sorted(self.repaired)[0]
        return (
            f"{self.root}: rewrote {len(self.repaired)} damaged scan(s) found on resuming, first {first[0]} "
            f"({first[1]} {first[2]})"
        )

    def deskewed(self, name: str) -> bool:
        """Whether a completed scan was stored deskewed (its points as reported are kept apart in raw_points/)."""
        return (self.root / scan_file("raw_points", name)).is_file()

    def range_image(self, name: str) -> np.ndarray:
        """The range image of a completed scan (for statistics on a resumed run)."""
        return np.load(self.root / "range" / f"{name}.npy")

    def write_scan(
        self,
        name: str,
        *,
        points: np.ndarray,
        image: np.ndarray,
        index: np.ndarray,
        row: np.ndarray,
        col: np.ndarray,
        labels: np.ndarray | None = None,
        point_times: np.ndarray | None = None,
        copy_points: bool = False,
        raw_points: np.ndarray | None = None,
    ) -> None:
        """Write one scan's files; the range image goes last so its presence marks completion.

        ``copy_points`` writes the points even into a store that references KITTI files (a filtered scan);
        ``raw_points``: the points as the sensor reported them when ``points`` were deskewed (kept apart).
        """
        files: list[tuple[str, bytes]] = []
        if self.points_ref is None or copy_points:
            files.append(("points", _points_bytes(points)))
        if raw_points is not None:
            files.append(("raw_points", _points_bytes(raw_points)))
        if labels is not None:
            files.append(("labels", np.ascontiguousarray(labels, dtype="<u4").tobytes()))
        if point_times is not None:
            files.append(("point_times", npy_bytes(np.asarray(point_times, dtype=np.float32))))
        files.append(("pixels", npy_bytes(np.stack([row, col]).astype(np.int16))))
        files.append(("index", npy_bytes(index.astype(np.int32))))
        files.append(("range", npy_bytes(image.astype(np.float32))))
        for kind, data in files:
            self._put(scan_file(kind, name), data)

    def finalize(
        self,
        scans: list[ScanRecord],
        *,
        poses: np.ndarray,
        times: np.ndarray,
        poses_source: str,
        has_labels: bool,
        has_point_times: bool,
        stats: dict[str, list[float]] | None = None,
        extra: dict[str, Any] | None = None,
    ) -> SequenceStore:
        """Write poses, times and the complete manifest; returns the store opened for reading."""
        poses = np.asarray(poses, dtype=np.float64)
        if poses.shape != (len(scans), 4, 4):
            raise StoreError(self.root, f"got {poses.shape[0]} poses for {len(scans)} scans")
        try:
            self._put("poses.npy", npy_bytes(poses))
            write_poses(self.root / "poses.txt", poses)
            write_tum(self.root / "poses.tum", times, poses)
            for f in ("poses.txt", "poses.tum"):
                self._journal.record(f, (self.root / f).read_bytes())
            self._put("times.npy", npy_bytes(np.asarray(times, dtype=np.float64)))
            self._journal.compact()
            self._finish_manifest(scans, poses_source, has_labels, has_point_times, stats, extra)
        except OSError as e:
            raise _write_error(self.root, e) from None
        self._lock.release()
        return SequenceStore(self.root)

    def _finish_manifest(
        self,
        scans: list[ScanRecord],
        poses_source: str,
        has_labels: bool,
        has_point_times: bool,
        stats: dict[str, list[float]] | None,
        extra: dict[str, Any] | None,
    ) -> None:
        self._write_manifest(
            {
                "complete": True,
                "digests": {"file": DIGEST_FILE, "algorithm": ALGORITHM},
                "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                "poses_source": poses_source,
                "has_labels": has_labels,
                "has_point_times": has_point_times,
                "stats": stats,
                "scans": [{"name": s.name, "points": s.points} for s in scans],
                **(extra or {}),
            }
        )


def _points_bytes(points: np.ndarray) -> bytes:
    """What write_bin writes for ``points`` ((N, 4) float32 little-endian)."""
    pts = np.asarray(points)
    if pts.ndim != 2 or pts.shape[1] != 4:
        raise ValueError(f"points must be (N, 4), got {pts.shape}")
    return np.ascontiguousarray(pts, dtype="<f4").tobytes()
