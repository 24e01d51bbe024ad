"""Shared test fixtures. Real scans are read from the shared test data, never copied into the repository.

The data are found through one place: ``SGMOS_TEST_DATA`` (default ``../shared/data`` beside the repository).
Tests that need them are skipped, with the path in the reason, when the folder is absent, so a clone anywhere
passes; CI sets ``SGMOS_REQUIRE_TEST_DATA=1`` so that there a missing folder fails instead of skipping.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
# the CLI runs in subprocesses too: they import this checkout, wherever they start and whatever else is installed
os.environ["PYTHONPATH"] = os.pathsep.join([str(REPO), *filter(None, [os.environ.get("PYTHONPATH")])])
TEST_DATA = Path(
    os.environ.get("SGMOS_TEST_DATA") or os.environ.get("SGMOS_SHARED_DATA") or REPO.parent / "shared" / "data"
)
KITTI_ROOT = TEST_DATA / "semantickitti-00-real"
KITTI_SEQ = KITTI_ROOT / "sequences" / "00"
OUSTER_ROOT = TEST_DATA / "ouster-os1-128-real"


def require_test_data(path: Path, what: str) -> Path:
    """``path`` when it exists; otherwise skip (or fail under ``SGMOS_REQUIRE_TEST_DATA=1``) naming it."""
    if path.exists():
        return path
    reason = f"{what} not found at {path} (set SGMOS_TEST_DATA to the shared test data folder)"
    if os.environ.get("SGMOS_REQUIRE_TEST_DATA") == "1":
        pytest.fail(reason)
    pytest.skip(reason)


@pytest.fixture(scope="session")
def kitti_seq() -> Path:
    """The six real SemanticKITTI scans of sequence 00 (read-only)."""
    return require_test_data(KITTI_SEQ / "velodyne", "real KITTI scans").parent


@pytest.fixture(scope="session")
def kitti_root(kitti_seq: Path) -> Path:
    """The SemanticKITTI dataset root holding the six real scans as sequence 00."""
    return KITTI_ROOT


@pytest.fixture(scope="session")
def ouster_root() -> Path:
    """Three real Ouster OS-1-128 frames with the sensor's metadata JSON (read-only)."""
    return require_test_data(OUSTER_ROOT / "sequences" / "00", "real Ouster frames").parents[1]


def pytest_terminal_summary(terminalreporter: pytest.TerminalReporter) -> None:
    """Report how many fuzz-catalogue cases ran (tests/fuzz_inputs.py counts them)."""
    import sys

    fuzz = sys.modules.get("fuzz_inputs")
    if fuzz is not None and fuzz.CASES:
        per_test = ", ".join(f"{k}: {v}" for k, v in fuzz.CASES.items())
        terminalreporter.write_line(f"fuzz catalogue: {sum(fuzz.CASES.values())} cases tried ({per_test})")
        outcomes = ", ".join(f"{k}: {v}" for k, v in sorted(fuzz.OUTCOMES.items()))
        terminalreporter.write_line(f"fuzz outcomes: {outcomes}")
