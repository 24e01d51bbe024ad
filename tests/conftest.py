"""Shared test fixtures. Real KITTI scans are read from ../shared/data, never copied into the repository."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = Path(os.environ.get("SGMOS_SHARED_DATA", REPO.parent / "shared" / "data"))
KITTI_ROOT = SHARED_DATA / "semantickitti-00-real"
KITTI_SEQ = KITTI_ROOT / "sequences" / "00"


@pytest.fixture(scope="session")
def kitti_seq() -> Path:
    """The six real SemanticKITTI scans of sequence 00 (read-only)."""
    if not (KITTI_SEQ / "velodyne").is_dir():
        pytest.fail(f"shared test data not found at {KITTI_SEQ}; set SGMOS_SHARED_DATA")
    return KITTI_SEQ


@pytest.fixture(scope="session")
def kitti_root() -> Path:
    return KITTI_ROOT
