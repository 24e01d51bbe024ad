"""The geometric method on a small simulated sequence: finds the moving actors, leaves parked cars and static
structure alone.

Measured with the defaults on this sequence (seed 2, 24 scans, hdl64-512, dataset poses): moving IoU 90.3 %,
126 of 134 actor views found, 0.00 % of parked-car points and 0.08 % of static-structure points labelled moving.
The same figures came out again with this code (the sequence and detector are deterministic, so the run-to-run
noise is zero); the bands below allow a few points of float rounding, not a different result.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from geometric_fixtures import sim_sequence

from sgmos_tools.evaluation.mos import ConfusionMOS
from sgmos_tools.io.kitti_source import KittiSequence
from sgmos_tools.labels import MOS_MOVING, MOS_STATIC, MOVABLE_RAW, semantic_of, to_mos
from sgmos_tools.pipelines.preprocess import preprocess_source
from sgmos_tools.pipelines.segment_geometric import segment_geometric
from sgmos_tools.sensors import get_sensor
from sgmos_tools.store.predictions import read_prediction

SEED, FRAMES = 2, 24  # seed 7 is held apart for the README's report; 0-1 were used for tuning
IOU = 0.944  # measured 0.9445 (0.9132 with max_incidence 80, 0.9029 before the 3-D region growing)
FOUND = (132, 134)  # actor views found, of those with >= 30 points (126 before the 3-D growing)
NEAR, NEAR_RECALL = 8.0, 0.992  # moving-car points nearer than NEAR metres: recall measured 0.9916 (0.9492
# with the old max_incidence of 80 degrees), of 32,054
FP_STRUCTURE = 493 / 629_135  # measured 0.078 %; parked cars: 0 of 84,726 points


@pytest.fixture(scope="module")
def sim_store(tmp_path_factory: pytest.TempPathFactory):
    root = tmp_path_factory.mktemp("geo-sim")
    seq = sim_sequence(root / "sim", seed=SEED, frames=FRAMES)
    res = preprocess_source(
        KittiSequence(seq), root / "store", get_sensor("hdl64-512"), poses="dataset", report_drift=False
    )
    return res.store


@pytest.fixture(scope="module")
def predicted(sim_store, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("geo-pred")
    res = segment_geometric(sim_store, out)
    assert res.scans == FRAMES and res.skipped == 0
    return out


def _scan(store, pred: Path, i: int):
    raw = store.labels(i)
    p = read_prediction(pred, store.names[i], expected=store.num_points(i))
    return raw, to_mos(raw), to_mos(p), semantic_of(raw)


def test_moving_iou_above_floor(sim_store, predicted):
    conf = ConfusionMOS()
    for i in range(len(sim_store)):
        raw, _, _, _ = _scan(sim_store, predicted, i)
        conf.add(read_prediction(predicted, sim_store.names[i]), raw)
    assert conf.as_dict()["gt_moving"] > 10_000  # the sequence really has moving actors
    assert conf.iou_moving == pytest.approx(IOU, abs=0.005)


def test_parked_cars_and_structure_stay_static(sim_store, predicted):
    movable = np.array(sorted(MOVABLE_RAW))
    fp = {"car": [0, 0], "structure": [0, 0]}
    for i in range(len(sim_store)):
        _, gt, pred, sem = _scan(sim_store, predicted, i)
        static = gt == MOS_STATIC
        for key, m in (("car", static & (sem == 10)), ("structure", static & ~np.isin(sem, movable))):
            fp[key][0] += int(np.count_nonzero(pred[m] == MOS_MOVING))
            fp[key][1] += int(np.count_nonzero(m))
    assert fp["car"][1] > 10_000 and fp["structure"][1] > 100_000
    assert fp["car"][0] == 0
    assert fp["structure"][0] / fp["structure"][1] == pytest.approx(FP_STRUCTURE, rel=0.1)


def test_most_moving_actors_are_found(sim_store, predicted):
    """Per actor and scan where it shows at least 30 points, at least half of its points are labelled moving."""
    found = total = 0
    for i in range(len(sim_store)):
        raw, gt, pred, _ = _scan(sim_store, predicted, i)
        inst = raw >> 16
        for k in np.unique(inst[gt == 2]):
            m = (inst == k) & (gt == 2)
            if m.sum() >= 30:
                total += 1
                found += int(np.mean(pred[m] == MOS_MOVING) >= 0.5)
    assert total == FOUND[1]
    assert found == pytest.approx(FOUND[0], abs=2)


def test_probabilities_agree_with_classes(sim_store, predicted):
    for i in (0, len(sim_store) // 2, len(sim_store) - 1):
        _, _, pred, _ = _scan(sim_store, predicted, i)
        prob = np.load(predicted / f"{sim_store.names[i]}.prob.npy").astype(np.float32)
        assert prob[pred == MOS_MOVING].mean() > 0.5 > prob[pred == MOS_STATIC].mean()


def test_fused_parallel_counts_equal_the_per_pair_states(sim_store):
    # detect() counts FREE / HIT over all neighbours in one parallel kernel; the per-pair classify path (the
    # unit-tested test) counted in numpy must give the same numbers, for a scan with neighbours on both sides
    from sgmos_tools.detect import GeometricDetector
    from sgmos_tools.detect.normals import range_image_normals

    det = GeometricDetector(sim_store)
    for t in (0, 12):
        xyz = sim_store.points(t)[:, :3].astype(np.float64)
        row, col = sim_store.pixels(t)
        on = row >= 0
        active = on & (np.linalg.norm(xyz, axis=1) >= det.params.ego_range)
        normals = np.full(xyz.shape, np.nan, dtype=np.float32)
        normals[on] = range_image_normals(np.asarray(sim_store.range_image(t)))[row[on], col[on]]
        offsets, states = det.states(t, xyz, normals, active)
        ref_free, ref_hit = det.states_counts(offsets, states)
        fast_free, fast_hit = det.counts(t, xyz, normals, active)
        assert ref_free.shape == (2, xyz.shape[0]) and ref_free.sum() > 0 and ref_hit.sum() > 0
        np.testing.assert_array_equal(fast_free, ref_free)
        np.testing.assert_array_equal(fast_hit, ref_hit)


def test_scans_detected_at_once_in_threads_give_the_same_labels(sim_store):
    # segment runs one scan per core on one detector (lanes); its caches fill from either thread, and every
    # pair's pose depends on its two scans only, so the labels and probabilities equal a detector's on its own
    from concurrent.futures import ThreadPoolExecutor

    from sgmos_tools.detect import GeometricDetector
    from sgmos_tools.detect.params import neighbours

    shared, alone = GeometricDetector(sim_store), GeometricDetector(sim_store)
    with ThreadPoolExecutor(2) as pool:
        got = list(pool.map(shared.detect, (12, 13)))
    assert all((min(13, j), max(13, j)) in shared.pairs._pairs for j in neighbours(13, len(sim_store), shared.params))
    for det, t in zip(got, (12, 13), strict=True):
        ref = alone.detect(t)
        np.testing.assert_array_equal(det.mos, ref.mos)
        np.testing.assert_array_equal(det.prob, ref.prob)


def test_lane_labels_equal_serial_ones_and_leave_numba_threads(sim_store, tmp_path, monkeypatch):
    # segment labels one scan per core, each lane on one numba thread; the files must be those of the serial
    # path, written from more than one lane, and the main thread's numba thread count, which the first scan's
    # parallel test uses, must be left as it was on either path
    import threading

    import numba

    import sgmos_tools.pipelines.segment_geometric as sg
    from sgmos_tools.pipelines.segment_geometric import geometric_meta, label_scans
    from sgmos_tools.store.predictions import prepare_predictions_dir, write_prediction

    writers: set[str] = set()

    def recording_write(*args, **kwargs):
        writers.add(threading.current_thread().name)
        return write_prediction(*args, **kwargs)

    monkeypatch.setattr(sg, "write_prediction", recording_write)
    before = numba.get_num_threads()
    outs = {}
    for mode, lanes in (("lanes", 3), ("serial", 1)):
        monkeypatch.setattr(sg, "numba_threads", lambda n=lanes: n)
        writers.clear()
        out = tmp_path / mode
        prepare_predictions_dir(out, geometric_meta(sim_store, sg.GeometricParams()), force=False)
        label_scans(sim_store, out, {}, range(10, 16))
        assert numba.get_num_threads() == before
        lane_writers = writers - {threading.main_thread().name}
        assert len(lane_writers) >= (2 if mode == "lanes" else 0) and (mode == "lanes" or not lane_writers)
        outs[mode] = out
    names = sorted(p.name for p in outs["serial"].iterdir() if p.suffix in (".label", ".npy"))
    assert len(names) == 12  # six scans, labels and probabilities
    for name in names:
        assert (outs["lanes"] / name).read_bytes() == (outs["serial"] / name).read_bytes(), name


def test_corrupt_pixels_file_is_refused_in_one_line(sim_store, tmp_path):
    # the detector's kernels index images by the store's pixels without bounds checks: the store's reader
    # refuses a pixels file of the wrong shape or outside the image, naming the file, and segment says so in one
    # line without writing the bad scan's labels
    import shutil

    from typer.testing import CliRunner

    from sgmos_tools.cli.main import app
    from sgmos_tools.errors import StoreError
    from sgmos_tools.store import open_store

    root = tmp_path / "store"
    shutil.copytree(sim_store.root, root)
    store = open_store(root)
    path = root / "pixels" / f"{store.names[3]}.npy"
    rc = np.load(path)
    rc[1, rc[0] >= 0] += store.sensor.W  # every column off the image
    np.save(path, rc)
    with pytest.raises(StoreError, match="digest mismatch"):  # the recorded digest catches it first
        store.pixels(3)
    (root / "digests.jsonl").unlink()  # a store written before digests were recorded: the bounds check alone
    store = open_store(root)
    with pytest.raises(StoreError, match="outside the"):
        store.pixels(3)
    np.save(path, rc[:, :-5])  # truncated
    with pytest.raises(StoreError, match="shape"):
        store.pixels(3)
    out = tmp_path / "pred"
    res = CliRunner().invoke(app, ["segment", str(root), "--method", "geometric", "--out", str(out)])
    assert res.exit_code != 0 and "Traceback" not in res.output
    assert path.name in res.output and len([ln for ln in res.output.splitlines() if "pixels" in ln]) == 1
    assert not (out / f"{store.names[3]}.label").exists()


def test_close_passing_cars_are_found_on_their_roofs(sim_store):
    """Issue 22, part 3: a car passing within a few metres shows the sensor mostly its roof and bonnet, level
    surfaces it sees at 81-88 degrees' incidence. With no FREE evidence beyond 80 degrees (the old max_incidence)
    those points could never be moving; 89 degrees admits them and the noise band (r tan(incidence)) still
    protects the ground."""
    from sgmos_tools.detect import GeometricDetector, GeometricParams

    def near_recall(params: GeometricParams) -> tuple[float, int]:
        det = GeometricDetector(sim_store, params)
        hit = total = 0
        for t in range(len(sim_store)):
            raw = sim_store.labels(t)
            near = np.linalg.norm(sim_store.points(t)[:, :3], axis=1) < NEAR
            m = near & ((raw & 0xFFFF) == 252)  # moving-car
            hit += int(np.count_nonzero(det.detect(t).moving[m]))
            total += int(np.count_nonzero(m))
        return hit / max(total, 1), total

    now, total = near_recall(GeometricParams())
    before, _ = near_recall(GeometricParams(max_incidence=80.0))
    assert total > 20_000  # the sequence has close passes
    assert now == pytest.approx(NEAR_RECALL, abs=0.004)
    assert 1.0 - now <= (1.0 - before) / 3  # the incidence rule is what dropped them: misses 5.1 % -> 0.8 %
