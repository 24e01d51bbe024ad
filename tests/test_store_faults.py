"""The fault catalogue of a store (issue 25): damaged, missing, read-only, full disk, two writers.

Two small stores made through the CLI: ``m`` from an MCAP log with per-point times (points, raw points, point
times copied in, geometric predictions) and ``k`` from a KITTI folder with labels (points referenced). Each fault is
made on a copy; the CLI runs in subprocesses and must end in exit 0 or 2 with one line (no traceback, no signal),
`verify` must name every damaged file and nothing on a whole store, a resumed `preprocess` / `segment` must give
back the clean bytes, and no file that was already there may change (checked by digest).
"""

from __future__ import annotations

import hashlib
import json
import os
import resource
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from robust_fixtures import Cli, kitti_folder, room_scan, write_labels, write_mcap, xyzi

from sgmos_tools.errors import StoreDamagedError, StoreLockedError
from sgmos_tools.io.kitti import write_poses
from sgmos_tools.store import open_store
from sgmos_tools.store.lock import LOCK_FILE, acquire, holder
from sgmos_tools.store.predictions import read_prediction, read_probability
from sgmos_tools.store.verify import verify_store

N = 5
SENSOR = "vlp16"
HOWS = ("truncated", "zero-length", "wrong-dtype", "wrong-shape", "missing", "garbled")


def run(*args: str | Path, fsize: int | None = None, read_only: bool = False, timeout: float = 300) -> Cli:
    """``sgmos-tools ARGS`` in a fresh interpreter; ``fsize``: a file-size limit (``ulimit -f``) in bytes;
    ``read_only``: without root's power to write where the modes forbid it (so a chmod-ed store is read-only)."""
    env = {**os.environ, "COLUMNS": "400", "NO_COLOR": "1"}
    cmd = [sys.executable, "-m", "sgmos_tools.cli.main", *map(str, args)]
    if read_only and os.geteuid() == 0:
        if shutil.which("setpriv") is None:
            pytest.skip("running as root without setpriv: cannot make a store read-only")
        cmd = ["setpriv", "--bounding-set", "-dac_override,-dac_read_search", "--inh-caps", "-dac_override", *cmd]

    def limit() -> None:
        if fsize is not None:
            resource.setrlimit(resource.RLIMIT_FSIZE, (fsize, fsize))

    p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env, check=False, preexec_fn=limit)
    return Cli(p.returncode, p.stdout, p.stderr)


def ends_well(r: Cli, *names: str) -> bool:
    """Exit 0, or exit 2 with one 'error:' line naming ``names``; never a traceback or a signal."""
    if "Traceback" in r.out + r.err or r.rc < 0:
        return False
    if r.rc == 0:
        return True
    lines = [ln for ln in r.err.strip().splitlines() if ln.strip() and not ln.lstrip().startswith("warning:")]
    errors = [ln for ln in lines if ln.startswith("error:")]
    return r.rc == 2 and len(errors) == 1 and all(n in errors[0] for n in names)


def one_line_error(r: Cli, *names: str) -> bool:
    return r.rc == 2 and ends_well(r, *names)


def digests(root: Path) -> dict[str, str]:
    """sha256 of every file below ``root`` by relative path (the lock file left out: it holds a pid)."""
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file() and p.name != LOCK_FILE
    }


