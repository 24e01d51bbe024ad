"""Atomic writes, and the clean-up of what a killed writer left behind (io/atomic.py)."""

from __future__ import annotations

import numpy as np
import pytest

from sgmos_tools.io.atomic import atomic_path, atomic_save_npy, discard_partial
from sgmos_tools.store.predictions import discard_partial_predictions, write_prediction

_KILLED: list = []  # writers stopped mid-write, kept alive: a killed process runs no clean-up either


def _leftover(folder, final: str) -> str:
    """What a writer killed inside `atomic_path` leaves: the temporary, never renamed (made the same way)."""
    cm = atomic_path(folder / final)
    tmp = cm.__enter__()  # killed here: neither rename nor removal runs
    tmp.write_bytes(b"half")
    _KILLED.append(cm)
    return tmp.name


def test_a_failed_write_leaves_neither_file_nor_temporary(tmp_path):
    with pytest.raises(RuntimeError), atomic_path(tmp_path / "a.npy") as tmp:
        tmp.write_bytes(b"x")
        raise RuntimeError("disk full")
    assert list(tmp_path.iterdir()) == []
    atomic_save_npy(tmp_path / "a.npy", np.arange(3))
    assert [p.name for p in tmp_path.iterdir()] == ["a.npy"]


def test_discard_partial_removes_only_the_named_files_temporaries(tmp_path):
    mine = [_leftover(tmp_path, "000001.label"), _leftover(tmp_path, "000001.prob.npy")]
    theirs = _leftover(tmp_path, "000002.label")  # another task's scan: maybe being written right now
    also_theirs = _leftover(tmp_path, "000001.label.bak")  # a longer name sharing the prefix
    write_prediction(tmp_path, "000003", np.array([1, 2, 1]), np.array([0.1, 0.9, 0.2]))
    done = sorted(p.name for p in tmp_path.iterdir() if not p.name.startswith("."))
    assert discard_partial_predictions(tmp_path, ["000001", "000003"]) == 2
    left = sorted(p.name for p in tmp_path.iterdir())
    assert not set(mine) & set(left)
    assert {theirs, also_theirs} <= set(left)
    assert [n for n in left if not n.startswith(".")] == done  # finished files are never touched
    assert discard_partial(tmp_path, []) == 0 and discard_partial(tmp_path / "missing", ["x"]) == 0
