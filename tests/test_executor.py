"""The executor module without Ray: option checks, retries of failed tasks, a pool rebuilt after a dead worker,
and the CLI's one-line errors for bad executor options."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from sgmos_tools.cli.main import app
from sgmos_tools.errors import ConfigError, InputError
from sgmos_tools.pipelines.executor import (
    FAULT_ENV,
    ProcessExecutor,
    SerialExecutor,
    Task,
    chunks,
    make_executor,
    run_one,
)


def _flaky(marker: str, value: int, progress=None) -> int:
    """Fails once (until its marker exists), then returns value * 2."""
    if not Path(marker).exists():
        Path(marker).write_text("failed once")
        raise RuntimeError("transient failure")
    return value * 2


def _square(x: int, progress=None) -> int:
    return x * x


def _bad_input(path: str, progress=None) -> None:
    raise InputError(path, "is broken")


def test_make_executor_checks_its_options() -> None:
    assert make_executor("serial").kind == "serial"
    assert make_executor("processes").kind == "processes"
    for kw in ({"kind": "dask"}, {"max_retries": -1}, {"gpus_per_task": -0.5}, {"ray_address": "auto"}):
        with pytest.raises(ConfigError):
            make_executor(**kw)
    with pytest.raises(ConfigError):
        chunks(10, 0)
    assert chunks(10, 4) == [range(0, 4), range(4, 8), range(8, 10)] and chunks(3, None) == [range(0, 3)]


def test_missing_ray_is_a_one_line_error(monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray now raises ImportError
    with pytest.raises(ConfigError, match=r'pip install "sgmos-tools\[ray\]"'):
        make_executor("ray")


def test_serial_retries_failures_but_not_bad_input(tmp_path: Path) -> None:
    ex = SerialExecutor(max_retries=1)
    assert ex.map([Task("a", _flaky, (str(tmp_path / "m"), 21))], "stage") == [42]
    assert len(ex.last_seconds) == 1
    with pytest.raises(InputError):  # an expected error is not retried
        run_one(ex, "bad", _bad_input, "x.bin")
    with pytest.raises(RuntimeError):
        SerialExecutor(max_retries=0).map([Task("b", _flaky, (str(tmp_path / "m2"), 1))], "stage")


def test_process_pool_reruns_the_tasks_of_a_dead_worker(tmp_path: Path, monkeypatch) -> None:
    marker = tmp_path / "killed"
    monkeypatch.setenv(FAULT_ENV, f"task 3|{marker}")
    tasks = [Task(f"task {i}", _square, (i,)) for i in range(6)]
    assert ProcessExecutor(workers=2, max_retries=1).map(tasks, "squares") == [i * i for i in range(6)]
    assert marker.read_text() == "task 3"  # its worker did exit once
    os.environ.pop(FAULT_ENV, None)


def test_cli_bad_executor_options_exit_2_in_one_line(tmp_path: Path) -> None:
    runner = CliRunner()
    for args in (
        ["segment", str(tmp_path), "--executor", "dask"],
        ["run", str(tmp_path), "--out", str(tmp_path / "o"), "--ray-address", "auto"],
        ["preprocess", str(tmp_path), "--out", str(tmp_path / "o"), "--max-retries", "-1"],
    ):
        r = runner.invoke(app, args)
        assert r.exit_code == 2, r.output
        assert "Traceback" not in r.output and ("executor" in r.output or "retries" in r.output)
