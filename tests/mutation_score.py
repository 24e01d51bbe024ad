"""Mutation score of the modules whose errors a user would not see at once (tests/README.md), with mutmut's operators.

For each module: every mutant mutmut 2.5.1 makes is listed; a seeded sample of them (all when fewer) is tested by
writing the mutant into the file, running that module's test files (``pytest -x``) and restoring the file. A mutant
is killed when the tests fail in any way (mutmut itself counts only exit code 1; an import error caught at collection
is a kill too) or run past the timeout. Numba caches a kernel keyed on its own file, not on spherical.py, so every
run gets an empty NUMBA_CACHE_DIR. Run it on a copy of the repository (it rewrites the sources while it runs)::

    python tests/mutation_score.py --root /tmp/copy --sample 20 --out scores.json
    python tests/mutation_score.py --root /tmp/copy-later --survivors-of scores.json --out after.json
"""

from __future__ import annotations

import argparse
import difflib
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

# module -> the test files that judge it (bounded: the machine is shared)
TESTS: dict[str, list[str]] = {
    "sgmos_tools/io/ros/pointcloud2.py": ["tests/test_pointcloud2.py"],
    "sgmos_tools/io/kitti.py": ["tests/test_kitti_io.py"],
    "sgmos_tools/labels.py": ["tests/test_labels.py", "tests/test_metrics.py", "tests/test_training_data.py"],
    "sgmos_tools/evaluation/mos.py": ["tests/test_metrics.py"],
    "sgmos_tools/evaluation/map.py": ["tests/test_map_metrics.py", "tests/test_map_build.py"],
    "sgmos_tools/projection/spherical.py": ["tests/test_projection.py", "tests/test_projection_torch.py"],
    "sgmos_tools/models/knn.py": ["tests/test_knn.py"],
}


def mutants(path: Path, original: str) -> list:
    """Every mutant mutmut makes of one file (its RelativeMutationID)."""
    from mutmut import ALL, Context, list_mutations

    return list_mutations(Context(source=original, mutation_id=ALL, filename=str(path)))


def mutated_source(path: Path, original: str, mid) -> str:
    """The original text with this one mutant (given the text: the file on disk may hold the previous mutant)."""
    from mutmut import Context, mutate

    text, _ = mutate(Context(source=original, mutation_id=mid, filename=str(path)))
    return text


def run_tests(root: Path, files: list[str], timeout: float) -> tuple[str, float]:
    """'killed', 'survived' or 'timeout' for the sources as they are now under ``root``."""
    files = [f for f in files if (root / f.partition("::")[0]).exists()]  # a file, or a file::test
    if not files:
        raise SystemExit(f"none of the test files is under {root}")
    cache = tempfile.mkdtemp(prefix="nbc-")
    env = {**os.environ, "NUMBA_CACHE_DIR": cache, "PYTHONDONTWRITEBYTECODE": "1"}
    cmd = [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:randomly", "-p", "no:cacheprovider", *files]
    t0 = time.perf_counter()
    try:
        rc = subprocess.run(cmd, cwd=root, env=env, capture_output=True, timeout=timeout, check=False).returncode
        status = "survived" if rc == 0 else "killed"
    except subprocess.TimeoutExpired:
        status = "timeout"
    finally:
        shutil.rmtree(cache, ignore_errors=True)
    return status, time.perf_counter() - t0


def score_module(root: Path, module: str, sample: int, seed: int, earlier: dict | None = None) -> dict:
    """Test a seeded sample of one module's mutants; the file is restored whatever happens.

    With ``earlier`` (this module's result of a run with fewer tests) only its survivors are tested again; its
    killed mutants count as killed (the tests only grew), so before and after judge the very same mutants."""
    path = root / module
    original = path.read_text()
    ids = mutants(path, original)
    picked = sorted(random.Random(seed).sample(range(len(ids)), min(sample, len(ids)))) if sample else range(len(ids))
    kept: list[dict] = []
    if earlier is not None:
        assert earlier["mutants"] == len(ids), "the module changed since the earlier run"
        kept = [dict(r, status=r["status"] + " (earlier)") for r in earlier["results"] if r["status"] != "survived"]
        picked = [r["index"] for r in earlier["results"] if r["status"] == "survived"]
    base, base_s = run_tests(root, TESTS[module], timeout=3600)
    if base != "survived":
        raise SystemExit(f"{module}: the tests fail without a mutation ({base})")
    results = []
    try:
        for i in picked:
            text = mutated_source(path, original, ids[i])
            path.write_text(text)
            status, secs = run_tests(root, TESTS[module], timeout=max(240.0, 10 * base_s))
            diff = [
                line
                for line in difflib.unified_diff(original.splitlines(), text.splitlines(), lineterm="", n=0)
                if line[:1] in "+-" and line[:3] not in ("+++", "---")
            ]
            results.append({"index": i, "line": ids[i].line_number + 1, "status": status, "diff": diff})
            print(f"{module} #{i} line {ids[i].line_number + 1}: {status} ({secs:.0f} s)", flush=True)
    finally:
        path.write_text(original)
    results = sorted(kept + results, key=lambda r: r["index"])
    killed = sum(r["status"] != "survived" for r in results)
    return {
        "module": module,
        "tests": TESTS[module],
        "mutants": len(ids),
        "tested": len(results),
        "killed": killed,
        "score": round(100.0 * killed / max(len(results), 1), 1),
        "baseline_s": round(base_s, 1),
        "results": results,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", type=Path, required=True, help="a copy of the repository (its sources are rewritten)")
    ap.add_argument("--sample", type=int, default=20, help="mutants per module (0: all)")
    ap.add_argument("--seed", type=int, default=15)
    ap.add_argument("--modules", nargs="*", default=list(TESTS))
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--tests", nargs="*", default=[], help="MODULE=FILE,FILE: other test files for a module")
    ap.add_argument("--survivors-of", type=Path, help="an earlier run's json: test only its survivors again")
    a = ap.parse_args()
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(1))  # so a stopped run restores the file it mutated
    for spec in a.tests:
        module, _, files = spec.partition("=")
        TESTS[module] = files.split(",")
    out = json.loads(a.out.read_text()) if a.out.exists() else {}
    earlier = json.loads(a.survivors_of.read_text()) if a.survivors_of else {}
    for m in a.modules:
        out[m] = score_module(a.root.resolve(), m, a.sample, a.seed, earlier.get(m) if a.survivors_of else None)
        a.out.write_text(json.dumps(out, indent=1))
        print(f"== {m}: {out[m]['killed']}/{out[m]['tested']} killed ({out[m]['score']} %)", flush=True)


if __name__ == "__main__":
    main()
