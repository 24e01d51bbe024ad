"""Classes and surface materials of the simulated world: SemanticKITTI raw ids and LiDAR albedo per class."""

from __future__ import annotations

# Raw SemanticKITTI semantic ids (labels.RAW_NAMES)
ROAD, SIDEWALK, TERRAIN = 40, 48, 72
BUILDING, FENCE, POLE, TRAFFIC_SIGN = 50, 51, 80, 81
TRUNK, VEGETATION = 71, 70
CAR, BICYCLIST, PERSON = 10, 31, 30
MOVING_CAR, MOVING_BICYCLIST, MOVING_PERSON = 252, 253, 254

# The moving twin of every class an actor can have.
MOVING_TWIN = {CAR: MOVING_CAR, BICYCLIST: MOVING_BICYCLIST, PERSON: MOVING_PERSON}

# Albedo (fraction of the beam returned at normal incidence) per class, roughly like KITTI remissions:
# dark asphalt, brighter concrete and plants, retro-reflective signs.
ALBEDO = {
    ROAD: 0.16,
    SIDEWALK: 0.30,
    TERRAIN: 0.38,
    BUILDING: 0.42,
    FENCE: 0.35,
    POLE: 0.45,
    TRAFFIC_SIGN: 0.95,
    TRUNK: 0.28,
    VEGETATION: 0.50,
    CAR: 0.55,
    BICYCLIST: 0.40,
    PERSON: 0.35,
}
