"""`sgmos-tools train`: train SG-MOS on sequence stores (CPU, one GPU, or several under torchrun)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from .common import (
    DeviceOpt,
    ExecutorOpt,
    MaxRetriesOpt,
    OptionalSensorOpt,
    QuietOpt,
    RayAddressOpt,
    ThreadsOpt,
    guarded,
    open_executor,
    stderr_console,
)


@guarded
def train(
    stores: Annotated[list[Path], typer.Argument(help="Training stores (written by `sgmos-tools preprocess`).")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Checkpoint to write (the best epoch's), e.g. ckpt.pt.")],
    val: Annotated[
        Path | None, typer.Option("--val", help="Validation store with ground truth (moving IoU each epoch).")
    ] = None,
    epochs: Annotated[
        int, typer.Option("--epochs", "-e", help="Epochs in all (a resumed run counts the done ones).")
    ] = 1,
    stage: Annotated[
        str, typer.Option(help="mos (MOS module, semantic frozen) or semantic (semantic module, 20 classes).")
    ] = "mos",
    labels: Annotated[
        str,
        typer.Option(
            help="ground-truth, geometric (self-training: the model-free method labels the stores first), "
            "or a predictions folder (one sub-folder per store when several)."
        ),
    ] = "ground-truth",
    confidence: Annotated[
        float | None,
        typer.Option(
            help="With geometric / folder labels that carry .prob.npy: ignore points whose moving probability is "
            "within this margin of 0.5 (e.g. 0.3 keeps p < 0.2 and p > 0.8)."
        ),
    ] = None,
    sensor: OptionalSensorOpt = None,
    data_stats: Annotated[
        bool, typer.Option("--data-stats", help="Normalise with the stores' own statistics, not the sensor's.")
    ] = False,
    batch: Annotated[int, typer.Option(help="Samples per batch (per process under torchrun).")] = 8,
    workers: Annotated[int, typer.Option(help="DataLoader worker processes.")] = 2,
    device: DeviceOpt = "auto",
    threads: ThreadsOpt = 1,
    resume: Annotated[
        Path | None, typer.Option(help="Continue from a training state (OUT's .state.pt, written each epoch).")
    ] = None,
    init: Annotated[
        Path | None, typer.Option(help="Start from this checkpoint (e.g. one with a trained semantic module).")
    ] = None,
    width: Annotated[int, typer.Option(help="SalsaNext width of a new network (published: 32).")] = 32,
    variant: Annotated[
        str | None,
        typer.Option(
            "--variant",
            help="Network variant: a paper row or lmnet (`sgmos-tools variants` lists them; default sgmos), or "
            "MOS inputs joined by '+' (r0, residual, sresidual, free, f0, fk, fk-raw, f0-f1).",
        ),
    ] = None,
    scans: Annotated[
        int | None, typer.Option("--scans", help="Scans whose features the MOS module sees (paper: 2).")
    ] = None,
    residuals: Annotated[
        int | None, typer.Option("--residuals", help="LMNet residual images (lmnet and residual variants).")
    ] = None,
    semantic_net: Annotated[
        str | None, typer.Option("--semantic-net", help="Semantic module: salsanext, rangenet or none.")
    ] = None,
    mos_net: Annotated[str | None, typer.Option("--mos-net", help="MOS module: salsanext or rangenet.")] = None,
    every: Annotated[
        int, typer.Option("--every", help="Train on every k-th scan of each store (the paper's ablation subset).")
    ] = 1,
    lr: Annotated[float, typer.Option(help="Peak learning rate (SGD, momentum 0.9).")] = 0.01,
    seed: Annotated[int, typer.Option(help="Seed of weights, shuffling and augmentation.")] = 0,
    no_augment: Annotated[bool, typer.Option("--no-augment", help="Train without augmentation.")] = False,
    class_weights: Annotated[
        str,
        typer.Option(
            "--class-weights",
            help="Loss weight per class: inverse (1 / (frequency + 0.001), the paper's) or sqrt (its square root: "
            "fewer static points called moving by a small network trained briefly).",
        ),
    ] = "inverse",
    quiet: QuietOpt = False,
    executor: ExecutorOpt = "serial",
    ray_address: RayAddressOpt = None,
    max_retries: MaxRetriesOpt = 2,
) -> None:
    """Train the MOS module (semantic module frozen) or, with --stage semantic, the semantic module.

    Weighted NLL + Lovasz loss, SGD with one warm-up epoch then lr * 0.99 per epoch, AMP on CUDA; the best
    validation checkpoint is kept and --resume continues an interrupted run.

    [bold]Examples[/]

      sgmos-tools train stores/00 stores/01 --val stores/08 --epochs 150 --out ckpt.pt --device cuda
      torchrun --nproc_per_node 2 -m sgmos_tools.cli.main train stores/00 --val stores/08 --epochs 150 --out ckpt.pt
      sgmos-tools train stores/mine --labels geometric --epochs 20 --out mine.pt       # self-training
      sgmos-tools train stores/00 --val stores/08 --variant lmnet --residuals 8 --out lmnet8.pt
      sgmos-tools train stores/00 --val stores/08 --variant features --init semantic.pt --out features.pt
    """
    from sgmos_tools.pipelines.progress import RichProgress
    from sgmos_tools.pipelines.train import VAL_METRIC
    from sgmos_tools.pipelines.train import train as run_train
    from sgmos_tools.training.distributed import world_from_env
    from sgmos_tools.training.threads import set_threads

    set_threads(threads)

    console = stderr_console()
    main_rank = world_from_env().main
    train_stores: list[str | Path] = list(stores)  # the pipeline takes a list[str | Path] (lists are invariant)
    with open_executor(executor, ray_address, max_retries, 0.0) as ex:
        r = run_train(
            train_stores,
            out,
            val=val,
            epochs=epochs,
            stage=stage,
            labels=labels,
            confidence=confidence,
            sensor=sensor,
            data_stats=data_stats,
            batch=batch,
            workers=workers,
            device=device,
            resume=resume,
            init=init,
            width=width,
            n_scans=scans,
            variant=variant,
            residuals=residuals,
            semantic_net=semantic_net,
            mos_net=mos_net,
            every=every,
            lr=lr,
            seed=seed,
            augment=not no_augment,
            class_weighting=class_weights,
            progress=RichProgress(console, disable=quiet or not main_rank),
            executor=ex,
        )
    if not main_rank:
        return
    best = "- (no --val)" if r.best_val is None else f"{VAL_METRIC.get(stage, '')} {100 * r.best_val:.2f} %"
    console.print(
        f"train: {len(r.history)} epochs ({r.resumed_from} resumed) in {r.seconds:.0f} s; best validation {best} "
        f"at epoch {r.best_epoch} -> {r.out} (state: {r.state_path})"
    )
