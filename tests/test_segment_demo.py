"""The packaged demo checkpoint on simulated sequences it never saw (their towns and traffic come from other seeds):
segment, then evaluate, gives the moving IoU stated in docs/network.md, on scans fired by a real beam
table as a user would simulate and preprocess them, and on the old grid-fired scans."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from training_fixtures import torch_one_thread  # noqa: F401 (autouse fixture)

from sgmos_tools import get_sensor
from sgmos_tools.models.checkpoint import load_checkpoint
from sgmos_tools.pipelines.evaluate import evaluate_predictions
from sgmos_tools.pipelines.preprocess import preprocess_input
from sgmos_tools.pipelines.segment import segment_store
from sgmos_tools.sim.writer import write_sequence
from sgmos_tools.training.demo import demo_checkpoint
from sgmos_tools.training.simdata import simulated_store

# docs/network.md. Both figures are deterministic on one machine; the tolerance allows for float rounding
# between machines; a change of the simulator's towns, traffic or beam tables would move them more and must update
# docs/network.md. (1) Seed 7 fired by the HDL-64E beam table, scans 0..7, as `simulate --sensor hdl64e-beams` and
# `preprocess --sensor hdl64-512 --poses dataset --force` give them: moving IoU 88.2 % (the checkpoint before the
# free-space input: 20.9 %). (2) Seed 21 grid-fired (hdl64-512, the old simulator mode), scans 0..11: 82.1 % (before:
# 51.0 %).
FIRED_SENSOR, FIRED_SEED, FIRED_FRAMES, FIRED_IOU = "hdl64e-beams", 7, 8, 0.882
HELD_OUT_SEED, FRAMES = 21, 12
STATED_IOU = 0.821
HELD_OUT_SENSOR = "vlp16-beams"
SELF_PAIRED_SHARE = 0.1  # measured 0.033 (2,832 of 86,144 calls); the checkpoint before the free-space input 1.08


def test_demo_checkpoint_is_small_and_describes_itself() -> None:
    path = demo_checkpoint()
    assert path.is_file(), "the demo checkpoint is missing; run benchmarks/train_demo.py"
    assert path.stat().st_size < 30 * 2**20
    model, meta = load_checkpoint(path)
    assert (model.sensor.H, model.sensor.W) == (64, 512)
    assert (model.sensor.name, model.sensor.projection) == ("hdl64-512", "uniform")  # what segment / run expect
    assert meta["provenance"]["stage"] == "mos"
    sim = meta["provenance"]["simulated"]
    for seed in (HELD_OUT_SEED, FIRED_SEED):
        assert seed not in sim["train_seeds"] and sim["val_seed"] != seed
    fired = [get_sensor(name) for name in sim["fired"]]  # published tables, some thinned to every k-th beam
    assert len(fired) >= 3 and all(s.beams is not None and s.projection == "beams" for s in fired)
    held_out = get_sensor(HELD_OUT_SENSOR).beams
    assert HELD_OUT_SENSOR not in sim["fired"] and all(s.beams != held_out for s in fired)


@pytest.fixture(scope="module")
def fired_store(tmp_path_factory: pytest.TempPathFactory) -> Any:
    """Held-out seed 7 fired by the HDL-64E table and preprocessed into the demo's image, as a user would."""
    root = tmp_path_factory.mktemp("fired")
    write_sequence(root / "sim", frames=FIRED_FRAMES, sensor=FIRED_SENSOR, seed=FIRED_SEED, sweep_motion=False)
    (res,) = preprocess_input(
        root / "sim" / "sequences" / "00",
        root / "store",
        sensor="hdl64-512",
        poses="dataset",
        workers=1,
        force=True,  # the declared 64 x 2080 table image is not the checkpoint's: forced, as a user must
    )
    return res.store


def test_segment_then_evaluate_table_fired_scans_of_a_held_out_seed(fired_store: Any, tmp_path: Path) -> None:
    r = segment_store(fired_store, tmp_path / "pred", model_path="demo", device="cpu", batch=4)
    assert r.scans == FIRED_FRAMES
    ev = evaluate_predictions(tmp_path / "pred", fired_store.root).overall
    assert ev.iou_moving == pytest.approx(FIRED_IOU, abs=0.015)


def test_segment_then_evaluate_on_a_held_out_sequence(tmp_path: Path) -> None:
    store = simulated_store(tmp_path / "held-out", seed=HELD_OUT_SEED, frames=FRAMES)
    r = segment_store(store, tmp_path / "pred", model_path="demo", device="cpu", batch=4)
    assert r.scans == FRAMES
    ev = evaluate_predictions(tmp_path / "pred", store.root).overall
    assert ev.iou_moving == pytest.approx(STATED_IOU, abs=0.015)


