"""What a segmentation run did (both methods): scans, moving and total points, skipped scans, time, folder."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path


@dataclass
class SegmentResult:
    scans: int
    moving_points: int
    total_points: int
    skipped: int
    seconds: float
    out_dir: Path
    repaired: list[str] = field(default_factory=list)  # damaged predictions found on resuming, predicted again

    @property
    def moving_fraction(self) -> float:
        return self.moving_points / max(self.total_points, 1)

    @property
    def scans_per_second(self) -> float:
        return (self.scans - self.skipped) / max(self.seconds, 1e-9)
