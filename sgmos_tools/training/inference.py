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

from ..detect.pairs import PairPoses
from ..labels import MOS_MOVING, MOS_STATIC
from ..store.reader import SequenceStore
from ..store.residuals import cached_residuals, read_residuals
from ..store.windows import previous_index, scan_inputs


class ScanInputs(Dataset):
    """(t, ranges, poses, scans, residuals) of chosen scans of a store, for a DataLoader that prefetches while the
    network runs; ``residuals`` n > 0 reads n cached residual images per scan (else an empty tensor);
    ``refine_poses``: the scan-to-scan poses refined per pair as the geometric method refines them
    (`detect.pairs.PairPoses`: real poses are off by more than the network tolerates)."""

    def __init__(
        self, store: SequenceStore, indices: Sequence[int], n_scans: int, residuals: int = 0, refine_poses: bool = False
    ) -> None:
        self.store, self.indices, self.n_scans, self.residuals = store, list(indices), n_scans, residuals
        self.refine_poses = refine_poses
        self._pairs: PairPoses | None = None  # made where it is used (a DataLoader worker), never pickled

    def __getstate__(self) -> dict:
        return {**self.__dict__, "_pairs": None}

    def __len__(self) -> int:
        return len(self.indices)

    def pairs(self) -> PairPoses | None:
        """The refined scan-to-scan poses (None when not refining)."""
        if self.refine_poses and self._pairs is None:
            self._pairs = PairPoses(self.store, cache=2 * self.n_scans + 2)
        return self._pairs

    def __getitem__(self, i: int) -> tuple[int, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        t = self.indices[i]
        pairs = self.pairs()
        ranges, poses = scan_inputs(self.store, t, self.n_scans, None if pairs is None else pairs.relative)
        scans = torch.tensor([previous_index(t, k, len(self.store)) for k in range(self.n_scans)], dtype=torch.int64)
        res = read_residuals(self.store, t, self.residuals) if self.residuals else np.zeros(0, dtype=np.float32)
        return (
            t,
            torch.from_numpy(np.ascontiguousarray(ranges)),
            torch.from_numpy(poses.astype(np.float32)),
            scans,
            torch.from_numpy(res),
        )


def residuals_to_read(model: torch.nn.Module, store: SequenceStore) -> int:
    """How many cached residual images per scan the model can take from ``store`` (0: it computes its own)."""
    variant = getattr(model, "variant", None)
    if variant is None or getattr(model, "mos", None) is None or "residual" not in variant.inputs:
        return 0
    # torch's stubs read any attribute of a Module as Tensor | Module; a model with a variant and a MOS module is
    # an SGMOS, whose sensor this is
    sensor = model.sensor
    return variant.residuals if cached_residuals(store, variant.residuals, sensor) else 0  # type: ignore[arg-type]


class FeatureCache:
    """Semantic features by scan index, for the scans a sequence will ask for again (the next scans' previous
    ones); a scan's features depend on its range image only, so reusing them changes nothing but the time."""

    def __init__(self, model: torch.nn.Module, keep: int) -> None:
        self.model, self.keep = model, max(keep, 1)
        self.features: dict[int, torch.Tensor] = {}

    def batch(self, ranges: torch.Tensor, scans: torch.Tensor) -> torch.Tensor:
        """(B, S, n_semantic, H, W) features of a batch; only scans not seen before go through the network."""
        B, S = scans.shape
        ids = scans.tolist()
        new: dict[int, tuple[int, int]] = {}
        for b in range(B):
            for k in range(S):
                if ids[b][k] not in self.features and ids[b][k] not in new:
                    new[ids[b][k]] = (b, k)
        if new:
            images = torch.stack([ranges[b, k] for b, k in new.values()])[None]  # (1, n_new, 5, H, W)
            feats = self.model.semantic_features(images)[0]  # type: ignore[operator]  # an SGMOS (torch stubs)
            for j, i in enumerate(new):
                self.features[i] = feats[j]
        out = torch.stack([torch.stack([self.features[i] for i in row]) for row in ids])
        newest = max(max(row) for row in ids)
        for i in [i for i in self.features if i <= newest - self.keep]:  # scans no later sample will ask for
            del self.features[i]
        return out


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
    store: SequenceStore, t: int, probs: torch.Tensor, range_image: torch.Tensor, *, compiled_vote: bool = True
) -> tuple[np.ndarray, np.ndarray]:
    """Back-project (3, H, W) pixel probabilities to every point of scan t with the kNN vote of method.md 7
    (on the CPU by its compiled form unless ``compiled_vote`` is False; both give the same classes)."""
    from ..models.knn import knn_vote
    from ..models.knn_compiled import knn_vote_compiled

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
    if compiled_vote and dev.type == "cpu":
        voted_np = knn_vote_compiled(range_image.float().numpy(), probs.numpy(), point_range.numpy(), r.numpy(),
                                     c.numpy(), n_classes=probs.shape[0])  # fmt: skip
    else:
        pred = probs.argmax(dim=0)
        voted_np = knn_vote(range_image.float(), pred, point_range, r, c, n_classes=probs.shape[0]).cpu().numpy()
    mos[ok] = voted_np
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
    reuse_features: bool = True,
    use_cache: bool = True,
    compiled_vote: bool = True,
    compiled_asa: bool = True,
    refine_poses: bool = True,
) -> Iterator[PointPrediction]:
    """Yield the per-point prediction of each chosen scan (all by default), in order, in batches of ``batch``.

    With ``reuse_features`` each scan's semantic features are computed once and reused by the later scans that
    take it as a previous scan (for consecutive scans about 1 / n_scans of the semantic work). With ``use_cache``
    a variant with residual inputs reads them from the store's cache when it covers them (same numbers).
    ``compiled_vote`` / ``compiled_asa``: the compiled CPU forms of the kNN vote and of ASA (same classes, same
    features; False: the torch forms, the path before they existed). ``refine_poses``: each scan-to-scan pose
    refined by point-to-plane ICP first, as the geometric method does (uniform range images only; a store in the
    beams mode keeps its poses).
    """
    device = torch.device(device)
    n_scans = int(getattr(model, "n_scans", 2))
    idx = list(range(len(store))) if indices is None else list(indices)
    if not idx:
        return
    refine = refine_poses and store.sensor.projection == "uniform"
    # cached residual images were made with the store's poses: with refined ones the model computes its own
    residuals = residuals_to_read(model, store) if use_cache and not refine else 0
    loader = DataLoader(
        ScanInputs(store, idx, n_scans, residuals, refine_poses=refine),
        batch_size=max(1, batch),
        num_workers=workers,
        pin_memory=device.type == "cuda",
    )
    was_training, was_compiled = model.training, getattr(model, "compiled_asa", None)
    model.eval()
    if not compiled_asa and hasattr(model, "compiled_asa"):
        # for this call only; True leaves the model's own setting (torch's stubs type Module attributes as tensors)
        model.compiled_asa = False  # type: ignore[assignment]
    cache = FeatureCache(model, n_scans) if reuse_features and getattr(model, "uses_features", False) else None
    try:
        for ts, ranges, poses, scans, res in loader:
            ranges = ranges.to(device, non_blocking=True)
            poses = poses.to(device, non_blocking=True)
            kw = {"residuals": res.to(device, non_blocking=True)} if res.ndim == 4 else {}
            with autocast(device, amp):
                args = (ranges, poses) if cache is None else (ranges, poses, cache.batch(ranges, scans))
                probs = model(*args, **kw)
            probs = probs.float()
            for b, t in enumerate(ts.tolist()):
                mos, prob = points_from_probs(store, t, probs[b], ranges[b, 0, 0], compiled_vote=compiled_vote)
                yield PointPrediction(t, mos, prob)
    finally:
        model.train(was_training)
        if hasattr(model, "compiled_asa"):
            model.compiled_asa = was_compiled  # type: ignore[assignment]  # (see above)
