"""segment / run --method dufomap: the DUFOMap peer behind our interface, on a small simulated store. Its labels
equal a direct call of the dufomap package on the same points and poses; every reader of predictions takes them;
resume and refusals as for the geometric method; without the extra, a one-line install hint (exit 2)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from geometric_fixtures import sim_sequence
from typer.testing import CliRunner

from sgmos_tools.cli.main import app
from sgmos_tools.errors import ConfigError, StoreError
from sgmos_tools.labels import MOS_MOVING, to_mos
from sgmos_tools.pipelines.preprocess import preprocess_input
from sgmos_tools.store import SequenceStore
from sgmos_tools.store.predictions import read_meta, read_prediction

ROOT = Path(__file__).resolve().parents[1]
FRAMES = 12
runner = CliRunner()
needs_dufomap = pytest.mark.skipif(
    __import__("importlib").util.find_spec("dufomap") is None,
    reason='the [peers] extra is not installed (pip install -e ".[test,peers]")',
)


@pytest.fixture(scope="module")
def store(tmp_path_factory: pytest.TempPathFactory) -> SequenceStore:
    root = tmp_path_factory.mktemp("dufomap")
    seq = sim_sequence(root / "sim", seed=3, frames=FRAMES)
    (res,) = preprocess_input(seq, root / "store", sensor="hdl64-512", poses="dataset")
    return res.store


def reference_labels(store: SequenceStore) -> list[np.ndarray]:
    """DUFOMap as its own main.py runs it (0.1 m, d_s 0.2, d_p 2, points 0.2-50 m, propagation on, clustering
    off), written here without the adapter: points moved to the world frame with numpy, then run and segment."""
    from dufomap import dufomap

    d = dufomap(0.1, 0.2, 2, num_threads=1)
    world = []
    for i in range(len(store)):
        xyz = store.points(i)[:, :3].astype(np.float64)
        T = store.pose(i).astype(np.float64)
        w = xyz @ T[:3, :3].T + T[:3, 3]
        r = np.linalg.norm(xyz, axis=1)
        d.run(w[(r > 0.2) & (r < 50.0)], T, cloud_transform=False)
        world.append((w, T))
    d.oncePropagateCluster(if_propagate=True, if_cluster=False)
    return [np.asarray(d.segment(w, T, cloud_transform=False)) for w, T in world]


def _truth(store: SequenceStore) -> np.ndarray:
    """Every scan's ground-truth moving mask, concatenated (the simulator labels every point)."""
    labels = [store.labels(i) for i in range(len(store))]
    assert all(raw is not None for raw in labels)
    return np.concatenate([to_mos(raw) == MOS_MOVING for raw in labels if raw is not None])


def _predictions(out: Path, store: SequenceStore) -> list[np.ndarray]:
    return [read_prediction(out, n, expected=store.num_points(i)) for i, n in enumerate(store.names)]


@needs_dufomap
def test_cli_labels_equal_the_package_called_directly(store: SequenceStore) -> None:
    # one thread on both sides: DUFOMap's threaded integration is not reproducible bit for bit (see below)
    res = runner.invoke(app, ["segment", str(store.root), "--method", "dufomap", "--threads", "1", "--quiet"])
    assert res.exit_code == 0, res.output
    assert f"segment: {FRAMES} scans (0 already done)" in res.output
    ours = _predictions(store.predictions_dir, store)
    ref = reference_labels(store)
    moving = 0
    for i, (pred, want) in enumerate(zip(ours, ref, strict=True)):
        assert set(np.unique(pred)) <= {9, 251}
        np.testing.assert_array_equal(pred == 251, want == 1, err_msg=f"scan {i}")
        moving += int(np.count_nonzero(want == 1))
    truth = _truth(store)
    hit = np.concatenate(ours) == 251
    # a real answer, not all-static or all-moving: DUFOMap finds most of the simulated movers, few false ones
    assert 0.5 * truth.sum() < np.count_nonzero(hit & truth) and np.count_nonzero(hit & ~truth) < 0.01 * truth.sum()
    meta = read_meta(store.predictions_dir)
    assert meta is not None and meta["method"] == "dufomap" and meta["dufomap_version"] == "1.1.1"
    assert meta["params"] == {"resolution": 0.1, "d_s": 0.2, "d_p": 2, "min_range": 0.2, "max_range": 50.0,
                              "propagate": True, "cluster": False, "hit_extension": True,
                              "ray_passthrough_hits": False}  # fmt: skip
    assert moving > 0


@needs_dufomap
def test_every_reader_of_predictions_takes_its_labels(store: SequenceStore, tmp_path: Path) -> None:
    """evaluate, build-map, evaluate-map, export and render on DUFOMap's predictions, unchanged."""
    pred = tmp_path / "pred"
    assert runner.invoke(app, ["segment", str(store.root), "--method", "dufomap", "-o", str(pred), "-q"]).exit_code == 0
    ev = runner.invoke(app, ["evaluate", str(pred), "--gt", str(store.root), "--json"])
    assert ev.exit_code == 0, ev.output
    hit = np.concatenate(_predictions(pred, store)) == 251
    truth = _truth(store)
    iou = np.count_nonzero(hit & truth) / np.count_nonzero(hit | truth)
    assert json.loads(ev.output)["overall"]["iou_moving"] == pytest.approx(iou)
    # the store's own predictions/ (the first test may have written them; here written afresh)
    assert runner.invoke(app, ["segment", str(store.root), "--method", "dufomap", "-q"]).exit_code == 0
    ply = tmp_path / "map.ply"
    bm = runner.invoke(app, ["build-map", str(store.root), "--drop-moving", "--voxel", "0", "-o", str(ply), "-q"])
    assert bm.exit_code == 0, bm.output
    em = runner.invoke(app, ["evaluate-map", str(ply), "--gt", str(store.root), "--json", "-q"])
    assert em.exit_code == 0, em.output
    scores = json.loads(em.output)
    assert scores["DA"] > 50 and scores["SA"] > 90
    ex = runner.invoke(app, ["export", str(store.root), "-o", str(tmp_path / "d.mcap"), "--no-map", "-q"])
    assert ex.exit_code == 0 and (tmp_path / "d.mcap").stat().st_size > 0, ex.output
    rd = runner.invoke(app, ["render", str(store.root), "-o", str(tmp_path / "d.png"), "--labels", "predictions"])
    assert rd.exit_code == 0 and (tmp_path / "d.png").stat().st_size > 0, rd.output


