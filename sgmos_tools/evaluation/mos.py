"""Moving-object-segmentation metrics by the SemanticKITTI protocol (method.md section 8).

One confusion matrix is summed over all scans of a split (never an average of per-scan IoUs); points whose ground
truth is unlabeled are excluded; a predicted class 0 on a labelled point counts as wrong (for a moving point it is a
false negative).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..labels import MOS_MOVING, MOS_NAMES, MOS_STATIC, MOS_UNLABELED, to_mos

N_MOS = len(MOS_NAMES)


class ConfusionMOS:
    """A 3 x 3 confusion matrix (rows ground truth, columns prediction) over MOS classes 0/1/2."""

    def __init__(self) -> None:
        self.matrix = np.zeros((N_MOS, N_MOS), dtype=np.int64)
        self.scans = 0

    def add(self, pred_raw: np.ndarray, gt_raw: np.ndarray) -> None:
        """Add one scan: raw SemanticKITTI labels (uint32) of the prediction and the ground truth, same length."""
        pred = to_mos(np.asarray(pred_raw).ravel())
        gt = to_mos(np.asarray(gt_raw).ravel())
        if pred.shape != gt.shape:
            raise ValueError(f"{pred.size} predicted labels for {gt.size} ground-truth labels")
        self.add_mos(pred, gt)

    def add_mos(self, pred: np.ndarray, gt: np.ndarray) -> None:
        """Add one scan given as MOS classes (0 unlabeled, 1 static, 2 moving)."""
        pred = np.asarray(pred, dtype=np.int64).ravel()
        gt = np.asarray(gt, dtype=np.int64).ravel()
        if pred.shape != gt.shape:
            raise ValueError(f"{pred.size} predicted labels for {gt.size} ground-truth labels")
        keep = gt != MOS_UNLABELED
        pred = np.clip(pred[keep], 0, N_MOS - 1)
        self.matrix += np.bincount(gt[keep] * N_MOS + pred, minlength=N_MOS * N_MOS).reshape(N_MOS, N_MOS)
        self.scans += 1

    def merge(self, other: ConfusionMOS) -> ConfusionMOS:
        """Add another matrix into this one (e.g. per-sequence matrices into the overall one); returns self."""
        self.matrix += other.matrix
        self.scans += other.scans
        return self

    def _tp_fp_fn(self, cls: int) -> tuple[int, int, int]:
        m = self.matrix
        tp = int(m[cls, cls])
        fp = int(m[:, cls].sum() - tp)  # ground truth is never unlabeled here
        fn = int(m[cls, :].sum() - tp)  # includes predicted 0 on labelled points
        return tp, fp, fn

    def iou(self, cls: int) -> float:
        """IoU of one class; nan when the class is absent from both prediction and ground truth."""
        tp, fp, fn = self._tp_fp_fn(cls)
        denom = tp + fp + fn
        return tp / denom if denom else float("nan")

    @property
    def iou_moving(self) -> float:
        return self.iou(MOS_MOVING)

    @property
    def iou_static(self) -> float:
        return self.iou(MOS_STATIC)

    @property
    def precision(self) -> float:
        """Of the points predicted moving, the share that are moving (nan when none is predicted moving)."""
        tp, fp, _ = self._tp_fp_fn(MOS_MOVING)
        return tp / (tp + fp) if tp + fp else float("nan")

    @property
    def recall(self) -> float:
        """Of the moving points, the share predicted moving (nan when the ground truth has none)."""
        tp, _, fn = self._tp_fp_fn(MOS_MOVING)
        return tp / (tp + fn) if tp + fn else float("nan")

    @property
    def points(self) -> int:
        """Labelled points counted."""
        return int(self.matrix.sum())

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready figures; nan becomes None."""
        tp, fp, fn = self._tp_fp_fn(MOS_MOVING)

        def num(x: float) -> float | None:
            return None if np.isnan(x) else round(float(x), 6)

        return {
            "iou_moving": num(self.iou_moving),
            "iou_static": num(self.iou_static),
            "precision": num(self.precision),
            "recall": num(self.recall),
            "tp": tp,
            "fp": fp,
            "fn": fn,
            "points": self.points,
            "gt_moving": int(self.matrix[MOS_MOVING].sum()),
            "scans": self.scans,
            "confusion": self.matrix.tolist(),
        }
