"""SemanticKITTI label tables against the dataset's own definitions (semantic-kitti.yaml, semantic-kitti-mos.yaml),
written out here by hand from those files, and the conversions on instance-carrying raw labels."""

from __future__ import annotations

import numpy as np

from sgmos_tools import labels as L  # noqa: N812 (short: the tables are read field by field)

# semantic-kitti.yaml "labels": raw id -> name
YAML_LABELS = {
    0: "unlabeled", 1: "outlier", 10: "car", 11: "bicycle", 13: "bus", 15: "motorcycle", 16: "on-rails",
    18: "truck", 20: "other-vehicle", 30: "person", 31: "bicyclist", 32: "motorcyclist", 40: "road",
    44: "parking", 48: "sidewalk", 49: "other-ground", 50: "building", 51: "fence", 52: "other-structure",
    60: "lane-marking", 70: "vegetation", 71: "trunk", 72: "terrain", 80: "pole", 81: "traffic-sign",
    99: "other-object", 252: "moving-car", 253: "moving-bicyclist", 254: "moving-person",
    255: "moving-motorcyclist", 256: "moving-on-rails", 257: "moving-bus", 258: "moving-truck",
    259: "moving-other-vehicle",
}  # fmt: skip
# semantic-kitti.yaml "learning_map": raw id -> 20-class id
YAML_LEARNING_MAP = {
    0: 0, 1: 0, 10: 1, 11: 2, 13: 5, 15: 3, 16: 5, 18: 4, 20: 5, 30: 6, 31: 7, 32: 8, 40: 9, 44: 10, 48: 11,
    49: 12, 50: 13, 51: 14, 52: 0, 60: 9, 70: 15, 71: 16, 72: 17, 80: 18, 81: 19, 99: 0, 252: 1, 253: 7,
    254: 6, 255: 8, 256: 5, 257: 5, 258: 4, 259: 5,
}  # fmt: skip
# semantic-kitti.yaml "learning_map_inv": 20-class id -> raw id
YAML_LEARNING_MAP_INV = {
    0: 0, 1: 10, 2: 11, 3: 15, 4: 18, 5: 20, 6: 30, 7: 31, 8: 32, 9: 40, 10: 44, 11: 48, 12: 49, 13: 50,
    14: 51, 15: 70, 16: 71, 17: 72, 18: 80, 19: 81,
}  # fmt: skip


def mos_of(sem: int) -> int:
    """semantic-kitti-mos.yaml: 0 and 1 -> 0 (unlabeled), 251..259 -> 2 (moving), every other id -> 1 (static)."""
    return 0 if sem in (0, 1) else 2 if 251 <= sem <= 259 else 1


def test_tables_are_the_datasets() -> None:
    assert L.RAW_NAMES == YAML_LABELS
    assert dict(enumerate(L.LEARNING_MAP_INV)) == YAML_LEARNING_MAP_INV
    assert tuple(YAML_LABELS[YAML_LEARNING_MAP_INV[i]] for i in range(20)) == L.SEMANTIC_NAMES
    assert L.NUM_SEMANTIC == 20
    assert (L.MOS_UNLABELED, L.MOS_STATIC, L.MOS_MOVING) == (0, 1, 2)
    assert L.MOS_NAMES == ("unlabeled", "static", "moving")
    assert (L.PRED_STATIC, L.PRED_MOVING) == (9, 251)
    # every moving class folds into the static class of the same learning id
    assert {m: YAML_LEARNING_MAP[s] for m, s in L.MOVING_TO_STATIC.items()} == {
        m: YAML_LEARNING_MAP[m] for m in range(252, 260)
    }
    assert frozenset({10, 11, 13, 15, 16, 18, 20, 30, 31, 32, *range(252, 260)}) == L.MOVABLE_RAW


def test_conversions_ignore_the_instance_bits() -> None:
    sem = np.array([*sorted(YAML_LEARNING_MAP), 9, 251, 300, 65535], dtype=np.uint32)
    raw = sem | (np.arange(sem.size, dtype=np.uint32) * 7 + 1) << 16  # instance ids in the upper half
    np.testing.assert_array_equal(L.semantic_of(raw), sem)
    np.testing.assert_array_equal(L.to_semantic20(raw), [YAML_LEARNING_MAP.get(int(s), 0) for s in sem])
    np.testing.assert_array_equal(L.to_mos(raw), [mos_of(int(s)) for s in sem])
    np.testing.assert_array_equal(L.is_moving_raw(raw), [251 <= s <= 259 for s in sem])
    assert L.to_mos(raw).dtype == np.int64 and L.to_semantic20(raw).dtype == np.int64


def test_every_semantic_id_maps_like_the_yaml() -> None:
    sem = np.arange(0, 300, dtype=np.uint32)
    np.testing.assert_array_equal(L.to_mos(sem), [mos_of(s) for s in range(300)])
    np.testing.assert_array_equal(L.to_semantic20(sem), [YAML_LEARNING_MAP.get(s, 0) for s in range(300)])
    np.testing.assert_array_equal(L.is_moving_raw(sem), [251 <= s <= 259 for s in range(300)])


def test_mos_to_raw_writes_static_or_moving() -> None:
    out = L.mos_to_raw(np.array([0, 1, 2, 2, 1]))
    np.testing.assert_array_equal(out, [9, 9, 251, 251, 9])
    assert out.dtype == np.uint32