def test_static_world_figure_of_the_demo_checkpoint(tmp_path: Path) -> None:
    # issue 24's static-world check, as docs/network.md reports it: seed 21 with every actor frozen (nothing moves),
    # grid-fired hdl64-512, scans 0..7. Measured for the shipped checkpoint: 0.365 % of the 253,507 points and
    # 1.02 % of the 55,251 parked-car points called moving (the targets: 0.5 % and 5 %); the checkpoint
    # before the free-space input called 6.17 % and 22.8 %.
    from sgmos_tools.evaluation.by_class import ClassCounts
    from sgmos_tools.store.predictions import read_prediction

    store = simulated_store(tmp_path / "frozen", seed=HELD_OUT_SEED, frames=8, sensor="hdl64-512", actors="frozen")
    segment_store(store, tmp_path / "pred", model_path="demo", device="cpu", batch=4)
    counts = ClassCounts()
    for i in range(len(store)):
        counts.add(read_prediction(tmp_path / "pred", store.names[i], expected=store.num_points(i)), store.labels(i))
    d = counts.as_dict()
    assert d["static_points"] == pytest.approx(253_507, rel=0.01)
    assert d["share"] == pytest.approx(0.00365, abs=0.0005)
    assert d["parked_car_share"] == pytest.approx(0.0102, abs=0.003)


def test_demo_compares_the_scans_rather_than_labelling_by_class(fired_store: Any) -> None:
    # issue 24: pair every scan with itself (identity motion, so the inputs hold no motion at all) and the demo's
    # moving calls must mostly vanish; a network that labels by class keeps them (the checkpoint before the
    # free-space input kept 108 % of them here). Held-out seed 7, HDL-64E table, scans 1..7.
    import contextlib
    from unittest import mock

    import numpy as np
    import torch

    from sgmos_tools.labels import MOS_MOVING, to_mos
    from sgmos_tools.training import inference

    store, scans = fired_store, list(range(1, FIRED_FRAMES))
    model, _ = load_checkpoint(demo_checkpoint())

    def moving(self_paired: bool) -> np.ndarray:
        with contextlib.ExitStack() as stack:
            if self_paired:  # the window code and the feature cache both see the pairing
                for target in (
                    "sgmos_tools.store.windows.previous_index",
                    "sgmos_tools.training.inference.previous_index",
                ):
                    stack.enter_context(mock.patch(target, lambda t, k, length=None: t))
            preds = inference.predict_store(model, store, scans, device=torch.device("cpu"))
            return np.concatenate([p.mos == MOS_MOVING for p in preds])

    usual, alone = moving(False), moving(True)
    gt = np.concatenate([to_mos(store.labels(i)) == MOS_MOVING for i in scans])
    tp, tp_alone = np.count_nonzero(usual & gt), np.count_nonzero(alone & gt)
    assert usual.sum() > 0 and tp > 0.5 * usual.sum()
    assert alone.sum() < SELF_PAIRED_SHARE * usual.sum()
    assert tp_alone < SELF_PAIRED_SHARE * tp


@pytest.mark.parametrize(
    ("poses", "refine", "false_positives"),
    [("kiss-icp", True, (10, 60)), ("dataset", True, (10, 60)), ("dataset", False, (2700, 3700))],
)
def test_demo_on_real_kitti_frame_0(
    kitti_seq: Path, tmp_path: Path, poses: str, refine: bool, false_positives: tuple
) -> None:
    # issue 24's real-data figure, as benchmarks/static_world.py reports it: the six real KITTI 00 scans preprocessed
    # into the demo's image with KISS-ICP's poses and with KITTI's own (GPS/INS); frame 0 (its next scans as adjacent
    # ones) has a labelled motorcyclist of 88 points. Measured, with the scan-to-scan poses refined (segment's
    # default): all 88 found and 27 labelled static points called moving, with either poses. Without refinement,
    # KITTI's poses give 3,206 (KITTI's relative poses are off the scans by about 16 cm and 0.13 deg per scan here)
    # and KISS-ICP's 278; the checkpoint before the free-space input called 29,175 and 30,121 with 81 found.
    import numpy as np

    from sgmos_tools.io.kitti import read_label
    from sgmos_tools.labels import MOS_MOVING, to_mos
    from sgmos_tools.store.predictions import read_prediction

    (res,) = preprocess_input(kitti_seq, tmp_path / "store", sensor="hdl64-512", poses=poses, force=True)
    segment_store(res.store, tmp_path / "pred", model_path="demo", device="cpu", batch=2, refine_poses=refine)
    raw = read_label(kitti_seq / "labels" / "000000.label")
    called = to_mos(read_prediction(tmp_path / "pred", res.store.names[0], expected=raw.size)) == MOS_MOVING
    gt = to_mos(raw)
    assert np.count_nonzero(gt == MOS_MOVING) == 88
    assert np.count_nonzero(called & (gt == MOS_MOVING)) >= 86
    low, high = false_positives
    assert low <= np.count_nonzero(called & (gt != MOS_MOVING) & ((raw & 0xFFFF) > 0)) <= high
