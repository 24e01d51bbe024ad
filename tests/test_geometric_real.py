"""The geometric method on the six real KITTI scans: frame 0's moving motorcyclist is found, little else moves.

Measured (hdl64 images, KITTI's own poses, defaults): 85 of its 88 points found, 49 of 124,580 static points
labelled moving; without pose refinement 10,349 (KITTI's GPS/INS poses are not accurate scan to scan).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from sgmos_tools.detect import GeometricDetector, GeometricParams
from sgmos_tools.io.kitti import read_label
from sgmos_tools.labels import MOS_MOVING, to_mos
from sgmos_tools.pipelines.preprocess import preprocess_input


@pytest.fixture(scope="module")
def real(kitti_seq: Path, tmp_path_factory: pytest.TempPathFactory):
    out = tmp_path_factory.mktemp("geo-real") / "store"
    (res,) = preprocess_input(kitti_seq, out, sensor="hdl64", poses="dataset")
    gt = to_mos(read_label(kitti_seq / "labels" / "000000.label"))
    return res.store, gt


def test_real_motorcyclist_found_and_few_false_positives(real):
    store, gt = real
    det = GeometricDetector(store).detect(0)
    moving = det.mos == MOS_MOVING
    # measured on scan 0 (deterministic, two runs alike): 85 of the 88 moving points found, 9 false positives
    # (50 before issue 10's lateral-margin rule for poles seen from the side); the bands allow a few points of
    # float rounding elsewhere (other CPUs' SIMD paths)
    assert np.count_nonzero(moving & (gt == MOS_MOVING)) == pytest.approx(85, abs=3)
    assert np.count_nonzero(moving & (gt != MOS_MOVING)) == pytest.approx(9, abs=3)


def test_refinement_is_what_copes_with_kitti_poses(real):
    store, gt = real
    det = GeometricDetector(store, GeometricParams(refine_poses=False)).detect(0)
    # measured 10,272 false positives without refinement (9 with it; 8,386 before the 3-D region growing, which
    # grows from the mis-posed seeds too; 10,349 before issue 10's lateral-margin rule)
    assert np.count_nonzero((det.mos == MOS_MOVING) & (gt != MOS_MOVING)) == pytest.approx(10272, rel=0.05)
