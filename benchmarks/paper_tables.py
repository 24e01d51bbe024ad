"""Train every row of the paper's tables on simulated data with one fixed tiny budget; measured IoU beside the paper's.

1. render training, validation and held-out test sequences from the simulator (different seeds: different towns
   and traffic) with a small sensor (HDL-64E field of view, --rows x --cols),
2. train the semantic module once per module type (SalsaNext, RangeNet++) on the 20-class labels,
3. per row: a new network of that variant, semantic module taken from step 2 (frozen), MOS module trained for
   --epochs with the best validation epoch kept (seed --val-seed); rows without a semantic module train from
   scratch; SalsaNext(movable classes) is the semantic module alone,
4. segment the held-out sequence with each checkpoint and evaluate it (point-level moving IoU after the kNN vote):
   the reported figure, on data no choice was tuned on.

Resumable: finished rows are kept in WORK/results.json and a row's training resumes from its state file.

    nohup python benchmarks/paper_tables.py --work out/paper > out/paper.log 2>&1 &

Writes WORK/results.json and the Markdown table --md (default docs/paper_tables.md) that the README shows.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

ORDERINGS = (  # the paper's claims, as (better row, worse row, what it shows)
    ("sgmos", "rxyzi-range-residual", "features beat range residuals"),
    ("sgmos", "rxyzi-features-concat", "ASA beats concatenation"),
    ("sgmos", "rxyzi", "semantic features help"),
    ("sgmos", "rxyzi-feature-residuals", "features beat feature residuals"),
    ("sgmos", "ss-rangenet-mos-rangenet", "SalsaNext modules beat RangeNet++"),
)
SCAN_ROWS = tuple(f"scans-{n}" for n in range(3, 9))
# the rows the orderings need first (a run cut short still answers them); the heavy many-scan rows last
PRIORITY = ("sgmos", "rxyzi-range-residual", "rxyzi-features-concat", "noise-1", "rxyzi", "scans-3", "features")


def sensor_for(rows: int, cols: int) -> Any:
    """The HDL-64E field of view and statistics at a small resolution."""
    import dataclasses

    from sgmos_tools.sensors import get_sensor

    base = get_sensor("hdl64")
    return dataclasses.replace(base, name=f"hdl64-{rows}x{cols}", H=rows, W=cols)


def run_train(stores: list[Path], ckpt: Path, **kw: Any) -> Any:
    """One training run, resumed from its state file when an earlier invocation got that far."""
    from sgmos_tools.pipelines.train import state_path_for, train

    state = state_path_for(ckpt)
    if state.is_file():
        for k in ("init", "variant", "residuals", "n_scans"):
            kw.pop(k, None)
        return train(stores, ckpt, resume=state, **kw)
    return train(stores, ckpt, **kw)


def semantic_only(src: Path, dst: Path, width: int) -> None:
    """The SalsaNext(movable classes) row: the trained semantic module alone, as its own checkpoint."""
    from sgmos_tools.models.checkpoint import load_checkpoint, save_checkpoint
    from sgmos_tools.models.sgmos import SGMOS
    from sgmos_tools.models.variants import get_variant

    donor, meta = load_checkpoint(src)
    model = SGMOS(
        donor.sensor, width=width, semantic_width=donor.semantic_width, variant=get_variant("salsanext-movable")
    )
    assert model.semantic is not None and donor.semantic is not None
    model.semantic.load_state_dict(donor.semantic.state_dict())
    save_checkpoint(dst, model, provenance={**meta["provenance"], "made_by": "benchmarks/paper_tables.py"})


def test_iou(ckpt: Path, test: Any, work: Path, device: str, batch: int) -> dict[str, Any]:
    from sgmos_tools.pipelines.evaluate import evaluate_predictions
    from sgmos_tools.pipelines.segment import segment_store

    pred = work / f"pred-{ckpt.stem}"
    segment_store(test, pred, model_path=ckpt, device=device, batch=batch, force=True)
    return evaluate_predictions(pred, test.root).overall.as_dict()


def markdown(results: dict[str, Any], args: argparse.Namespace, seconds: float) -> str:
    from sgmos_tools.models.variants import PAPER_ROWS

    def pct(x: Any) -> str:
        return "-" if x is None else f"{100 * x:.1f}"

    lines = [
        f"Simulated data, {args.rows} x {args.cols} (HDL-64E field of view), width {args.width}; training seeds "
        f"{', '.join(map(str, args.train_seeds))} ({args.frames} scans each), best epoch of {args.epochs} chosen on "
        f"seed {args.val_seed} ({args.val_frames} scans), reported on held-out seed {args.test_seed} "
        f"({args.test_frames} scans, point-level moving IoU after the kNN vote). Semantic modules: "
        f"{args.semantic_epochs} epochs; no augmentation; batch {args.batch}. Wall time {seconds / 60:.0f} min on "
        f"{args.threads} torch thread(s) of a shared 2-core CPU; rows marked - were not reached within the "
        f"{args.budget_minutes:.0f}-minute budget (rerun the script with a larger --budget-minutes to add them).",
        "",
        "| variant | paper row | MOS inputs | params (paper size) | paper IoU % (val) | ours: val % | ours: test % |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, _, label, params, iou in PAPER_ROWS:
        r = results.get(name, {})
        lines.append(
            f"| `{name}` | {label} | {r.get('channels', '-')} | {params:,} | {iou} | {pct(r.get('val'))} | "
            f"{pct(r.get('test', {}).get('iou_moving'))} |"
        )
    for extra in sorted(k for k in results if k.startswith("noise-")):
        r = results[extra]
        lines.append(
            f"| `sgmos` (seed {r['seed']}) | noise check: same row, other training seed | {r['channels']} | | | "
            f"{pct(r.get('val'))} | {pct(r['test'].get('iou_moving'))} |"
        )
    lines += ["", "| the paper's ordering | paper | ours (test) | reproduced |", "|---|---|---|---|"]
    paper = {name: iou for name, _, _, _, iou in PAPER_ROWS}
    for better, worse, what in ORDERINGS:
        a, b = results.get(better), results.get(worse)
        if not a or not b:
            continue
        ta, tb = a["test"]["iou_moving"], b["test"]["iou_moving"]
        lines.append(
            f"| {what} (`{better}` > `{worse}`) | {paper[better]} > {paper[worse]} | {pct(ta)} vs {pct(tb)} | "
            f"{'yes' if ta > tb else 'no'} |"
        )
    scans = [results[s]["test"]["iou_moving"] for s in SCAN_ROWS if s in results]
    if "sgmos" in results and scans:
        two = results["sgmos"]["test"]["iou_moving"]
        lines.append(
            f"| 2 scans enough (no row of 3..8 scans clearly above 2) | 60.5 vs 54.4..60.0 | {pct(two)} vs "
            f"{pct(min(scans))}..{pct(max(scans))} | {'yes' if max(scans) <= two + 0.02 else 'no'} |"
        )
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--work", type=Path, default=Path("out/paper"))
    ap.add_argument("--md", type=Path, default=Path("docs/paper_tables.md"))
    ap.add_argument("--rows", type=int, default=16, help="range image rows")
    ap.add_argument("--cols", type=int, default=256, help="range image columns (a multiple of 32 for RangeNet++)")
    ap.add_argument("--width", type=int, default=4, help="module width (published: 32)")
    ap.add_argument("--train-seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--frames", type=int, default=30, help="scans per training sequence")
    ap.add_argument("--val-seed", type=int, default=11)
    ap.add_argument("--val-frames", type=int, default=20)
    ap.add_argument("--test-seed", type=int, default=21)
    ap.add_argument("--test-frames", type=int, default=40)
    ap.add_argument("--semantic-epochs", type=int, default=4)
    ap.add_argument("--epochs", type=int, default=8, help="MOS epochs per row")
    ap.add_argument("--batch", type=int, default=4)
    ap.add_argument("--lr", type=float, default=0.01)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--noise-seeds", type=int, nargs="*", default=[1], help="retrain sgmos with these seeds")
    ap.add_argument("--only", nargs="*", help="rows to run (default: all)")
    ap.add_argument(
        "--budget-minutes", type=float, default=45, help="start no row after this much wall time (rows resume)"
    )
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--device", default="cpu")
    args = ap.parse_args()

    import torch
    from sgmos_tools.pipelines.progress import NullProgress

    from sgmos_tools.models.variants import PAPER_ROWS, get_variant
    from sgmos_tools.training.simdata import simulated_store

    torch.set_num_threads(args.threads)
    work = args.work
    work.mkdir(parents=True, exist_ok=True)
    results_file = work / "results.json"
    results: dict[str, Any] = json.loads(results_file.read_text()) if results_file.is_file() else {}
    t0 = time.perf_counter() - results.get("_seconds", 0.0)
    sens = sensor_for(args.rows, args.cols)
    stores = [
        simulated_store(work / f"train-{s}", seed=s, frames=args.frames, sensor=sens).root for s in args.train_seeds
    ]
    val = simulated_store(work / f"val-{args.val_seed}", seed=args.val_seed, frames=args.val_frames, sensor=sens)
    test = simulated_store(work / f"test-{args.test_seed}", seed=args.test_seed, frames=args.test_frames, sensor=sens)
    common = {
        "batch": args.batch,
        "workers": 0,
        "device": args.device,
        "lr": args.lr,
        "augment": False,  # one fixed budget; augmentation costs a reprojection per scan
        "progress": NullProgress(),
    }

    def save() -> None:
        results["_seconds"] = time.perf_counter() - t0
        results_file.write_text(json.dumps(results, indent=1) + "\n")
        args.md.parent.mkdir(parents=True, exist_ok=True)
        args.md.write_text(
            markdown({k: v for k, v in results.items() if not k.startswith("_")}, args, results["_seconds"])
        )

    semantic = {}
    for arch, variant in (("salsanext", "sgmos"), ("rangenet", "ss-rangenet-mos-salsanext")):
        ckpt = work / f"semantic-{arch}.pt"
        if f"_semantic_{arch}" not in results:
            r = run_train(
                stores, ckpt, val=val.root, epochs=args.semantic_epochs, stage="semantic", variant=variant,
                width=args.width, seed=args.seed, **common,
            )  # fmt: skip
            results[f"_semantic_{arch}"] = {"val_miou_pixel": r.best_val, "seconds": r.seconds}
            save()
        semantic[arch] = ckpt
        print(f"semantic {arch}: pixel mIoU {results[f'_semantic_{arch}']['val_miou_pixel']}", flush=True)

    jobs = [(name, name, args.seed) for name, *_ in PAPER_ROWS] + [(f"noise-{s}", "sgmos", s) for s in args.noise_seeds]
    jobs.sort(key=lambda j: PRIORITY.index(j[0]) if j[0] in PRIORITY else len(PRIORITY))
    for key, name, seed in jobs:
        if time.perf_counter() - t0 > 60 * args.budget_minutes:
            print(f"budget of {args.budget_minutes} min spent: {key} and later rows not run", flush=True)
            break
        if args.only and name not in args.only and key not in args.only:
            continue
        if key in results:
            continue
        t_row = time.perf_counter()
        v = get_variant(name)
        ckpt = work / f"{key}.pt"
        val_iou = None
        if v.mos is None:
            semantic_only(semantic["salsanext"], ckpt, args.width)
        else:
            init = semantic[v.semantic] if v.semantic is not None else None
            r = run_train(
                stores, ckpt, val=val.root, epochs=args.epochs, variant=name, init=init, width=args.width,
                seed=seed, **common,
            )  # fmt: skip
            val_iou = r.best_val
        ev = test_iou(ckpt, test, work, args.device, args.batch)
        results[key] = {
            "variant": name,
            "seed": seed,
            "channels": v.mos_channels(),
            "val": val_iou,
            "test": ev,
            "seconds": round(time.perf_counter() - t_row),
        }
        save()
        print(f"{key}: val {val_iou}, test {ev['iou_moving']} ({results[key]['seconds']} s)", flush=True)
    save()
    print(args.md.read_text())


if __name__ == "__main__":
    main()
