"""Scan-to-scan poses refined per pair (`detect.pairs.PairPoses`), which the geometric method and the network both
read: against the simulator's exact poses, a decimetre-sized error must be taken out, and the network must
compare the scans through the refined poses."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from training_fixtures import torch_one_thread  # noqa: F401 (autouse fixture)

from sgmos_tools.detect.pairs import PairPoses
from sgmos_tools.store.windows import scan_inputs
from sgmos_tools.training.simdata import simulated_store


class WrongPoses:
    """A store whose poses carry a known error: scan k moved ``dx`` metres forward and turned ``yaw`` degrees per
    scan index, as a drifting GPS/INS does (KITTI's poses differ from the scans by about this much)."""

    def __init__(self, store: Any, dx: float = 0.15, yaw: float = 0.12) -> None:
        self._store, self.dx, self.yaw = store, dx, yaw

    def __getattr__(self, name: str) -> Any:
        return getattr(self._store, name)

    def __len__(self) -> int:
        return len(self._store)

    def pose(self, i: int) -> np.ndarray:
        a = np.radians(self.yaw * i)
        err = np.array(
            [[np.cos(a), -np.sin(a), 0, self.dx * i], [np.sin(a), np.cos(a), 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]
        )
        return self._store.pose(i) @ err


@pytest.fixture(scope="module")
def store(tmp_path_factory: pytest.TempPathFactory) -> Any:
    return simulated_store(tmp_path_factory.mktemp("pairs") / "s", seed=3, frames=5, sensor="hdl64-512")


def _exact(store: Any, t: int, j: int) -> np.ndarray:
    """T_j<-t from the simulator's exact poses, written out here (no library helper)."""
    return np.linalg.inv(store.pose(j)) @ store.pose(t)


def test_unrefined_pairs_are_the_store_poses(store: Any) -> None:
    pairs = PairPoses(store, refine=False)
    np.testing.assert_allclose(pairs.relative(3, 1), _exact(store, 3, 1), atol=1e-12)


def test_refinement_takes_out_a_decimetre_pose_error(store: Any) -> None:
    wrong = WrongPoses(store)
    pairs = PairPoses(wrong)
    for t, j in ((1, 0), (3, 0), (4, 2)):
        given, refined, true = _exact(wrong, t, j), pairs.relative(t, j), _exact(store, t, j)
        assert np.linalg.norm(given[:3, 3] - true[:3, 3]) > 0.1  # the error put in
        assert np.linalg.norm(refined[:3, 3] - true[:3, 3]) < 0.03
        turn = np.degrees(np.arccos(np.clip((np.trace(refined[:3, :3].T @ true[:3, :3]) - 1) / 2, -1, 1)))
        assert turn < 0.05
    np.testing.assert_allclose(pairs.relative(0, 3), np.linalg.inv(pairs.relative(3, 0)), atol=1e-9)


def test_network_inputs_take_the_refined_poses(store: Any) -> None:
    wrong = WrongPoses(store)
    pairs = PairPoses(wrong)
    _, plain = scan_inputs(wrong, 3, 4)
    _, refined = scan_inputs(wrong, 3, 4, pairs.relative)
    for k, i in enumerate((2, 1, 0)):
        np.testing.assert_allclose(plain[k], _exact(wrong, i, 3), atol=1e-9)
        assert np.linalg.norm(refined[k][:3, 3] - _exact(store, i, 3)[:3, 3]) < 0.03


def test_segment_refines_by_default_and_records_it(tmp_path: Path) -> None:
    import json

    from typer.testing import CliRunner

    from sgmos_tools.cli.main import app

    s = simulated_store(tmp_path / "s", seed=5, frames=3, sensor="hdl64-512")
    runner = CliRunner()
    for flag, want in (([], True), (["--no-refine-poses"], False)):
        out = tmp_path / f"pred-{want}"
        done = runner.invoke(app, ["segment", str(s.root), "--model", "demo", "--out", str(out), "-q", *flag])
        assert done.exit_code == 0, done.output
        meta = json.loads((out / "meta.json").read_text())
        assert meta["refine_poses"] is want and len(list(out.glob("*.label"))) == 3
