"""`sgmos-tools segment`: moving / static labels for every point of a store (network, geometric or DUFOMap)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from .common import (
    ChunkOpt,
    DeviceOpt,
    ExecutorOpt,
    ForceOpt,
    GpusPerTaskOpt,
    MaxRetriesOpt,
    QuietOpt,
    RayAddressOpt,
    StoreArg,
    guarded,
    open_executor,
    stderr_console,
)


@guarded
def segment(
    store: StoreArg,
    model: Annotated[
        Path | None,
        typer.Option(
            "--model", "-m", help="SG-MOS checkpoint (ckpt.pt, or demo: the packaged one); without it: geometric."
        ),
    ] = None,
    method: Annotated[
        str | None,
        typer.Option(
            help="network (needs --model), geometric (model-free) or dufomap (the peer, needs the [peers] extra); "
            "default: network when --model is given, else geometric."
        ),
    ] = None,
    device: DeviceOpt = "auto",
    threads: Annotated[
        int,
        typer.Option(
            "--threads",
            help=(
                "CPU threads: torch's for the network, DUFOMap's for --method dufomap (0: one per core). One thread "
                "gives DUFOMap reproducible labels; several do not (its threaded integration)."
            ),
        ),
    ] = 1,
    batch: Annotated[int, typer.Option(help="Scans per network batch.")] = 4,
    workers: Annotated[int, typer.Option(help="DataLoader workers reading range images ahead.")] = 0,
    out: Annotated[
        Path | None, typer.Option("--out", "-o", help="Predictions folder (default: STORE/predictions).")
    ] = None,
    save_prob: Annotated[
        bool, typer.Option("--save-prob", help="Also write NNNNNN.prob.npy, the moving probability of every point.")
    ] = False,
    refine_poses: Annotated[
        bool,
        typer.Option(
            "--refine-poses/--no-refine-poses",
            help=(
                "Network: refine each scan-to-scan pose by point-to-plane ICP before comparing the scans, as the "
                "geometric method does (real poses, KITTI's included, are off by more than the network tolerates)."
            ),
        ),
    ] = True,
    force: ForceOpt = False,
    quiet: QuietOpt = False,
    executor: ExecutorOpt = "serial",
    ray_address: RayAddressOpt = None,
    max_retries: MaxRetriesOpt = 2,
    gpus_per_task: GpusPerTaskOpt = 0.0,
    chunk: ChunkOpt = None,
) -> None:
    """Label every point moving or static: NNNNNN.label per scan (9 / 251); reruns skip finished scans.

    [bold]Examples[/]

      sgmos-tools segment stores/08 --model ckpt.pt --device cuda --batch 8
      sgmos-tools segment stores/drive                      # model-free geometric method
      sgmos-tools segment stores/drive --method dufomap     # DUFOMap on the same points and poses
    """
    from sgmos_tools.pipelines.progress import RichProgress
    from sgmos_tools.pipelines.segment import segment as run_segment
    from sgmos_tools.training.threads import set_threads

    set_threads(threads)

    console = stderr_console()
    with open_executor(executor, ray_address, max_retries, gpus_per_task) as ex:
        r = run_segment(
            store,
            out,
            method=method,
            model_path=model,
            device=device,
            batch=batch,
            workers=workers,
            force=force,
            save_prob=save_prob,
            progress=RichProgress(console, disable=quiet),
            executor=ex,
            chunk=chunk,
            threads=threads,
            refine_poses=refine_poses,
        )
    if r.repaired:
        stderr_console().print(
            f"[yellow]warning:[/] rewrote {len(r.repaired)} damaged prediction(s) found on resuming, first "
            f"{r.repaired[0]}",
            highlight=False,
            soft_wrap=True,
        )
    console.print(
        f"segment: {r.scans} scans ({r.skipped} already done), {r.moving_points:,} of {r.total_points:,} points "
        f"moving ({100 * r.moving_points / max(r.total_points, 1):.2f} %), {r.seconds:.1f} s, "
        f"{(r.scans - r.skipped) / max(r.seconds, 1e-9):.1f} scans/s -> {r.out_dir}"
    )
