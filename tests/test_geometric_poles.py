"""Real KITTI frame 0: the pole false positives of the geometric method (issue 10) and the motorcyclist.

Measured with the six shared scans, hdl64 images, KITTI's poses (deterministic; no noise between runs): before
the turned-view rule 85/88 motorcyclist points and 49 false positives (33 on poles); with it 85/88 and 10
(vegetation 6, car 3, road 1). The rule's two parameters were tuned on this frame and on simulated seed 0.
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
def frame0(kitti_seq: Path, tmp_path_factory: pytest.TempPathFactory):
    (res,) = preprocess_input(kitti_seq, tmp_path_factory.mktemp("poles") / "s", sensor="hdl64", poses="dataset")
    raw = read_label(kitti_seq / "labels" / "000000.label")
    return res.store, raw


def _counts(store, raw, params):
    mov = GeometricDetector(store, params).detect(0).mos == MOS_MOVING
    gt = to_mos(raw) == MOS_MOVING
    fp = mov & ~gt
    return int(np.count_nonzero(mov & gt)), int(fp.sum()), int(np.count_nonzero(fp & ((raw & 0xFFFF) == 80)))


def test_turned_views_no_longer_see_through_poles(frame0):
    store, raw = frame0
    found, fp, poles = _counts(store, raw, GeometricParams())
    assert found >= 80  # of 88 (measured 85)
    assert fp <= 16  # a third of the 49 before (measured 10)
    assert poles <= 2  # measured 0
    _, fp_off, poles_off = _counts(store, raw, GeometricParams(lateral_margin=0.0))
    assert poles_off >= 20 and fp_off >= 3 * fp  # the rule is what removes them (measured 33 poles of 49)
