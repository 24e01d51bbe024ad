"""The checks on real scans, whose shape our code did not choose: they must drop and repair nothing there."""

from __future__ import annotations

import numpy as np

from sgmos_tools.ingest.point_times import sanitize_point_times
from sgmos_tools.ingest.scan_checks import check_scan
from sgmos_tools.io.kitti import read_bin
from sgmos_tools.sensors import get_sensor


def test_real_kitti_and_ouster_scans_pass_the_scan_checks_untouched(kitti_seq, ouster_root):
    for folder, sensor in [(kitti_seq, "hdl64"), (ouster_root / "sequences" / "00", "os1-128")]:
        files = sorted((folder / "velodyne").glob("*.bin"))
        assert files
        for f in files:
            check = check_scan(read_bin(f), get_sensor(sensor))
            assert check.keep is None and check.dropped == {} and check.emptied is None, (f, check.dropped)


def test_real_ouster_firing_times_row_by_row_are_kept_as_they_are(ouster_root):
    """Times from each real point's column (10 Hz, 1024 columns) in the file's row-major order: every row
    restarts at column 0, which is not a wrap and needs no repair."""
    seq = ouster_root / "sequences" / "00"
    rc = np.load(seq / "pixels" / "000000.npy")
    times = rc[:, 1] * (0.1 / 1024)
    t, problem = sanitize_point_times(times, times.size)
    assert problem is None
    np.testing.assert_allclose(t, times - times.min(), atol=1e-12)
