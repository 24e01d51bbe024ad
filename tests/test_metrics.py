"""ConfusionMOS by the SemanticKITTI protocol on hand-made cases."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sgmos_tools.evaluation.mos import ConfusionMOS

S, M = 9, 251  # raw static / moving


def test_iou_precision_recall_by_hand() -> None:
    gt = np.array([M, M, M, M, S, S, S, S, S, S], dtype=np.uint32)
    pred = np.array([M, M, M, S, M, M, S, S, S, S], dtype=np.uint32)
    c = ConfusionMOS()
    c.add(pred, gt)
    # TP 3, FN 1, FP 2
    assert c.iou_moving == pytest.approx(3 / 6)
    assert c.precision == pytest.approx(3 / 5)
    assert c.recall == pytest.approx(3 / 4)
    assert c.iou_static == pytest.approx(4 / 7)
    d = c.as_dict()
    assert (d["tp"], d["fp"], d["fn"], d["points"], d["gt_moving"]) == (3, 2, 1, 10, 4)


def test_unlabeled_ground_truth_is_excluded_and_predicted_zero_is_wrong() -> None:
    gt = np.array([0, 1, 0, M, M, S], dtype=np.uint32)  # raw 0 and 1 are unlabeled
    pred = np.array([M, M, M, 0, M, 0], dtype=np.uint32)
    c = ConfusionMOS()
    c.add(pred, gt)
    # the three unlabeled points do not count, even though predicted moving
    assert c.points == 3
    # the moving point predicted 0 is a false negative; the static one predicted 0 is no false positive
    assert c.iou_moving == pytest.approx(1 / 2)
    assert c.recall == pytest.approx(1 / 2)
    assert c.precision == pytest.approx(1.0)


def test_one_matrix_over_all_scans_not_a_mean_of_scans() -> None:
    c = ConfusionMOS()
    c.add(np.array([M], np.uint32), np.array([M], np.uint32))  # scan IoU 1
    c.add(np.array([S, S, S], np.uint32), np.array([M, M, M], np.uint32))  # scan IoU 0
    assert c.iou_moving == pytest.approx(1 / 4)  # a mean of scans would say 0.5
    assert c.scans == 2


def test_moving_subclasses_and_instance_bits() -> None:
    inst = np.uint32(7 << 16)
    gt = np.array([252 | inst, 254, 10 | inst, 40], dtype=np.uint32)
    pred = np.array([M, 258, S, M], dtype=np.uint32)
    c = ConfusionMOS()
    c.add(pred, gt)
    assert c.as_dict()["tp"] == 2
    assert c.as_dict()["fp"] == 1


def test_merge_and_empty() -> None:
    a, b = ConfusionMOS(), ConfusionMOS()
    assert math.isnan(a.iou_moving)
    assert a.as_dict()["iou_moving"] is None
    a.add(np.array([M, S], np.uint32), np.array([M, M], np.uint32))
    b.add(np.array([M], np.uint32), np.array([S], np.uint32))
    total = ConfusionMOS().merge(a).merge(b)
    assert total.iou_moving == pytest.approx(1 / 3)
    assert total.scans == 2


def test_length_mismatch_is_refused() -> None:
    with pytest.raises(ValueError, match="2 predicted labels for 3"):
        ConfusionMOS().add(np.array([S, S], np.uint32), np.array([S, S, S], np.uint32))
