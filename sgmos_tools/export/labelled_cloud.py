"""The PointCloud2 columns of a labelled scan, as `export` writes them for Foxglove and RViz.

Fields, in this order: float32 ``x, y, z, intensity``; uint8 ``moving`` (1 moving, 0 static); float32
``moving_prob`` (when the predictions carry probabilities); uint32 ``label`` (the ground truth, raw SemanticKITTI:
class in the low 16 bits, instance above, as the simulator writes it and `preprocess` reads it back); uint16
``pred_class`` (the predicted semantic class, when the predictions name classes and not only static/moving).
"""

from __future__ import annotations

import numpy as np

from ..labels import semantic_of

FIELDS = ("x", "y", "z", "intensity", "moving", "moving_prob", "label", "pred_class")


def labelled_columns(
    points: np.ndarray,
    moving: np.ndarray,
    *,
    moving_prob: np.ndarray | None = None,
    ground_truth: np.ndarray | None = None,
    predicted_raw: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """Per-point columns for :func:`~sgmos_tools.io.ros.pointcloud2.pack_cloud` (absent inputs leave fields out)."""
    pts = np.asarray(points, dtype=np.float32)
    n = pts.shape[0]
    cols = {"x": pts[:, 0], "y": pts[:, 1], "z": pts[:, 2], "intensity": pts[:, 3]}
    parts: dict[str, tuple[np.ndarray | None, type]] = {
        "moving": (moving, np.uint8),
        "moving_prob": (moving_prob, np.float32),
        "label": (ground_truth, np.uint32),
        "pred_class": (None if predicted_raw is None else semantic_of(predicted_raw), np.uint16),
    }
    for name, (values, dtype) in parts.items():
        if values is None:
            continue
        arr: np.ndarray = np.asarray(values).astype(dtype)
        if arr.shape != (n,):
            raise ValueError(f"{name}: {arr.shape[0] if arr.ndim else 0} values for {n} points")
        cols[name] = arr
    return cols


def select_rows(columns: dict[str, np.ndarray], mask: np.ndarray) -> dict[str, np.ndarray]:
    """The same columns for the points where ``mask`` is true (e.g. only the moving points of a scan)."""
    return {k: v[mask] for k, v in columns.items()}
