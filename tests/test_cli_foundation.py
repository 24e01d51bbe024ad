"""The command line: preprocess and info end to end, --help/--version, one-line errors without tracebacks."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from typer.testing import CliRunner

from sgmos_tools import __version__
from sgmos_tools.cli.main import app

runner = CliRunner()


def test_version_and_help():
    r = runner.invoke(app, ["--version"])
    assert r.exit_code == 0 and __version__ in r.output
    for cmd in ("preprocess", "info"):
        r = runner.invoke(app, [cmd, "--help"])
        assert r.exit_code == 0 and "Examples" in r.output


def test_help_is_lazy():
    """--help must not import the heavy libraries."""
    code = (
        "import sys; from sgmos_tools.cli.main import app\n"
        "try:\n    app(['--help'])\nexcept SystemExit: pass\n"
        "heavy = [m for m in ('numba', 'torch', 'open3d', 'kiss_icp') if m in sys.modules]\n"
        "print('HEAVY', heavy)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert "HEAVY []" in out


def test_preprocess_and_info(kitti_seq, tmp_path):
    out = tmp_path / "S"
    args = ["preprocess", str(kitti_seq), "--out", str(out), "--sensor", "hdl64-512", "--poses", "dataset"]
    args += ["--frames", "0:3", "--quiet"]
    r = runner.invoke(app, args)
    assert r.exit_code == 0, r.output
    r = runner.invoke(app, ["info", str(out), "--json"])
    assert r.exit_code == 0
    data = json.loads(r.stdout)
    assert data["scans"] == 3 and data["sensor"]["name"] == "hdl64-512" and data["poses_source"] == "dataset"
    # a rerun resumes: every scan is skipped, none is written again
    before = {f: f.stat().st_mtime_ns for f in (out / "range").glob("*.npy")}
    r = runner.invoke(app, args)
    assert r.exit_code == 0, r.output
    assert len(before) == 3 and {f: f.stat().st_mtime_ns for f in (out / "range").glob("*.npy")} == before


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (["preprocess", "{missing}", "--out", "{tmp}/o"], "input not found"),
        (["preprocess", "{seq}", "--out", "{tmp}/o", "--sensor", "nope"], "unknown sensor 'nope'"),
        (["preprocess", "{seq}", "--out", "{tmp}/o", "--frames", "x"], "--frames"),
        (["info", "{tmp}"], "cannot tell the input"),
    ],
)
def test_errors_are_one_line(kitti_seq, tmp_path, args, match):
    args = [a.format(missing=tmp_path / "missing", tmp=tmp_path, seq=kitti_seq) for a in args]
    proc = subprocess.run([sys.executable, "-m", "sgmos_tools.cli.main", *args], capture_output=True, text=True)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error:") and match in lines[0], proc.stderr
    assert not (tmp_path / "o").exists()
