"""SemanticKITTI classes (method.md section 5): raw ids, the 20 learning classes and the 3 MOS classes."""

from __future__ import annotations

import numpy as np

# MOS classes
MOS_UNLABELED, MOS_STATIC, MOS_MOVING = 0, 1, 2
MOS_NAMES = ("unlabeled", "static", "moving")
# Raw values written in predictions
PRED_STATIC, PRED_MOVING = 9, 251

RAW_NAMES: dict[int, str] = {
    0: "unlabeled",
    1: "outlier",
    10: "car",
    11: "bicycle",
    13: "bus",
    15: "motorcycle",
    16: "on-rails",
    18: "truck",
    20: "other-vehicle",
    30: "person",
    31: "bicyclist",
    32: "motorcyclist",
    40: "road",
    44: "parking",
    48: "sidewalk",
    49: "other-ground",
    50: "building",
    51: "fence",
    52: "other-structure",
    60: "lane-marking",
    70: "vegetation",
    71: "trunk",
    72: "terrain",
    80: "pole",
    81: "traffic-sign",
    99: "other-object",
    252: "moving-car",
    253: "moving-bicyclist",
    254: "moving-person",
    255: "moving-motorcyclist",
    256: "moving-on-rails",
    257: "moving-bus",
    258: "moving-truck",
    259: "moving-other-vehicle",
}

# learning_map_inv: 20-class id -> raw id
LEARNING_MAP_INV = (0, 10, 11, 15, 18, 20, 30, 31, 32, 40, 44, 48, 49, 50, 51, 70, 71, 72, 80, 81)
SEMANTIC_NAMES = tuple(RAW_NAMES[r] for r in LEARNING_MAP_INV)
NUM_SEMANTIC = len(LEARNING_MAP_INV)

# moving raw classes fold into their static twins for the semantic map
MOVING_TO_STATIC = {252: 10, 253: 31, 254: 30, 255: 32, 256: 20, 257: 20, 258: 18, 259: 20}
# classes whose instances can move (for --movable-only)
MOVABLE_RAW = frozenset({10, 11, 13, 15, 16, 18, 20, 30, 31, 32, *range(252, 260)})


def _lut(mapping: dict[int, int], size: int = 260) -> np.ndarray:
    lut = np.zeros(size, dtype=np.int64)
    for k, v in mapping.items():
        lut[k] = v
    return lut


def _semantic_map() -> dict[int, int]:
    m = {raw: i for i, raw in enumerate(LEARNING_MAP_INV)}
    m[0] = 0
    m[1] = 0
    m[52] = 0
    m[99] = 0
    m[60] = m[40]  # lane-marking -> road
    m[13] = m[20]  # bus -> other-vehicle
    m[16] = m[20]  # on-rails -> other-vehicle
    for moving, static in MOVING_TO_STATIC.items():
        m[moving] = m[static]
    return m


_SEM_LUT = _lut(_semantic_map())


def semantic_of(raw: np.ndarray) -> np.ndarray:
    """Raw labels (semantic part or full uint32) -> the raw semantic id (value & 0xFFFF)."""
    return np.asarray(raw, dtype=np.uint32) & 0xFFFF


def to_mos(raw: np.ndarray) -> np.ndarray:
    """Raw SemanticKITTI labels -> MOS classes 0 unlabeled (0, 1), 1 static (9, 10..99, ...), 2 moving (251..259)."""
    sem = semantic_of(raw).astype(np.int64)
    out = np.full(sem.shape, MOS_STATIC, dtype=np.int64)
    out[(sem == 0) | (sem == 1)] = MOS_UNLABELED
    out[(sem >= 251) & (sem <= 259)] = MOS_MOVING
    return out


def to_semantic20(raw: np.ndarray) -> np.ndarray:
    """Raw SemanticKITTI labels -> the 20 learning classes (moving classes fold into their static twins)."""
    sem = semantic_of(raw).astype(np.int64)
    sem = np.where(sem < _SEM_LUT.size, sem, 0)
    return _SEM_LUT[sem]


def mos_to_raw(mos: np.ndarray) -> np.ndarray:
    """MOS classes -> raw prediction values (9 static, 251 moving; class 0 becomes static)."""
    return np.where(np.asarray(mos) == MOS_MOVING, PRED_MOVING, PRED_STATIC).astype(np.uint32)


def is_moving_raw(raw: np.ndarray) -> np.ndarray:
    sem = semantic_of(raw)
    return (sem >= 251) & (sem <= 259)
