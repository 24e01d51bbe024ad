"""The README's set-up line, run as written: simulate a log, `run` it with the demo checkpoint, `evaluate`.

The line is read from README.md's set-up block (its first line, as `.ci/run` reads the second), its
`sgmos-tools` commands run in ``--work`` (so its ``out/`` lands there), and `evaluate --json` gives the figure a
newcomer sees first. ``--compare NAME=CKPT`` reruns the same log with another checkpoint in place of ``demo``
(the log is simulated once). Writes one JSON that `benchmarks/readme_tables.py` renders into the README.

    python benchmarks/setup_line.py --work out/setup --compare previous=out/previous.pt \
        --json-out benchmarks/results/setup-line.json
"""

from __future__ import annotations

import argparse
import json
import shlex
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]


def readme_commands(readme: Path = ROOT / "README.md") -> list[list[str]]:
    """The ``sgmos-tools`` commands of the set-up block's first line, in order, as argument lists."""
    text = readme.read_text()
    block = text.split("<!-- BEGIN setup -->", 1)[1].split("<!-- END setup -->", 1)[0]
    lines = [ln for ln in block.splitlines() if ln.strip() and not ln.startswith("```")]
    cmds = [shlex.split(part) for part in lines[0].split("&&")]
    return [c for c in cmds if c and c[0] == "sgmos-tools"]


def with_model(cmd: list[str], model: str, tag: str) -> list[str]:
    """``cmd`` with ``--model demo`` replaced by ``model`` and its ``out/run`` paths by ``out/run-TAG``."""
    out = [model if prev == "--model" else a for prev, a in zip(["", *cmd[:-1]], cmd, strict=True)]
    return [a.replace("out/run", f"out/run-{tag}") if tag else a for a in out]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--work", type=Path, default=Path("out/setup"))
    ap.add_argument("--compare", nargs="*", default=[], help="NAME=CKPT: the same log with another checkpoint")
    ap.add_argument("--json-out", type=Path, default=None)
    a = ap.parse_args()
    cmds = readme_commands()
    if not any(c[1] == "evaluate" for c in cmds) or not any("--model" in c for c in cmds):
        raise SystemExit("error: README.md's set-up line has no `--model` run and `evaluate` to measure")
    a.work.mkdir(parents=True, exist_ok=True)
    exe = str(Path(sys.executable).with_name("sgmos-tools"))
    models = [("demo", "demo", "")]
    for spec in a.compare:
        name, _, path = spec.partition("=")
        if not name or not path:
            raise SystemExit(f"error: --compare {spec!r}: expected NAME=CKPT")
        models.append((name, str(Path(path).resolve()), name))
    rows: list[dict[str, Any]] = []
    for i, (name, model, tag) in enumerate(models):
        t0 = time.perf_counter()
        result: dict[str, Any] = {}
        for cmd in cmds:
            if cmd[1] == "simulate" and i > 0:
                continue  # one log for every checkpoint
            argv = [exe, *with_model(cmd, model, tag)[1:]]
            if argv[1] in ("run", "simulate") and "--force" not in argv:
                argv.append("--force")  # a rerun replaces the last one's output
            if argv[1] == "evaluate":
                done = subprocess.run([*argv, "--json"], cwd=a.work, check=True, capture_output=True, text=True)
                result = json.loads(done.stdout)
            else:
                subprocess.run(argv, cwd=a.work, check=True, stdout=subprocess.DEVNULL)
        o = result["overall"]
        row = {"checkpoint": name, **{k: o[k] for k in ("iou_moving", "precision", "recall")},
               "seconds": round(time.perf_counter() - t0)}  # fmt: skip
        rows.append(row)
        print(json.dumps(row), flush=True)
    line = " && ".join(shlex.join(c) for c in cmds)
    rep = {"line": line, "rows": rows, "command": "python benchmarks/setup_line.py " + shlex.join(sys.argv[1:])}
    if a.json_out is not None:
        a.json_out.parent.mkdir(parents=True, exist_ok=True)
        tmp = a.json_out.with_name(f".{a.json_out.name}.tmp")
        tmp.write_text(json.dumps(rep, indent=1) + "\n")
        tmp.replace(a.json_out)
    print(json.dumps(rep, indent=1))


if __name__ == "__main__":
    main()
