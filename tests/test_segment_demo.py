"""The packaged demo checkpoint on a simulated sequence it never saw (its town and traffic come from another seed):
segment, then evaluate, gives the moving IoU stated in the README (section training)."""

from __future__ import annotations

from pathlib import Path

import pytest
from sgmos_tools.pipelines.evaluate import evaluate_predictions
from sgmos_tools.pipelines.segment import segment_store
from training_fixtures import torch_one_thread  # noqa: F401 (autouse fixture)

from sgmos_tools.models.checkpoint import load_checkpoint
from sgmos_tools.training.demo import demo_checkpoint
from sgmos_tools.training.simdata import simulated_store

# README, section training: the demo checkpoint on simulated seed 21, scans 0..11 (hdl64-512): moving IoU 58.0 %
# (all 40 scans the demo script evaluates: 45.4 %). The tolerance allows for float rounding between machines;
# a change of the simulator's towns or traffic would move the figure more and must update the README.
HELD_OUT_SEED, FRAMES = 21, 12
STATED_IOU = 0.580


def test_demo_checkpoint_is_small_and_describes_itself() -> None:
    path = demo_checkpoint()
    assert path.is_file(), "the demo checkpoint is missing; run benchmarks/train_demo.py"
    assert path.stat().st_size < 30 * 2**20
    model, meta = load_checkpoint(path)
    assert (model.sensor.H, model.sensor.W) == (64, 512)
    assert meta["provenance"]["stage"] == "mos"
    sim = meta["provenance"]["simulated"]
    assert HELD_OUT_SEED not in sim["train_seeds"] and sim["val_seed"] != HELD_OUT_SEED


def test_segment_then_evaluate_on_a_held_out_sequence(tmp_path: Path) -> None:
    store = simulated_store(tmp_path / "held-out", seed=HELD_OUT_SEED, frames=FRAMES)
    r = segment_store(store, tmp_path / "pred", model_path="demo", device="cpu", batch=4)
    assert r.scans == FRAMES
    ev = evaluate_predictions(tmp_path / "pred", store.root).overall
    assert ev.iou_moving == pytest.approx(STATED_IOU, abs=0.015)