@needs_dufomap
def test_resume_threads_and_refusals(store: SequenceStore, tmp_path: Path) -> None:
    from sgmos_tools.pipelines.segment_dufomap import segment_dufomap

    out = tmp_path / "pred"
    first = segment_dufomap(store, out, threads=1)
    assert (first.scans, first.skipped) == (FRAMES, 0)
    labels = _predictions(out, store)
    (out / f"{store.names[4]}.label").unlink()
    again = segment_dufomap(store, out, threads=1)
    assert again.skipped == FRAMES - 1 and again.moving_points == first.moving_points
    np.testing.assert_array_equal(_predictions(out, store)[4], labels[4])
    # two threads: the same answer up to DUFOMap's threaded integration, which is not reproducible bit for bit
    # (measured on a loaded 2-core machine: 8 of 31,791 points of one scan of this store flipped, 0.025 %)
    two = segment_dufomap(store, tmp_path / "two", threads=2)
    assert two.scans == FRAMES
    agree = np.mean(np.concatenate(_predictions(tmp_path / "two", store)) == np.concatenate(labels))
    assert agree >= 0.999, agree
    assert segment_dufomap(store, out).skipped == FRAMES  # nothing left: no integration at all
    with pytest.raises(StoreError, match="other settings"):
        segment_dufomap(store, out, d_s=0.3)
    with pytest.raises(ConfigError, match="unknown DUFOMap parameter"):
        segment_dufomap(store, tmp_path / "other", voxel=0.1)
    bigger = segment_dufomap(store, out, force=True, d_p=1)  # a smaller erosion carves more
    assert bigger.skipped == 0 and bigger.moving_points >= first.moving_points


@needs_dufomap
def test_run_method_dufomap_from_a_store(store: SequenceStore, tmp_path: Path) -> None:
    out = tmp_path / "run"
    res = runner.invoke(app, ["run", str(store.root), "--out", str(out), "--method", "dufomap", "--json"])
    assert res.exit_code == 0, res.output
    (seq,) = json.loads(res.output)["sequences"]
    assert seq["method"] == "dufomap" and seq["scans"] == FRAMES and seq["map_points"] > 1000
    hit = np.concatenate(_predictions(store.predictions_dir, store)) == 251
    assert seq["moving_points"] == int(np.count_nonzero(hit)) > 0
    bad = runner.invoke(app, ["run", str(store.root), "--out", str(out), "--method", "dufomap", "--geo", "near=3"])
    assert bad.exit_code == 2 and "--geo" in bad.output


@pytest.mark.parametrize("command", ["segment", "run"])
def test_without_the_extra_one_line_names_the_install(store: SequenceStore, tmp_path: Path, command: str) -> None:
    """dufomap made unimportable (its sys.modules entry None, as when not installed): exit 2 and one line,
    before anything is written (run: before preprocessing)."""
    out = tmp_path / "out"
    args = [command, str(store.root), "--method", "dufomap", "--out", str(out)]
    code = (
        "import sys; sys.modules['dufomap'] = None\n"
        f"from sgmos_tools.cli.main import main\nsys.argv = {['sgmos-tools', *args]!r}\nmain()\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path,
                       env={**os.environ, "PYTHONPATH": str(ROOT)}, timeout=300)  # fmt: skip
    assert r.returncode == 2, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and 'pip install "sgmos-tools[peers]"' in lines[0], r.stderr
    assert not out.exists()


@needs_dufomap
def test_a_second_writer_is_refused_while_one_holds_the_store(store: SequenceStore, tmp_path: Path) -> None:
    """DUFOMap's segment takes the store's writer lock like the other methods: while another process holds the
    predictions folder, it refuses at once naming that process, and writes nothing; once the holder dies, it runs."""
    from sgmos_tools.errors import StoreLockedError
    from sgmos_tools.pipelines.segment_dufomap import segment_dufomap

    out = tmp_path / "held"
    code = "import sys, time; from sgmos_tools.store.lock import acquire; acquire(sys.argv[1], 'holder'); "
    code += "print('held', flush=True); time.sleep(120)"
    holder = subprocess.Popen([sys.executable, "-c", code, str(out)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "held"
        with pytest.raises(StoreLockedError, match=f"process {holder.pid} \\(holder\\)"):
            segment_dufomap(store, out, threads=1)
        assert not list(out.glob("*.label"))
    finally:
        holder.kill()
        holder.wait()
    assert segment_dufomap(store, out, threads=1).scans == FRAMES  # the kernel dropped the dead holder's lock
