"""The demo checkpoint shipped with the package: SG-MOS (SalsaNext width 8) trained on simulated 64 x 512 scans.

``--model demo`` names it on the command line; benchmarks/train_demo.py reproduces it.
"""

from __future__ import annotations

from pathlib import Path

DEMO_NAME = "demo"
DEMO_FILE = "sgmos-demo-hdl64-512.pt"


def demo_checkpoint() -> Path:
    """Path of the packaged demo checkpoint."""
    return Path(__file__).resolve().parents[1] / "assets" / DEMO_FILE


def resolve_model(path: str | Path) -> Path:
    """A checkpoint path as given, or the packaged demo checkpoint for the name 'demo'."""
    if str(path) == DEMO_NAME and not Path(path).exists():
        return demo_checkpoint()
    return Path(path)
