"""Model-free moving-point detection: a signed visibility test over a store's range images and poses."""

from .detector import Detection, GeometricDetector
from .params import GEOMETRIC_COLUMNS, GeometricParams, neighbour_offsets, neighbours, parse_overrides

__all__ = [
    "GEOMETRIC_COLUMNS",
    "Detection",
    "GeometricDetector",
    "GeometricParams",
    "neighbour_offsets",
    "neighbours",
    "parse_overrides",
]
