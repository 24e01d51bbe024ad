"""The training loop of method.md section 6: SGD (lr 0.01, momentum 0.9, weight decay 1e-4), one warm-up epoch
then lr * 0.99 per epoch, weighted NLL + Lovasz loss, AMP on CUDA, validation each epoch, best checkpoint kept,
a training state written after every epoch for --resume, DistributedDataParallel under torchrun.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path
from types import SimpleNamespace
from typing import TYPE_CHECKING, Any

import torch
from torch import nn
from torch.utils.data import DataLoader, DistributedSampler, RandomSampler

from ..errors import CheckpointError, ConfigError
from ..io.atomic import atomic_open
from .dataset import MOSDataset
from .distributed import DistInfo, all_reduce_sum, barrier
from .inference import autocast
from .loss import MOSLoss

if TYPE_CHECKING:
    from ..models.sgmos import SGMOS

STATE_FORMAT = "sgmos-train-state"
STATE_VERSION = 1


@dataclass
class TrainConfig:
    epochs: int
    batch: int = 8
    workers: int = 2
    lr: float = 0.01
    momentum: float = 0.9
    weight_decay: float = 1e-4
    warmup_epochs: int = 1
    lr_decay: float = 0.99
    stage: str = "mos"
    seed: int = 0
    amp: bool = True  # used on CUDA only

    def check(self) -> None:
        if self.epochs < 1:
            raise ConfigError("--epochs must be at least 1")
        if self.batch < 1:
            raise ConfigError("--batch must be at least 1")
        if self.workers < 0:
            raise ConfigError("--workers must be 0 or more")
        if self.stage not in {"mos", "semantic"}:
            raise ConfigError(f"--stage must be mos or semantic, got {self.stage!r}")
        if not 0.0 < self.lr_decay <= 1.0 or self.warmup_epochs < 0:
            raise ConfigError("--lr-decay must lie in (0, 1] and the warm-up epochs be 0 or more")


@dataclass
class EpochRecord:
    epoch: int
    lr: float
    loss: float
    val: float | None
    seconds: float
    best: bool = False


@dataclass
class TrainOutcome:
    history: list[EpochRecord] = field(default_factory=list)
    best_val: float | None = None
    best_epoch: int | None = None
    start_epoch: int = 0


class _NullProgress:
    """Reports nothing (the library cannot import the pipelines' progress classes)."""

    @contextlib.contextmanager
    def task(self, description: str, total: int | None = None, unit: str = "scans") -> Iterator[Any]:
        yield SimpleNamespace(advance=lambda n=1: None, set_total=lambda total: None)

    def log(self, message: str) -> None:
        pass


def lr_for(cfg: TrainConfig, epoch: int, it: int, iters: int) -> float:
    """Linear warm-up over the first ``warmup_epochs``, then lr * decay ** (epochs after the warm-up)."""
    if epoch < cfg.warmup_epochs:
        return cfg.lr * (epoch * iters + it + 1) / (cfg.warmup_epochs * iters)
    return cfg.lr * cfg.lr_decay ** (epoch - cfg.warmup_epochs)


class StageNet(nn.Module):
    """The part of SG-MOS a stage trains, returning scores before the softmax: all of it (mos) or the semantic
    module on the current scan (semantic). DDP wraps this, so only the trained parameters are synchronised."""

    def __init__(self, model: SGMOS, stage: str) -> None:
        super().__init__()
        self.model, self.stage = model, stage

    def forward(self, ranges: torch.Tensor, poses: torch.Tensor, residuals: torch.Tensor | None = None) -> torch.Tensor:
        if self.stage == "mos":
            if residuals is not None:  # cached in the store (store/residuals.py)
                return self.model.forward_logits(ranges, poses, residuals=residuals)
            return self.model.forward_logits(ranges, poses)
        semantic = self.model.semantic
        assert semantic is not None  # prepare_stage refused the semantic stage without the module
        return semantic.forward_logits(self.model.normalise(ranges[:, 0]))


def prepare_stage(model: SGMOS, stage: str) -> None:
    """mos: semantic module frozen, MOS trainable; semantic: the reverse. ConfigError when the variant has no
    module for the stage (a variant without MOS module trains its semantic module only, and the reverse)."""
    name = getattr(getattr(model, "variant", None), "name", "this network")
    if stage == "mos" and model.mos is None:
        raise ConfigError(f"variant {name} has no MOS module: train its semantic module (--stage semantic)")
    if stage == "semantic" and model.semantic is None:
        raise ConfigError(f"variant {name} has no semantic module: train it with --stage mos")
    model.set_semantic_frozen(stage == "mos")
    if model.mos is not None:
        for p in model.mos.parameters():
            p.requires_grad_(stage == "mos")


def save_state(path: Path, state: dict[str, Any]) -> None:
    with atomic_open(path, "wb") as f:
        torch.save(state, f)


def load_state(path: str | Path) -> dict[str, Any]:
    """A training state written by `train` (weights_only: a file that would run code is refused)."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(path, "training state file not found")
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # unpickling errors differ by cause; all mean "not a state we can trust"
        raise CheckpointError(path, f"not a loadable training state: {str(e).splitlines()[0]}") from None
    if not isinstance(state, dict) or state.get("format") != STATE_FORMAT:
        raise CheckpointError(path, "not a sgmos-tools training state")
    if state.get("version") != STATE_VERSION:
        raise CheckpointError(path, f"training state version {state.get('version')} is not supported")
    missing = {"epoch", "model", "model_config", "sensor", "optimizer", "config", "weights"} - set(state)
    if missing:
        raise CheckpointError(path, f"training state lacks {', '.join(sorted(missing))}")
    return state


def _get_rng() -> dict[str, Any]:
    """The global torch RNG states (dropout, the loader's base seed), so a resumed epoch draws what it would have."""
    return {
        "torch": torch.get_rng_state(),
        "cuda": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else [],
    }


def _set_rng(rng: dict[str, Any] | None) -> None:
    """Restore what :func:`_get_rng` saved (states written before it existed resume with the current RNG)."""
    if not rng:
        return
    torch.set_rng_state(rng["torch"])
    if rng.get("cuda") and torch.cuda.is_available() and len(rng["cuda"]) == torch.cuda.device_count():
        torch.cuda.set_rng_state_all(rng["cuda"])


def epoch_sampler(ds: Any, cfg: TrainConfig, dist: DistInfo, epoch: int) -> Any:
    """This process's items of one epoch, shuffled from (seed, epoch): all of them, or under DDP this rank's share
    (the ranks' shares are disjoint but for the padding that evens out a length not divisible by the world)."""
    if dist.enabled:
        sampler: DistributedSampler[Any] = DistributedSampler(ds, dist.world, dist.rank, shuffle=True, seed=cfg.seed)
        sampler.set_epoch(epoch)
        return sampler
    return RandomSampler(ds, generator=torch.Generator().manual_seed(cfg.seed * 1000 + epoch))


def run_training(
    model: SGMOS,
    train_ds: MOSDataset,
    cfg: TrainConfig,
    *,
    weights: torch.Tensor,
    device: torch.device,
    state_path: Path,
    validate: Callable[[nn.Module], float | None],
    on_best: Callable[[nn.Module, EpochRecord], None],
    resume: dict[str, Any] | None = None,
    dist: DistInfo | None = None,
    progress: Any = None,
    extra_state: dict[str, Any] | None = None,
) -> TrainOutcome:
    """Train ``model`` (already on ``device``) for cfg.epochs epochs; resumes after the epochs ``resume`` holds.

    ``validate`` returns the figure to maximise (moving IoU) or None; ``on_best`` saves the checkpoint. Only
    rank 0 validates and writes files.
    """
    cfg.check()
    dist = dist or DistInfo()
    progress = progress or _NullProgress()
    prepare_stage(model, cfg.stage)
    net: nn.Module = StageNet(model, cfg.stage)
    if dist.enabled:
        net = nn.parallel.DistributedDataParallel(net, device_ids=[device.index] if device.type == "cuda" else None)
    params = [p for p in model.parameters() if p.requires_grad]
    opt = torch.optim.SGD(params, lr=cfg.lr, momentum=cfg.momentum, weight_decay=cfg.weight_decay)
    use_amp = cfg.amp and device.type == "cuda"
    scaler = torch.amp.GradScaler("cuda", enabled=use_amp)
    criterion = MOSLoss(weights).to(device)
    outcome = TrainOutcome()
    if resume is not None:
        opt.load_state_dict(resume["optimizer"])
        if resume.get("scaler") and use_amp:
            scaler.load_state_dict(resume["scaler"])
        outcome.start_epoch = int(resume["epoch"])
        outcome.history = [EpochRecord(**h) for h in resume.get("history", [])]
        outcome.best_val = resume.get("best_val")
        outcome.best_epoch = resume.get("best_epoch")
        _set_rng(resume.get("rng"))

    for epoch in range(outcome.start_epoch, cfg.epochs):
        t0 = time.perf_counter()
        train_ds.set_epoch(epoch)
        sampler = epoch_sampler(train_ds, cfg, dist, epoch)
        loader = DataLoader(
            train_ds,
            batch_size=cfg.batch,
            sampler=sampler,
            num_workers=cfg.workers,
            pin_memory=device.type == "cuda",
            drop_last=False,
        )
        iters = len(loader)
        model.train()
        loss_sum, n_sum = 0.0, 0
        with progress.task(f"epoch {epoch + 1}/{cfg.epochs}", total=iters, unit="batches") as bar:
            for it, batch in enumerate(loader):
                lr = lr_for(cfg, epoch, it, iters)
                for g in opt.param_groups:
                    g["lr"] = lr
                ranges = batch["ranges"].to(device, non_blocking=True)
                poses = batch["poses"].to(device, non_blocking=True)
                target = batch["target"].to(device, non_blocking=True)
                res = batch.get("residuals")
                with autocast(device, use_amp):
                    logits = net(ranges, poses) if res is None else net(ranges, poses, res.to(device))
                loss = criterion(logits, target)
                opt.zero_grad(set_to_none=True)
                scaler.scale(loss).backward()
                scaler.step(opt)
                scaler.update()
                loss_sum += float(loss.detach()) * ranges.shape[0]
                n_sum += ranges.shape[0]
                bar.advance()
        loss_sum = all_reduce_sum(loss_sum, dist, device)
        n_sum = int(all_reduce_sum(float(n_sum), dist, device))
        rec = EpochRecord(epoch + 1, lr_for(cfg, epoch, iters - 1, iters), loss_sum / max(n_sum, 1), None, 0.0)
        if dist.main:
            rec.val = validate(model)
            better = rec.val is None or outcome.best_val is None or rec.val > outcome.best_val
            if better:
                rec.best = True
                outcome.best_val, outcome.best_epoch = rec.val, rec.epoch
            rec.seconds = time.perf_counter() - t0
            outcome.history.append(rec)
            if better:
                on_best(model, rec)
            save_state(
                state_path,
                {
                    "format": STATE_FORMAT,
                    "version": STATE_VERSION,
                    "epoch": epoch + 1,
                    "model": model.state_dict(),
                    "model_config": model.config(),
                    "sensor": model.sensor.to_dict(),
                    "optimizer": opt.state_dict(),
                    "scaler": scaler.state_dict() if use_amp else None,
                    "config": asdict(cfg),
                    "weights": weights.tolist(),
                    "history": [asdict(h) for h in outcome.history],
                    "best_val": outcome.best_val,
                    "best_epoch": outcome.best_epoch,
                    "rng": _get_rng(),
                    **(extra_state or {}),
                },
            )
            progress.log(
                f"epoch {rec.epoch}: loss {rec.loss:.4f}, lr {rec.lr:.5f}"
                + ("" if rec.val is None else f", validation {getattr(validate, 'metric', '')} {100 * rec.val:.2f} %")
                + (" (best)" if rec.best and rec.val is not None else "")
            )
        else:
            outcome.history.append(rec)
        barrier(dist)
    return outcome
