"""Colours for pictures: SemanticKITTI's class palette, a range colour map, and the MOS two-colour scheme."""

from __future__ import annotations

import numpy as np

# SemanticKITTI's semantic-kitti.yaml colour map, converted from its BGR to RGB.
_BGR = {
    0: (0, 0, 0), 1: (0, 0, 255), 10: (245, 150, 100), 11: (245, 230, 100), 13: (250, 80, 100),
    15: (150, 60, 30), 16: (255, 0, 0), 18: (180, 30, 80), 20: (255, 0, 0), 30: (30, 30, 255),
    31: (200, 40, 255), 32: (90, 30, 150), 40: (255, 0, 255), 44: (255, 150, 255), 48: (75, 0, 75),
    49: (75, 0, 175), 50: (0, 200, 255), 51: (50, 120, 255), 52: (0, 150, 255), 60: (170, 255, 150),
    70: (0, 175, 0), 71: (0, 60, 135), 72: (80, 240, 150), 80: (150, 240, 255), 81: (0, 0, 255),
    99: (255, 255, 50), 252: (245, 150, 100), 253: (200, 40, 255), 254: (30, 30, 255), 255: (90, 30, 150),
    256: (255, 0, 0), 257: (250, 80, 100), 258: (180, 30, 80), 259: (255, 0, 0),
}  # fmt: skip

SEMANTIC_LUT = np.zeros((260, 3), dtype=np.uint8)
for _k, (_b, _g, _r) in _BGR.items():
    SEMANTIC_LUT[_k] = (_r, _g, _b)

STATIC_RGB = np.array([150, 150, 150], dtype=np.uint8)
MOVING_RGB = np.array([230, 25, 30], dtype=np.uint8)
EMPTY_RGB = np.array([0, 0, 0], dtype=np.uint8)
# moving classes in the bird's-eye view: cars red, cyclists magenta, people cyan
MOVING_CLASS_RGB = {252: (235, 40, 40), 253: (230, 60, 230), 254: (40, 210, 240)}


def semantic_rgb(raw: np.ndarray) -> np.ndarray:
    """(N,) raw labels -> (N, 3) uint8 SemanticKITTI colours (unknown ids black)."""
    sem = np.asarray(raw, dtype=np.uint32) & 0xFFFF
    return SEMANTIC_LUT[np.where(sem < 260, sem, 0)]


def class_rgb(raw: np.ndarray) -> np.ndarray:
    """Colours of labels that may be plain predictions: 9 static grey, 251 moving red, classes by the palette."""
    sem = np.asarray(raw, dtype=np.uint32) & 0xFFFF
    rgb = SEMANTIC_LUT[np.where(sem < 260, sem, 0)]
    rgb[sem == 9] = STATIC_RGB
    rgb[sem == 251] = MOVING_RGB
    return rgb


def turbo(x: np.ndarray) -> np.ndarray:
    """A perceptual rainbow for values in [0, 1] (polynomial fit of Google's Turbo), as uint8 RGB."""
    x = np.clip(np.asarray(x, dtype=np.float64), 0.0, 1.0)
    r = 0.1357 + x * (4.5974 - x * (42.3277 - x * (130.5887 - x * (150.5666 - x * 58.1375))))
    g = 0.0914 + x * (2.1856 + x * (4.8052 - x * (14.0195 - x * (4.2109 + x * 2.7747))))
    b = 0.1067 + x * (12.5925 - x * (60.1097 - x * (109.0745 - x * (88.5066 - x * 26.8183))))
    return (np.clip(np.stack([r, g, b], axis=-1), 0.0, 1.0) * 255).astype(np.uint8)
