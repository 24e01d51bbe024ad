"""Network inference over a store: batched range images in, per-point MOS classes out (back-projection + kNN vote).

Shared by `segment` and by the validation of `train`, so that the validation IoU is the IoU `segment` gives.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset

from ..labels import MOS_MOVING, MOS_STATIC
from ..store import SequenceStore
from .dataset import scan_inputs


class ScanInputs(Dataset):
    """(t, ranges, poses) of chosen scans of a store, for a DataLoader that prefetches while the network runs."""

    def __init__(self, store: SequenceStore, indices: Sequence[int], n_scans: int) -> None:
        self.store, self.indices, self.n_scans = store, list(indices), n_scans

    def __len__(self) -> int:
        return len(self.indices)

    def __getitem__(self, i: int) -> tuple[int, torch.Tensor, torch.Tensor]:
        t = self.indices[i]
        ranges, poses = scan_inputs(self.store, t, self.n_scans)
        return t, torch.from_numpy(np.ascontiguousarray(ranges)), torch.from_numpy(poses.astype(np.float32))


@dataclass
class PointPrediction:
    t: int
    mos: np.ndarray  # (N,) int64 MOS class per point (1 static, 2 moving)
    moving_prob: np.ndarray  # (N,) float32 moving probability of each point's pixel


def autocast(device: torch.device, enabled: bool) -> contextlib.AbstractContextManager:
    """Mixed precision on CUDA (float16), nothing elsewhere."""
    if enabled and device.type == "cuda":
        return torch.autocast("cuda", dtype=torch.float16)
    return contextlib.nullcontext()


def points_from_probs(
    store: SequenceStore, t: int, probs: torch.Tensor, range_image: torch.Tensor
) -> tuple[np.ndarray, np.ndarray]:
    """Back-project (3, H, W) pixel probabilities to every point of scan t with the kNN vote of method.md 7."""
    from ..models.knn import knn_vote

    dev = probs.device
    row, col = store.pixels(t)
    n = row.shape[0]
    mos = np.full(n, MOS_STATIC, dtype=np.int64)
    prob = np.zeros(n, dtype=np.float32)
    ok = row >= 0
    if not ok.any():
        return mos, prob
    xyz = store.points(t)[ok, :3].astype(np.float64)
    point_range = torch.from_numpy(np.sqrt((xyz * xyz).sum(axis=1)).astype(np.float32)).to(dev)
    r = torch.from_numpy(row[ok].astype(np.int64)).to(dev)
    c = torch.from_numpy(col[ok].astype(np.int64)).to(dev)
    pred = probs.argmax(dim=0)
    voted = knn_vote(range_image.float(), pred, point_range, r, c, n_classes=probs.shape[0])
    mos[ok] = voted.cpu().numpy()
    mos[ok & (mos == 0)] = MOS_STATIC  # class 0 never comes out
    prob[ok] = probs[MOS_MOVING][r, c].float().cpu().numpy()
    return mos, prob


@torch.no_grad()
def predict_store(
    model: torch.nn.Module,
    store: SequenceStore,
    indices: Sequence[int] | None = None,
    *,
    device: torch.device | str = "cpu",
    batch: int = 4,
    workers: int = 0,
    amp: bool = True,
) -> Iterator[PointPrediction]:
    """Yield the per-point prediction of each chosen scan (all by default), in order, in batches of ``batch``."""
    device = torch.device(device)
    n_scans = int(getattr(model, "n_scans", 2))
    idx = list(range(len(store))) if indices is None else list(indices)
    if not idx:
        return
    loader = DataLoader(
        ScanInputs(store, idx, n_scans),
        batch_size=max(1, batch),
        num_workers=workers,
        pin_memory=device.type == "cuda",
    )
    was_training = model.training
    model.eval()
    try:
        for ts, ranges, poses in loader:
            ranges = ranges.to(device, non_blocking=True)
            poses = poses.to(device, non_blocking=True)
            with autocast(device, amp):
                probs = model(ranges, poses)
            probs = probs.float()
            for b, t in enumerate(ts.tolist()):
                mos, prob = points_from_probs(store, t, probs[b], ranges[b, 0, 0])
                yield PointPrediction(t, mos, prob)
    finally:
        model.train(was_training)