def damage(path: Path, how: str) -> None:
    """Make one of the catalogue's faults in ``path``."""
    data = path.read_bytes()
    if how == "truncated":
        path.write_bytes(data[: len(data) // 2 + 1])
    elif how == "zero-length":
        path.write_bytes(b"")
    elif how == "missing":
        path.unlink()
    elif how == "garbled":  # same size, bytes near the end flipped (past any header)
        b = bytearray(data)
        for k in range(max(len(b) - 8, 0), len(b)):
            b[k] ^= 0x5A
        path.write_bytes(bytes(b))
    elif path.suffix == ".npy":
        a = np.load(path)
        if how == "wrong-dtype":
            np.save(path, a.astype(np.float64 if a.dtype != np.float64 else np.float32))
        else:  # wrong-shape: one column fewer
            np.save(path, np.ascontiguousarray(a[..., :-1]))
    elif how == "wrong-dtype":  # raw records: not a whole number of them any more
        path.write_bytes(data + b"\0\0")
    else:  # wrong-shape: one point fewer
        path.write_bytes(data[: -16 if path.suffix == ".bin" else -4])


@pytest.fixture(scope="module")
def clean(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The sources, the two clean stores, and a pose file (all made through the CLI)."""
    base = tmp_path_factory.mktemp("faults")
    scans, pts = [], []
    for i in range(N):
        p, sweep = room_scan(i)
        scans.append({**xyzi(p), "t": sweep.astype(np.float32)})
        pts.append(p)
    write_mcap(base / "log.mcap", scans)
    poses = np.tile(np.eye(4), (N, 1, 1))
    poses[:, 0, 3] = 0.3 * np.arange(N)
    write_poses(base / "poses.txt", poses)
    write_labels(kitti_folder(base / "kitti", pts), pts)
    paths = {"base": base, "log": base / "log.mcap", "kitti": base / "kitti", "poses": base / "poses.txt"}
    for name, src in (("m", "log"), ("k", "kitti")):
        r = run("preprocess", paths[src], "--out", base / name, "--sensor", SENSOR, "--poses", paths["poses"])
        assert r.rc == 0, r.err
        paths[name] = base / name
    r = run("segment", base / "m", "--method", "geometric")
    assert r.rc == 0, r.err
    return paths


def preprocess_args(clean: dict[str, Path], name: str, out: Path) -> list[str | Path]:
    src = clean["log" if name == "m" else "kitti"]
    return ["preprocess", src, "--out", out, "--sensor", SENSOR, "--poses", clean["poses"]]


def copy(clean: dict[str, Path], name: str, tmp_path: Path) -> Path:
    out = tmp_path / name
    shutil.copytree(clean[name], out)
    return out


# the files of every kind, and a CLI reader that reads it (None: no command reads it; the Python API does)
KINDS: list[tuple[str, str, list[str] | None]] = [
    ("m", "range/000002.npy", ["render", "{S}", "--frame", "2", "--labels", "none", "--out", "{T}/a.png"]),
    ("m", "index/000001.npy", ["render", "{S}", "--frame", "1", "--labels", "predictions", "--out", "{T}/a.png"]),
    ("m", "pixels/000003.npy", ["segment", "{S}", "--method", "geometric", "--out", "{T}/pred"]),
    ("m", "points/000001.bin", ["export", "{S}", "--out", "{T}/a.mcap"]),
    ("m", "raw_points/000002.bin", None),
    ("m", "point_times/000003.npy", None),
    ("m", "poses.npy", ["info", "{S}"]),
    ("m", "times.npy", ["info", "{S}"]),
    ("m", "predictions/000002.label", ["export", "{S}", "--out", "{T}/a.mcap"]),
    ("m", "predictions/000001.prob.npy", ["export", "{S}", "--out", "{T}/a.mcap"]),
    ("k", "labels/000002.label", ["render", "{S}", "--frame", "2", "--labels", "ground-truth", "--out", "{T}/a.png"]),
]


def test_verify_finds_nothing_on_whole_stores(clean: dict[str, Path]) -> None:
    for name in ("m", "k"):
        before = digests(clean[name])
        r = run("verify", clean[name])
        assert r.rc == 0 and r.out == "" and "is whole" in r.err, r.err
        j = run("info", clean[name], "--verify", "--json")
        assert j.rc == 0 and json.loads(j.out)["ok"] is True
        assert digests(clean[name]) == before  # reading changes nothing


@pytest.mark.parametrize("how", HOWS)
def test_verify_names_every_damaged_file(clean: dict[str, Path], tmp_path: Path, how: str) -> None:
    """Every kind of file damaged the same way at once: one line for each, naming it and the rebuilding command."""
    for name in ("m", "k"):
        store = copy(clean, name, tmp_path)
        hit = [rel for s, rel, _ in KINDS if s == name]
        for rel in hit:
            damage(store / rel, how)
        r = run("verify", store)
        assert r.rc == 2 and "Traceback" not in r.out + r.err, r.err
        lines = r.out.strip().splitlines()
        assert len(lines) == len(hit), r.out
        for rel in hit:
            line = next(ln for ln in lines if ln.startswith(f"{store / rel}:"))
            assert "rebuild: `sgmos-tools " in line
            want = "segment" if rel.startswith("predictions/") else "preprocess"
            assert f"sgmos-tools {want} " in line
        report = json.loads(run("verify", store, "--json").out)
        assert {d["path"] for d in report["damage"]} == {str(store / rel) for rel in hit}


@pytest.mark.parametrize(("name", "rel", "reader"), KINDS, ids=[k[1] for k in KINDS])
def test_readers_turn_damage_into_one_line(
    clean: dict[str, Path], tmp_path: Path, name: str, rel: str, reader: list[str] | None
) -> None:
    """Each kind damaged each way: the Python API raises StoreDamagedError naming the file; a CLI reader of it
    exits 2 with one line naming it (one way per kind, in turn), and nothing else in the store changes."""
    store = copy(clean, name, tmp_path / "api")
    i = int(Path(rel).name[:6]) if "/" in rel else 0
    for how in HOWS:
        shutil.copy2(clean[name] / rel, store / rel)
        damage(store / rel, how)
        with pytest.raises(StoreDamagedError, match=Path(rel).name):
            s = open_store(store)
            kind = rel.split("/", maxsplit=1)[0]
            if kind == "predictions":
                if rel.endswith(".label"):
                    read_prediction(s.predictions_dir, s.names[i], expected=s.num_points(i))
                else:
                    read_probability(store / rel, expected=s.num_points(i))
            elif kind in ("poses.npy", "times.npy"):
                _ = s.poses if kind == "poses.npy" else s.times
            else:
                {
                    "range": s.range_image,
                    "index": s.index_map,
                    "pixels": s.pixels,
                    "points": s.points,
                    "raw_points": s.raw_points,
                    "point_times": s.point_times,
                    "labels": s.labels,
                }[kind](i)
        if kind not in ("predictions", "raw_points", "point_times"):
            with pytest.raises(StoreDamagedError, match=Path(rel).name):
                open_store(store)[i]  # the whole scan at once
    if reader is None:
        return
    how = HOWS[[k[1] for k in KINDS if k[2] is not None].index(rel) % len(HOWS)]  # each way in turn
    store = copy(clean, name, tmp_path / "cli")
    damage(store / rel, how)
    before = digests(store)
    args = [a.replace("{S}", str(store)).replace("{T}", str(tmp_path)) for a in reader]
    r = run(*args)
    assert one_line_error(r, Path(rel).name, "rebuild:"), (how, r.rc, r.err)
    assert digests(store) == before


def test_manifest_faults(clean: dict[str, Path], tmp_path: Path) -> None:
    """A manifest with a field missing or of the wrong type, or garbled: one line from every reader and verify."""
    cases = {
        "no scans": lambda m: m.pop("scans"),
        "points a string": lambda m: m["scans"][0].update(points="many"),
        "sensor a list": lambda m: m.update(sensor=[1, 2]),
        "has_labels a string": lambda m: m.update(has_labels="yes"),
    }
    for what, change in cases.items():
        store = copy(clean, "m", tmp_path / what.replace(" ", "_"))
        m = json.loads((store / "manifest.json").read_text())
        change(m)
        (store / "manifest.json").write_text(json.dumps(m))
        before = digests(store)
        for args in (["info", store], ["segment", store, "--method", "geometric"]):
            r = run(*args)
            assert one_line_error(r, "manifest.json"), (what, args[0], r.err, r.out)
        v = run("verify", store)
        assert v.rc == 2 and "Traceback" not in v.err and v.out.count("manifest.json") == 1, (what, v.out, v.err)
        assert digests(store) == before
    store = copy(clean, "m", tmp_path / "garbled")
    (store / "manifest.json").write_bytes(b'{"format": "sgmos-st')
    assert one_line_error(run("info", store), "manifest.json")
    v = run("verify", store)
    assert v.rc == 2 and v.out.count("manifest.json") == 1 and "corrupt manifest" in v.out


def test_resumed_preprocess_rewrites_damaged_scans_to_the_clean_bytes(clean: dict[str, Path], tmp_path: Path) -> None:
    for name in ("m", "k"):
        store = copy(clean, name, tmp_path)
        want = digests(store)
        kinds = [rel for s, rel, _ in KINDS if s == name and not rel.startswith(("predictions", "poses", "times"))]
        for rel, how in zip(kinds, HOWS * 2, strict=False):
            damage(store / rel, how)
        r = run(*preprocess_args(clean, name, store))
        assert r.rc == 0 and "Traceback" not in r.err, r.err
        assert f"rewrote {len({Path(k).stem for k in kinds})} damaged scan(s)" in r.err, r.err
        got = digests(store)
        assert set(got) == set(want)
        assert {f for f in want if got[f] != want[f]} <= {"manifest.json"}  # its creation time alone
        m0 = json.loads((clean[name] / "manifest.json").read_text())
        m1 = json.loads((store / "manifest.json").read_text())
        assert {k: v for k, v in m0.items() if k != "created"} == {k: v for k, v in m1.items() if k != "created"}
        assert run("verify", store).rc == 0


def test_resumed_segment_rewrites_damaged_predictions(clean: dict[str, Path], tmp_path: Path) -> None:
    store = copy(clean, "m", tmp_path)
    want = digests(store)
    damage(store / "predictions/000002.label", "truncated")
    damage(store / "predictions/000004.prob.npy", "garbled")
    r = run("segment", store, "--method", "geometric")
    assert r.rc == 0, r.err
    assert "rewrote 2 damaged prediction(s)" in r.err and "3 already done" in r.err, r.err
    assert digests(store) == want
    assert run("verify", store).rc == 0


def test_labels_renamed_into_place_but_never_recorded_are_labelled_again(
    clean: dict[str, Path], tmp_path: Path
) -> None:
    """A worker killed between a prediction's rename and its journal record leaves labels nothing vouches for
    (seen once under load, with a process pool whose broken pool killed the other worker mid-write): a resumed
    segment labels that scan again instead of keeping them."""
    from sgmos_tools.store.files import DIGEST_FILE

    store = copy(clean, "m", tmp_path)
    want = digests(store)
    journal = store / "predictions" / DIGEST_FILE
    kept = [line for line in journal.read_text().splitlines() if '"000003.label"' not in line]
    assert len(kept) < len(journal.read_text().splitlines())
    journal.write_text("\n".join(kept) + "\n")
    label = store / "predictions/000003.label"
    label.write_bytes(np.full(label.stat().st_size // 4, 9, dtype="<u4").tobytes())  # whole, plausible, unrecorded
    r = run("segment", store, "--method", "geometric")
    assert r.rc == 0, r.err
    assert digests(store) == want  # the labels and the compacted journal as a clean run leaves them
    assert run("verify", store).rc == 0


def test_read_only_store(clean: dict[str, Path], tmp_path: Path) -> None:
    """Readers work; writers exit 2 with one line; nothing changes."""
    store = copy(clean, "m", tmp_path)
    damage(store / "range/000001.npy", "truncated")
    before = digests(store)
    for p in [store, *store.rglob("*")]:
        p.chmod(p.stat().st_mode & ~0o222)
    try:
        assert run("verify", store, read_only=True).rc == 2
        assert run("info", store, read_only=True).rc == 0
        r = run(*preprocess_args(clean, "m", store), read_only=True)
        assert one_line_error(r, "read-only"), r.err
        r = run("segment", store, "--method", "geometric", read_only=True)
        assert one_line_error(r, "read-only"), r.err
        # a read-only shared store segmented into a folder of one's own: works, the damaged scan named
        (tmp_path / "mine").mkdir()
        (tmp_path / "mine").chmod(0o777)
        r = run("segment", store, "--method", "geometric", "--out", tmp_path / "mine" / "pred", read_only=True)
        assert one_line_error(r, "range/000001.npy"), r.err
        assert digests(store) == before
    finally:
        for p in [store, *store.rglob("*")]:
            p.chmod(p.stat().st_mode | 0o200)


def test_full_disk_mid_write(clean: dict[str, Path], tmp_path: Path) -> None:
    """A file-size limit (ulimit -f) under the size of a range image: a new store and a resumed one both end in
    one line naming the file, the resumed one losing nothing; with room again the resume completes."""
    r = run(*preprocess_args(clean, "m", tmp_path / "new"), fsize=100_000)
    assert one_line_error(r, "cannot write"), r.err
    store = copy(clean, "m", tmp_path)
    want = digests(store)
    damage(store / "range/000003.npy", "missing")
    damage(store / "predictions/000001.label", "missing")
    before = digests(store)
    r = run(*preprocess_args(clean, "m", store), fsize=100_000)
    assert one_line_error(r, "range/000003.npy", "cannot write"), r.err
    after = digests(store)
    assert {f: h for f, h in after.items() if f != "digests.jsonl"} == {
        f: h for f, h in before.items() if f != "digests.jsonl"
    }
    assert run(*preprocess_args(clean, "m", store)).rc == 0
    assert run("segment", store, "--method", "geometric").rc == 0
    assert {f for f, h in digests(store).items() if want.get(f) != h} <= {"manifest.json"}  # its creation time


def test_two_writers_never_both_run(clean: dict[str, Path], tmp_path: Path) -> None:
    """A holder of the lock (another process) makes a second writer exit 2 naming its pid, readers still read;
    kill -9 of the holder frees the lock."""
    store = copy(clean, "m", tmp_path)
    code = (
        "import sys, time; from sgmos_tools.store.lock import acquire; "
        f"acquire({str(store)!r}, 'preprocess'); print('held', flush=True); time.sleep(120)"
    )
    holder_p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        assert holder_p.stdout is not None and holder_p.stdout.readline().strip() == "held"
        assert holder(store) == holder_p.pid
        before = digests(store)
        r = run(*preprocess_args(clean, "m", store))
        assert one_line_error(r, str(holder_p.pid)), r.err
        r = run("segment", store, "--method", "geometric", "--force")
        assert one_line_error(r, str(holder_p.pid)), r.err
        assert run("verify", store).rc == 0  # readers never wait
        assert digests(store) == before
        with pytest.raises(StoreLockedError, match=str(holder_p.pid)):
            acquire(store, "test")
    finally:
        holder_p.send_signal(signal.SIGKILL)
        holder_p.wait()
    deadline = time.monotonic() + 10
    while holder(store) is not None and time.monotonic() < deadline:
        time.sleep(0.1)  # the kernel drops the lock with the process
    assert holder(store) is None
    with acquire(store, "test"):
        assert holder(store) is not None
    assert run(*preprocess_args(clean, "m", store)).rc == 0


def test_two_writers_started_at_once(clean: dict[str, Path], tmp_path: Path) -> None:
    """Two `preprocess` runs of the same new store started together: one writes it, the other exits 2 naming the
    holder (or, started after the first finished, resumes it with nothing to do); the store is whole."""
    out = tmp_path / "new"
    env = {**os.environ, "COLUMNS": "400", "NO_COLOR": "1"}
    cmd = [sys.executable, "-m", "sgmos_tools.cli.main", *map(str, preprocess_args(clean, "m", out))]
    procs = [subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env) for _ in "ab"]
    results = [Cli(p.wait(300), *p.communicate()) for p in procs]
    assert all(ends_well(r) for r in results), [r.err for r in results]
    assert any(r.rc == 0 for r in results)
    for r in results:
        if r.rc == 2:
            assert "is being written by process" in r.err, r.err
    assert verify_store(out).ok
    assert run("verify", out).rc == 0


def test_a_journal_line_cut_short_by_a_kill_costs_only_its_own_record(tmp_path: Path) -> None:
    from sgmos_tools.store.files import DIGEST_FILE, DigestJournal, read_digests

    j = DigestJournal(tmp_path)
    j.record("a.npy", b"aaaa")
    with (tmp_path / DIGEST_FILE).open("a") as f:
        f.write('{"f":"b.npy","si')  # a kill in the middle of an append
    j.record("c.npy", b"cc")
    got = read_digests(tmp_path)
    assert got is not None
    records, bad = got
    assert set(records) == {"a.npy", "c.npy"} and records["c.npy"][0] == 2 and bad == 1


def test_a_store_written_before_digests_opens_verifies_and_gets_them_on_resume(
    clean: dict[str, Path], tmp_path: Path
) -> None:
    """No digests.jsonl and no manifest entry (as stores written before): verify checks shapes and says so, finds
    structural damage, and a resumed preprocess records the digests again."""
    store = copy(clean, "m", tmp_path)
    (store / "digests.jsonl").unlink()
    m = json.loads((store / "manifest.json").read_text())
    del m["digests"]
    (store / "manifest.json").write_text(json.dumps(m))
    r = run("verify", store)
    assert r.rc == 0 and "digests were not recorded" in r.err, r.err
    assert open_store(store).range_image(1).shape[0] == 5
    damage(store / "index/000004.npy", "truncated")
    r = run("verify", store)
    assert r.rc == 2 and r.out.count("\n") == 1 and "index/000004.npy" in r.out, r.out
    assert run(*preprocess_args(clean, "m", store)).rc == 0
    report = verify_store(store)
    assert report.ok and report.digests
    assert digests(store)["index/000004.npy"] == digests(clean["m"])["index/000004.npy"]


def test_evaluate_and_build_map_refuse_a_garbled_prediction(clean: dict[str, Path], tmp_path: Path) -> None:
    """A prediction of the right size with flipped bytes: no silent wrong IoU or map, one line naming it."""
    store = copy(clean, "m", tmp_path)
    damage(store / "predictions/000003.label", "garbled")
    before = digests(store)
    pred = store / "predictions"
    r = run("evaluate", pred, "--gt", pred)
    assert one_line_error(r, "000003.label", "digest mismatch"), r.err
    r = run("build-map", store, "--out", tmp_path / "map.ply", "--drop-moving")
    assert one_line_error(r, "000003.label", "digest mismatch"), r.err
    assert digests(store) == before and not (tmp_path / "map.ply").exists()


def test_segment_refuses_a_garbled_range_image_it_only_maps(clean: dict[str, Path], tmp_path: Path) -> None:
    """The geometric method memory-maps its neighbours' range images: a garbled one (right size) is still caught
    (its digest is checked the first time it is mapped), not turned into wrong labels of the scans around it."""
    store = copy(clean, "m", tmp_path)
    damage(store / "range/000002.npy", "garbled")
    r = run("segment", store, "--method", "geometric", "--out", tmp_path / "pred")
    assert one_line_error(r, "range/000002.npy", "digest mismatch"), r.err
