"""A simulated MCAP log (the SIM helper's writer on top of McapScanWriter) reads back like its KITTI twin."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sgmos_tools.io.kitti_source import KittiSequence
from sgmos_tools.io.logs.source import open_log
from sgmos_tools.pipelines.simulate import simulate
from sgmos_tools.sensors import get_sensor


def test_simulated_mcap_matches_the_kitti_output(tmp_path: Path) -> None:
    res = simulate(tmp_path / "sim", frames=3, sensor="hdl64-512", fmt="both")
    kitti = KittiSequence(res.sequence)
    log = open_log(res.mcap, kind="mcap", poses_topic="/pose")
    assert len(log) == 3 and log.has_labels
    for a, b in zip(kitti, log, strict=True):
        assert a.name == b.name
        np.testing.assert_array_equal(b.points, a.points)
        np.testing.assert_array_equal(b.labels, a.labels)
        assert abs(a.stamp - b.stamp) < 1e-6
    kp = kitti.dataset_poses()
    np.testing.assert_allclose(log.dataset_poses(), np.linalg.inv(kp[0]) @ kp, atol=1e-9)
    assert log.check_sensor(get_sensor("hdl64-512")) == []  # the simulated 64-beam sensor fits its preset
    assert log.warnings == []
