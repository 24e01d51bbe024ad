"""Reproduce the demo checkpoint: SG-MOS (SalsaNext width 8) trained on simulated sequences at 64 x 512 on the CPU.

1. render training, validation and held-out test sequences from the simulator (different seeds, so different towns
   and traffic),
2. train the semantic module on the 20-class labels (--stage semantic),
3. train the MOS module with the semantic module frozen (--stage mos --init), then continue (--resume) with two
   more training sequences,
4. segment the held-out sequence with the checkpoint and evaluate it (point-level moving IoU after the kNN vote).

    python benchmarks/train_demo.py --work out/demo --out sgmos_tools/assets/sgmos-demo-hdl64-512.pt

Prints one JSON summary (also written to WORK/result.json).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any


def run_stage(stores: list[Path], ckpt: Path, **kw: Any) -> Any:
    """One training stage, resumed from its state file when an earlier run got that far (so a rerun of the script
    continues where it stopped, and a finished stage is not trained again)."""
    from sgmos_tools.pipelines.train import state_path_for, train

    state = state_path_for(ckpt)
    if state.is_file():
        kw.pop("init", None)
        return train(stores, ckpt, resume=state, **kw)
    return train(stores, ckpt, **kw)


def record_simulation(src: Path, dst: Path, args: argparse.Namespace) -> None:
    """Copy the checkpoint with the simulated data it was trained on written into its provenance."""
    from sgmos_tools.models.checkpoint import load_checkpoint, save_checkpoint

    model, meta = load_checkpoint(src)
    sim = {
        "sensor": args.sensor,
        "train_seeds": args.train_seeds + list(args.more_seeds),
        "frames": args.frames,
        "val_seed": args.val_seed,
        "test_seed": args.test_seed,
        "script": "benchmarks/train_demo.py",
    }
    prov = {**meta["provenance"], "simulated": sim}
    prov["train"] = [Path(p).name for p in prov.get("train", [])]  # no local absolute paths in a shipped file
    prov["val_store"] = Path(prov["val_store"]).name if prov.get("val_store") else None
    prov["init"] = Path(prov["init"]).name if prov.get("init") else None
    save_checkpoint(dst, model, provenance=prov)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--work", type=Path, default=Path("out/demo"))
    ap.add_argument("--out", type=Path, default=Path("out/demo/sgmos-demo-hdl64-512.pt"))
    ap.add_argument("--train-seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--more-seeds", type=int, nargs="*", default=[4, 5], help="sequences added for phase 2")
    ap.add_argument("--more-epochs", type=int, default=10, help="MOS epochs of phase 2 (all training seeds)")
    ap.add_argument("--val-seed", type=int, default=11)
    ap.add_argument("--test-seed", type=int, default=21)
    ap.add_argument("--frames", type=int, default=40, help="scans per training sequence")
    ap.add_argument("--val-frames", type=int, default=20)
    ap.add_argument("--test-frames", type=int, default=40)
    ap.add_argument("--sensor", default="hdl64-512")
    ap.add_argument("--width", type=int, default=8)
    ap.add_argument("--semantic-epochs", type=int, default=3)
    ap.add_argument("--epochs", type=int, default=10, help="MOS epochs")
    ap.add_argument("--lr", type=float, default=0.01)
    ap.add_argument("--batch", type=int, default=4)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--threads", type=int, default=1, help="torch threads (1 is fastest on a busy 2-core machine)")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()

    import torch
    from sgmos_tools.pipelines.evaluate import evaluate_predictions
    from sgmos_tools.pipelines.progress import RichProgress
    from sgmos_tools.pipelines.segment import segment_store

    from sgmos_tools.training.simdata import simulated_store

    torch.set_num_threads(args.threads)
    progress = RichProgress()
    work = args.work
    t0 = time.perf_counter()
    train_stores = [
        simulated_store(work / f"train-{s}", seed=s, frames=args.frames, sensor=args.sensor).root
        for s in args.train_seeds
    ]
    val = simulated_store(work / f"val-{args.val_seed}", seed=args.val_seed, frames=args.val_frames, sensor=args.sensor)
    test = simulated_store(
        work / f"test-{args.test_seed}", seed=args.test_seed, frames=args.test_frames, sensor=args.sensor
    )
    t_data = time.perf_counter() - t0
    common = {
        "batch": args.batch,
        "workers": args.workers,
        "device": args.device,
        "lr": args.lr,
        "seed": args.seed,
        "progress": progress,
    }
    sem_ckpt = work / "semantic.pt"
    t1 = time.perf_counter()
    sem = run_stage(
        train_stores,
        sem_ckpt,
        val=val.root,
        epochs=args.semantic_epochs,
        stage="semantic",
        width=args.width,
        **common,
    )
    t_sem = time.perf_counter() - t1
    t2 = time.perf_counter()
    mos_ckpt = work / "mos.pt"
    mos = run_stage(train_stores, mos_ckpt, val=val.root, epochs=args.epochs, stage="mos", init=sem_ckpt, **common)
    if args.more_seeds and args.more_epochs:
        more = [
            simulated_store(work / f"train-{s}", seed=s, frames=args.frames, sensor=args.sensor).root
            for s in args.more_seeds
        ]
        mos = run_stage(
            train_stores + more, mos_ckpt, val=val.root, epochs=args.epochs + args.more_epochs, stage="mos", **common
        )
    t_mos = time.perf_counter() - t2
    args.out.parent.mkdir(parents=True, exist_ok=True)
    record_simulation(mos_ckpt, args.out, args)
    pred = work / f"pred-{args.test_seed}"
    t3 = time.perf_counter()
    seg = segment_store(test, pred, model_path=args.out, device=args.device, batch=args.batch, force=True)
    t_seg = time.perf_counter() - t3
    ev = evaluate_predictions(pred, test.root)
    result = {
        "checkpoint": str(args.out),
        "checkpoint_bytes": args.out.stat().st_size,
        "sensor": args.sensor,
        "width": args.width,
        "train": {"seeds": args.train_seeds, "more_seeds": args.more_seeds, "frames": args.frames},
        "val": {"seed": args.val_seed, "frames": args.val_frames},
        "test": {"seed": args.test_seed, "frames": args.test_frames},
        "semantic": {"epochs": args.semantic_epochs, "best_val_miou_pixel": sem.best_val, "seconds": round(t_sem)},
        "mos": {
            "epochs": args.epochs + (args.more_epochs if args.more_seeds else 0),
            "best_val_iou_moving": mos.best_val,
            "best_epoch": mos.best_epoch,
            "history": mos.history,
            "seconds": round(t_mos),
        },
        "test_result": ev.overall.as_dict(),
        "segment_scans_per_s": round(seg.scans_per_second, 2),
        "seconds": {"data": round(t_data), "segment": round(t_seg), "total": round(time.perf_counter() - t0)},
        "threads": args.threads,
    }
    (work / "result.json").write_text(json.dumps(result, indent=1) + "\n")
    print(json.dumps({k: v for k, v in result.items() if k != "mos"} | {"mos_best": mos.best_val}, indent=1))


if __name__ == "__main__":
    main()
