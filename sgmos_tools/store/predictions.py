"""Per-scan MOS predictions in SemanticKITTI format (uint32 per point: 9 static, 251 moving).

A predictions folder carries ``meta.json`` (method, parameters) so that a resumed `segment` never mixes scans
predicted with different settings; each ``NNNNNN.label`` is written atomically, so its presence means done.
Each file written is recorded with its size and digest in the folder's ``digests.jsonl`` (files.py); a resumed
`segment` (prepare_predictions_dir with the store) re-checks the predictions it would keep and removes the
damaged ones so that they are predicted again, and :func:`read_prediction` refuses a damaged file in one line.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import StoreDamagedError, StoreError
from ..io.atomic import atomic_write_text, discard_partial
from ..labels import MOS_MOVING, PRED_MOVING, PRED_STATIC
from .files import (
    DIGEST_FILE,
    DigestJournal,
    Expect,
    Record,
    load_npy,
    npy_bytes,
    preprocess_command,
    problem,
    read_checked,
    read_digests,
)
from .manifest import read_manifest
from .reader import SequenceStore

META = "meta.json"

_repaired: dict[Path, list[str]] = {}  # damaged predictions removed by prepare_predictions_dir, per folder
_cache: dict[Path, tuple[tuple[int, int], dict[str, Record]]] = {}  # a folder's records by journal (mtime, size)


def segment_command(out: Path, meta: dict[str, Any] | None = None) -> str:
    """The command that rewrites a predictions folder's damaged files (a resumed segment)."""
    out = Path(out)
    in_store = out.name == "predictions" and (out.parent / "manifest.json").is_file()
    store = out.parent if in_store else "STORE"
    method = (meta or {}).get("method") if isinstance(meta, dict) else None
    # the network's predictions need its checkpoint; the model-free methods are named
    how = " --model CKPT" if method == "network" else f" --method {method}" if isinstance(method, str) else ""
    where = "" if in_store else f" --out {out}"
    return f"`sgmos-tools segment {store}{how}{where}` (with the options it was made with)"


def records(out: Path) -> dict[str, Record]:
    """The recorded size and digest of each file of a predictions folder (empty: none recorded)."""
    out = Path(out)
    try:
        st = (out / DIGEST_FILE).stat()
    except OSError:
        return {}
    key = (st.st_mtime_ns, st.st_size)
    hit = _cache.get(out)
    if hit is not None and hit[0] == key:
        return hit[1]
    got = read_digests(out)
    rec = got[0] if got else {}
    _cache[out] = (key, rec)
    return rec


def prepare_predictions_dir(
    out: Path, params: dict[str, Any], *, force: bool = False, store: SequenceStore | None = None
) -> bool:
    """Create ``out`` for predictions made with ``params``; True when resuming a run with the same params.

    A folder holding predictions made with other parameters is refused unless ``force`` (which clears it). With
    the ``store`` they predict, a resumed folder's predictions are re-checked and the damaged ones removed (to be
    predicted again; :func:`take_repairs` says which).
    """
    out = Path(out)
    meta_path = out / META
    clean = json.loads(json.dumps(params, default=str))
    if meta_path.is_file():
        try:
            old = json.loads(meta_path.read_text())
        except json.JSONDecodeError:
            old = None
        if old == clean:
            if store is not None:
                _repaired[out.resolve()] = repair_predictions(out, store)
            return True
        if not force:
            raise StoreError(out, "holds predictions made with other settings; use --force or another --out")
    if force and out.is_dir():
        for f in out.glob("*.label"):
            f.unlink()
        for f in out.glob("*.prob.npy"):
            f.unlink()
        (out / DIGEST_FILE).unlink(missing_ok=True)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(meta_path, json.dumps(clean, indent=1) + "\n")
    return False


def repair_predictions(out: Path, store: SequenceStore) -> list[str]:
    """Remove the predictions (and probabilities) in ``out`` of ``store``'s scans that are damaged: cut short,
    of another point count, or unlike what was written (recorded size and digest); one note for each."""
    out = Path(out)
    rec = records(out)
    notes = []
    for i, name in enumerate(store.names):
        n = store.num_points(i)
        for f, expect in (
            (f"{name}.label", Expect("<u4", count=n, npy=False, what="labels")),
            (f"{name}.prob.npy", Expect("<f2", (n,))),
        ):
            path = out / f
            if not path.is_file():
                continue
            try:
                why = problem(path.read_bytes(), expect, rec.get(f))
            except OSError as e:
                why = f"unreadable ({e.strerror})"
            if why is not None:
                notes.append(f"{path} {why}")
                prediction_path(out, name).unlink(missing_ok=True)
                path.unlink(missing_ok=True)
    return notes


def take_repairs(out: Path) -> list[str]:
    """What the last :func:`prepare_predictions_dir` of ``out`` in this process found damaged and removed."""
    return _repaired.pop(Path(out).resolve(), [])


