"""Model-free moving-point detection: a signed visibility test over a store's range images and poses."""

from .detector import Detection, GeometricDetector
from .params import GeometricParams, neighbour_offsets, neighbours, parse_overrides

__all__ = ["Detection", "GeometricDetector", "GeometricParams", "neighbour_offsets", "neighbours", "parse_overrides"]
