"""The scan-source protocol every input format implements (KITTI folder, MCAP, ROS bags)."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np


@dataclass
class Scan:
    """One LiDAR sweep as read from a source.

    points: (N, 4) float32 x, y, z, intensity in the sensor frame, in the source's point order.
    stamp: scan time in seconds. labels: raw SemanticKITTI uint32 labels, when the source has them.
    point_times: (N,) float64 seconds relative to ``stamp`` (for deskewing), when the source has them.
    ring: (N,) the driver's beam number of each point, when the source has one; ``ring_order`` says what it
    counts ('laser', 'row' or 'ascending': io/point_layouts.py).
    """

    name: str
    points: np.ndarray
    stamp: float
    labels: np.ndarray | None = None
    point_times: np.ndarray | None = None
    ring: np.ndarray | None = None
    ring_order: str = "laser"


@runtime_checkable
class ScanSource(Protocol):
    """A sequence of scans in time order, read lazily (never the whole log in memory)."""

    path: Path

    @property
    def kind(self) -> str:
        """Short name of the format: 'kitti', 'mcap', 'ros2-bag', 'ros1-bag'."""
        ...

    def __len__(self) -> int: ...

    def __iter__(self) -> Iterator[Scan]: ...

    @property
    def has_labels(self) -> bool: ...

    @property
    def points_ref(self) -> str | None:
        """A folder of KITTI .bin files named like the scans that a store may reference instead of copying."""
        ...

    def dataset_poses(self) -> np.ndarray | None:
        """(N, 4, 4) LiDAR-frame poses shipped with the data, or None."""
        ...

    def describe(self) -> dict[str, Any]:
        """What the manifest records about the source (kind, path, sequence, topic, ...)."""
        ...