def prediction_path(out: Path, name: str) -> Path:
    return Path(out) / f"{name}.label"


def is_predicted(out: Path, name: str) -> bool:
    """Whether scan ``name``'s labels are written and recorded. A file is renamed into place before its record is
    appended, so a worker killed between the two leaves labels the journal does not vouch for: those are labelled
    again (a folder without a journal predates digests; its files count as they are)."""
    path = prediction_path(out, name)
    if not path.is_file():
        return False
    if not (Path(out) / DIGEST_FILE).is_file():
        return True
    return path.name in records(out)


def discard_partial_predictions(out: Path, names: Iterable[str]) -> int:
    """Remove what a task killed while writing left of the predictions of scans ``names`` (their temporaries),
    before a resumed task writes them again; the number removed."""
    return discard_partial(out, (f"{n}{ext}" for n in names for ext in (".label", ".prob.npy")))


def write_prediction(out: Path, name: str, mos: np.ndarray, moving_prob: np.ndarray | None = None) -> None:
    """Write MOS classes (0/1/2) of every point as 9 static / 251 moving; optionally the moving probability."""
    raw = np.where(np.asarray(mos) == MOS_MOVING, PRED_MOVING, PRED_STATIC).astype(np.uint32)
    journal = DigestJournal(out)
    try:
        if moving_prob is not None:
            journal.write(f"{name}.prob.npy", npy_bytes(np.asarray(moving_prob, dtype=np.float16)))
        journal.write(f"{name}.label", np.ascontiguousarray(raw, dtype="<u4").tobytes())
    except OSError as e:
        where = e.filename or out
        raise StoreError(
            where, f"cannot write ({e.strerror or e}); free space or fix permissions and run it again"
        ) from None


def read_prediction(out: Path, name: str, expected: int | None = None) -> np.ndarray:
    """Raw predicted labels (uint32) of one scan, checked against ``expected`` points and the recorded digest."""
    out = Path(out)
    path = prediction_path(out, name)
    if not path.is_file() and not (out / META).is_file() and not out.is_dir():
        raise StoreError(out, "no predictions here; run `sgmos-tools segment` first")
    try:
        data = read_checked(
            path, Expect("<u4", count=expected, npy=False, what="labels"), records(out).get(path.name), None
        )
    except StoreDamagedError as e:
        raise StoreDamagedError(path, e.problem, segment_command(out, read_meta(out))) from None
    return np.frombuffer(data, dtype="<u4").copy()


def read_probability(path: Path, expected: int | None = None) -> np.ndarray:
    """The moving probabilities (float16) of one scan's ``NNNNNN.prob.npy``, checked like :func:`read_prediction`."""
    path = Path(path)
    out = path.parent
    shape = None if expected is None else (expected,)
    try:
        return load_npy(path, Expect("<f2", shape), records(out).get(path.name), None)
    except StoreDamagedError as e:
        raise StoreDamagedError(path, e.problem, segment_command(out, read_meta(out))) from None


def read_label_file(path: Path, expected: int | None = None) -> np.ndarray:
    """Raw labels of any ``.label`` file (a predictions folder's, a store's ground truth, a user's folder), checked
    against ``expected`` points and the digest recorded for it (its folder's journal, or the store's for labels/)."""
    path = Path(path)
    rec = records(path.parent).get(path.name)
    rebuild = None
    if path.parent.name == "labels" and (path.parent.parent / "manifest.json").is_file():
        root = path.parent.parent
        rec = rec or records(root).get(f"labels/{path.name}")
        try:
            manifest: dict[str, Any] | None = read_manifest(root)
        except StoreError:
            manifest = None
        rebuild = preprocess_command(root, manifest)
    elif (path.parent / META).is_file():
        rebuild = segment_command(path.parent, read_meta(path.parent))
    data = read_checked(path, Expect("<u4", count=expected, npy=False, what="labels"), rec, rebuild)
    return np.frombuffer(data, dtype="<u4").copy()


def predicted_counts(out: Path, store: SequenceStore, scans: Iterable[int]) -> tuple[int, int]:
    """(moving points, points) of ``store``'s scans ``scans`` as already predicted in ``out`` (a resumed run's
    share of the totals), each prediction read checked."""
    moving = total = 0
    for t in scans:
        n = store.num_points(t)
        moving += int(np.count_nonzero(read_prediction(out, store.names[t], expected=n) == PRED_MOVING))
        total += n
    return moving, total


def compact_records(out: Path) -> None:
    """Rewrite a predictions folder's digest journal one sorted line a file (the same bytes every run)."""
    DigestJournal(out).compact()


def read_meta(out: Path) -> dict[str, Any] | None:
    p = Path(out) / META
    if not p.is_file():
        return None
    try:
        meta = json.loads(p.read_text())
    except (ValueError, UnicodeDecodeError):
        return None
    return meta if isinstance(meta, dict) else None
