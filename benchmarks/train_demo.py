"""Reproduce the demo checkpoint: SG-MOS (SalsaNext width 8) at 64 x 512, trained on the CPU on scans the simulator
fires with real beam tables (several sensor models and towns), all projected into the checkpoint's image.

1. render each training sequence ``SENSOR:SEED`` by firing that sensor's beam table (one pose per scan, noise on,
   as `sgmos-tools simulate` writes it) and preprocess it like a user would (`preprocess --poses dataset`) into the
   checkpoint's sensor, the paper's uniform HDL-64 projection ``hdl64-512``: a sensor with fewer or other beams
   simply fills fewer rows; a ``*-beams`` name fires the table, a uniform preset (``hdl64-512``) the old grid,
2. train the semantic module on the 20-class labels (--stage semantic; from ``--init`` when given),
3. train the MOS module with the semantic module frozen (--stage mos), best validation epoch kept,
4. report: segment held-out seeds of every ``--report-sensors`` model (the trained ones and sensors never seen in
   training) with the new checkpoint and with ``--compare`` checkpoints; point-level moving IoU / precision /
   recall after the kNN vote, one confusion matrix per sensor over its seeds.

Every step resumes: a rendered or preprocessed sequence is reused, a training stage continues from its per-epoch
state file (written atomically by the training loop), so a rerun after an interruption loses at most one epoch.

    git show 8499a2e:sgmos_tools/assets/sgmos-demo-hdl64-512.pt > out/demo/previous.pt
    python benchmarks/train_demo.py --work out/demo --init out/demo/previous.pt --compare out/demo/previous.pt \
        --out sgmos_tools/assets/sgmos-demo-hdl64-512.pt

``--report-only`` skips training and reports ``--out`` (and ``--compare``). Prints one JSON summary (also written
to WORK/result.json).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any, NamedTuple

# Each town is driven as scripted and again with its actors frozen or mixed (sim/motion_modes.py): the same cars,
# cyclists and pedestrians moving in one sequence and parked or standing in the next, so that class alone cannot
# say what moves.
TRAIN = ["hdl64e-beams:1", "hdl64e-beams:1:frozen", "vlp32c-beams:2", "vlp32c-beams:2:mixed", "os1-64-beams:3",
         "os1-64-beams:3:mixed", "os1-128-beams:4", "os1-128-beams:4:frozen", "pandar40p-beams:5",
         "pandar40p-beams:5:frozen", "hdl64e-beams:6", "hdl64e-beams:6:mixed"]  # fmt: skip
REPORT_SENSORS = ["hdl64e-beams", "vlp32c-beams", "os1-128-beams", "pandar40p-beams", "vlp16-beams", "os0-128-beams"]
SIM_MOVING = (252, 253, 254)  # the moving twins the simulator writes (car, bicyclist, person)


class Spec(NamedTuple):
    """One simulated sequence of the training, validation or report set."""

    sensor: str  #: the fired sensor
    seed: int  #: the town and its traffic
    actors: str  #: scripted, frozen or mixed
    noisy: bool  #: poses recorded with GPS/INS-like error


def parse_spec(spec: str) -> Spec:
    """``SENSOR:SEED[:ACTORS][:noisy]`` -> its `Spec`: actors 'scripted' (default), 'frozen' or
    'mixed'; ``noisy`` records the poses with KITTI-sized GPS/INS error (`simulate --pose-noise`), so that the
    scans are compared through poses as wrong as real ground truth while the labels stay exact."""
    from sgmos_tools.sim.motion_modes import ACTOR_MODES

    parts = spec.split(":")
    noisy = len(parts) > 2 and parts[-1] == "noisy"
    if noisy:
        parts.pop()
    actors = parts.pop() if len(parts) == 3 else "scripted"
    if len(parts) != 2 or not parts[0] or not parts[1].isdigit() or actors not in ACTOR_MODES:
        raise SystemExit(
            f"error: {spec!r}: expected SENSOR:SEED[:{'|'.join(ACTOR_MODES)}][:noisy], e.g. hdl64e-beams:1:mixed"
        )
    return Spec(parts[0], int(parts[1]), actors, noisy)


def fired_store(
    work: Path, fire: str, seed: int, frames: int, sensor: str, actors: str = "scripted", noisy: bool = False
) -> Any:
    """Fire ``fire`` through the town of ``seed`` (``frames`` scans, ``actors`` moving as scripted, frozen or
    mixed) and preprocess it into ``sensor``'s image with the dataset's poses (exact, or with GPS/INS-like error
    seeded by ``seed`` when ``noisy``); a complete store from an earlier run is reused."""
    from sgmos_tools.errors import StoreError
    from sgmos_tools.pipelines.preprocess import preprocess_input
    from sgmos_tools.sim.writer import write_sequence
    from sgmos_tools.store import open_store

    tag = ("" if actors == "scripted" else f"-{actors}") + ("-noisy" if noisy else "")
    out = work / f"store-{fire}-{seed}{tag}-{frames}-{sensor}"
    if (out / "manifest.json").is_file():
        try:
            done = open_store(out)
            if len(done) == frames:
                return done
        except StoreError:
            pass
    raw = work / f"sim-{fire}-{seed}{tag}-{frames}"
    write_sequence(raw, frames=frames, sensor=fire, seed=seed, sweep_motion=False, fmt="kitti", actors=actors,
                   pose_noise=seed if noisy else None)  # fmt: skip
    (res,) = preprocess_input(raw / "sequences" / "00", out, sensor=sensor, poses="dataset", workers=1, force=True)
    return res.store


def run_stage(stores: list[Path], ckpt: Path, **kw: Any) -> Any:
    """One training stage, resumed from its state file when an earlier run got that far (so a rerun of the script
    continues where it stopped, and a finished stage is not trained again)."""
    from sgmos_tools.pipelines.train import state_path_for, train

    state = state_path_for(ckpt)
    if state.is_file():
        for k in ("init", "variant", "residuals", "width"):
            kw.pop(k, None)
        return train(stores, ckpt, resume=state, **kw)
    return train(stores, ckpt, **kw)


def record_simulation(src: Path, dst: Path, args: argparse.Namespace) -> None:
    """Copy the checkpoint with the simulated data it was trained on written into its provenance (atomically)."""
    from sgmos_tools.models.checkpoint import load_checkpoint, save_checkpoint

    model, meta = load_checkpoint(src)
    train = [parse_spec(s) for s in args.train]
    sim = {
        "sensor": args.sensor,
        "fired": sorted({t.sensor for t in train}),
        "train": list(args.train),
        "train_seeds": sorted({t.seed for t in train}),
        "frames": args.frames,
        "val": args.val,
        "val_seed": parse_spec(args.val).seed,
        "init": Path(args.init).name if args.init else None,
        "script": "benchmarks/train_demo.py",
    }
    prov = {**meta["provenance"], "simulated": sim}
    prov["train"] = [Path(p).name for p in prov.get("train", [])]  # no local absolute paths in a shipped file
    prov["val_store"] = Path(prov["val_store"]).name if prov.get("val_store") else None
    prov["init"] = Path(prov["init"]).name if prov.get("init") else None
    save_checkpoint(dst, model, provenance=prov)


def motion_share(stores: list[Any]) -> dict[str, Any]:
    """Share of moving points among each movable class's points (and all of them) in ``stores``' labels: how
    far class alone would predict motion in the training set."""
    import numpy as np

    from sgmos_tools.labels import MOVING_TO_STATIC, RAW_NAMES

    movable = {RAW_NAMES[MOVING_TO_STATIC[m]]: (MOVING_TO_STATIC[m], m) for m in SIM_MOVING}  # name: (raw, twin)
    counts = {name: [0, 0] for name in movable}  # [moving, all]
    for store in stores:
        for i in range(len(store)):
            raw = store.labels(i)
            if raw is None:
                continue
            sem = raw & 0xFFFF
            for name, (parked, moving) in movable.items():
                m = int(np.count_nonzero(sem == moving))
                counts[name][0] += m
                counts[name][1] += m + int(np.count_nonzero(sem == parked))
    out: dict[str, Any] = {name: {"moving": m, "points": n, "share": m / max(n, 1)} for name, (m, n) in counts.items()}
    m_all, n_all = sum(c[0] for c in counts.values()), sum(c[1] for c in counts.values())
    out["movable"] = {"moving": m_all, "points": n_all, "share": m_all / max(n_all, 1)}
    return out


def report(args: argparse.Namespace, checkpoints: dict[str, Path]) -> dict[str, Any]:
    """Moving IoU / precision / recall of each checkpoint per report sensor, pooled over the held-out seeds."""
    from sgmos_tools.evaluation.mos import ConfusionMOS
    from sgmos_tools.pipelines.segment import segment_store
    from sgmos_tools.store.predictions import read_prediction

    trained = {parse_spec(s).sensor for s in args.train}
    rows = []
    total = {label: ConfusionMOS() for label in checkpoints}  # every sensor's points together
    for fire in args.report_sensors:
        confs = {label: ConfusionMOS() for label in checkpoints}
        per_seed: dict[str, dict[str, float]] = {label: {} for label in checkpoints}
        for seed in args.report_seeds:
            store = fired_store(args.work, fire, seed, args.report_frames, args.sensor)
            for label, ckpt in checkpoints.items():
                pred = args.work / f"pred-{label}-{fire}-{seed}-{args.report_frames}"
                segment_store(store, pred, model_path=ckpt, device=args.device, batch=args.batch, force=True)
                conf = ConfusionMOS()
                for i, name in enumerate(store.names):
                    conf.add(read_prediction(pred, name, expected=store.num_points(i)), store.labels(i))
                per_seed[label][str(seed)] = conf.as_dict()["iou_moving"]
                confs[label].merge(conf)
        row: dict[str, Any] = {"sensor": fire, "in_training": fire in trained, "seeds": args.report_seeds}
        for label, conf in confs.items():
            d = conf.as_dict()
            row[label] = {k: d[k] for k in ("iou_moving", "precision", "recall", "gt_moving")}
            row[label]["iou_moving_per_seed"] = per_seed[label]
            total[label].merge(conf)
        rows.append(row)
        print(json.dumps(row), flush=True)
    pooled = {label: {k: c.as_dict()[k] for k in ("iou_moving", "precision", "recall", "gt_moving")}
              for label, c in total.items()}  # fmt: skip
    return {"frames": args.report_frames, "seeds": args.report_seeds, "rows": rows, "pooled": pooled}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--work", type=Path, default=Path("out/demo"))
    ap.add_argument("--out", type=Path, default=Path("out/demo/sgmos-demo-hdl64-512.pt"))
    ap.add_argument("--train", nargs="+", default=TRAIN, help="training sequences as SENSOR:SEED (fired sensor)")
    ap.add_argument("--val", default="hdl64e-beams:11", help="validation sequence SENSOR:SEED (best epoch kept)")
    ap.add_argument("--frames", type=int, default=30, help="scans per training sequence")
    ap.add_argument("--val-frames", type=int, default=16)
    ap.add_argument("--report-sensors", nargs="+", default=REPORT_SENSORS)
    ap.add_argument("--report-seeds", type=int, nargs="+", default=[7, 21], help="held-out seeds for the report")
    ap.add_argument("--report-frames", type=int, default=20)
    ap.add_argument("--compare", type=Path, nargs="*", default=[], help="other checkpoints to report beside it")
    ap.add_argument("--report-only", action="store_true", help="report --out (and --compare), train nothing")
    ap.add_argument("--json-out", type=Path, default=None, help="also write the report here (readme_tables renders it)")
    ap.add_argument("--sensor", default="hdl64-512", help="the checkpoint's sensor: every scan is projected into it")
    ap.add_argument("--init", type=Path, default=None, help="start from this checkpoint (else from scratch)")
    ap.add_argument("--width", type=int, default=8)
    ap.add_argument("--variant", default=None, help="the MOS stage's variant (default: that of --init / SG-MOS)")
    ap.add_argument("--residuals", type=int, default=None, help="range residual images of a residual variant")
    ap.add_argument("--semantic-epochs", type=int, default=2)
    ap.add_argument("--epochs", type=int, default=6, help="MOS epochs (the shipped checkpoint: 6)")
    ap.add_argument("--lr", type=float, default=0.01)
    ap.add_argument("--class-weights", default="inverse", help="inverse (the paper's) or sqrt (see `train --help`)")
    ap.add_argument("--batch", type=int, default=4)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--threads", type=int, default=1, help="torch threads (1 is fastest on a busy 2-core machine)")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    train_specs = [parse_spec(s) for s in args.train]
    val_spec = parse_spec(args.val)
    held = set(args.report_seeds) & ({t.seed for t in train_specs} | {val_spec.seed})
    if held:
        raise SystemExit(f"error: report seeds {sorted(held)} are also training or validation seeds")

    import torch
    from readme_tables import RENDERERS  # one renderer of the report, here and in the documentation

    from sgmos_tools.pipelines.progress import RichProgress

    torch.set_num_threads(args.threads)
    progress = RichProgress()
    work = args.work
    work.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    result: dict[str, Any] = {"checkpoint": str(args.out), "sensor": args.sensor, "threads": args.threads}
    if not args.report_only:
        stores = [fired_store(work, t.sensor, t.seed, args.frames, args.sensor, t.actors, t.noisy) for t in train_specs]
        train_stores = [st.root for st in stores]
        val = fired_store(work, val_spec.sensor, val_spec.seed, args.val_frames, args.sensor, val_spec.actors,
                          val_spec.noisy)  # fmt: skip
        t_data = time.perf_counter() - t0
        result["training_motion"] = motion_share(stores)
        print(json.dumps({"training_motion": result["training_motion"]}), flush=True)
        common = {"batch": args.batch, "workers": args.workers, "device": args.device, "lr": args.lr,
                  "seed": args.seed, "progress": progress, "class_weighting": args.class_weights}  # fmt: skip
        sem_ckpt = work / "semantic.pt"
        t1 = time.perf_counter()
        if args.semantic_epochs > 0:
            sem = run_stage(train_stores, sem_ckpt, val=val.root, epochs=args.semantic_epochs, stage="semantic",
                            width=args.width, init=args.init, **common)  # fmt: skip
            sem_val = sem.best_val
        elif args.init is None:
            raise SystemExit("error: --semantic-epochs 0 keeps the semantic module of --init, so it needs --init")
        else:  # the MOS stage starts from --init, its semantic module kept as it is
            sem_ckpt, sem_val = args.init, None
        t_sem = time.perf_counter() - t1
        t2 = time.perf_counter()
        mos_ckpt = work / "mos.pt"
        composed = {k: v for k, v in (("variant", args.variant), ("residuals", args.residuals)) if v is not None}
        if composed:
            composed["width"] = args.width  # a new MOS module (only the semantic one comes from --init)
        mos = run_stage(train_stores, mos_ckpt, val=val.root, epochs=args.epochs, stage="mos", init=sem_ckpt,
                        **composed, **common)  # fmt: skip
        t_mos = time.perf_counter() - t2
        args.out.parent.mkdir(parents=True, exist_ok=True)
        record_simulation(mos_ckpt, args.out, args)
        result |= {
            "checkpoint_bytes": args.out.stat().st_size,
            "train": args.train,
            "frames": args.frames,
            "val": {"spec": args.val, "frames": args.val_frames},
            "init": str(args.init) if args.init else None,
            "semantic": {"epochs": args.semantic_epochs, "best_val_miou_pixel": sem_val, "seconds": round(t_sem)},
            "mos": {
                "epochs": args.epochs,
                "best_val_iou_moving": mos.best_val,
                "best_epoch": mos.best_epoch,
                "history": mos.history,
                "seconds": round(t_mos),
            },
            "seconds_data": round(t_data),
        }
        (work / "train-result.json").write_text(json.dumps(result, indent=1) + "\n")
    checkpoints = {"new": args.out} | {f"compare-{i}": p for i, p in enumerate(args.compare)}
    t3 = time.perf_counter()
    result["report"] = report(args, checkpoints)
    result["report"]["checkpoints"] = {k: str(v) for k, v in checkpoints.items()}
    result["seconds_report"] = round(time.perf_counter() - t3)
    result["seconds_total"] = round(time.perf_counter() - t0)
    (work / "result.json").write_text(json.dumps(result, indent=1) + "\n")
    # the held-out report alone, without local paths: the documentation's table (readme_tables renders it)
    rep = {**result["report"], "checkpoints": {k: Path(v).name for k, v in checkpoints.items()}}
    rep["command"] = "python benchmarks/train_demo.py " + " ".join(sys.argv[1:])
    if args.json_out is not None:
        args.json_out.parent.mkdir(parents=True, exist_ok=True)
        args.json_out.write_text(json.dumps(rep, indent=1) + "\n")
    print(RENDERERS["demo-report"](rep))
    print(json.dumps({k: v for k, v in result.items() if k not in {"mos", "report"}}, indent=1))


if __name__ == "__main__":
    main()
