"""Training samples from sequence stores: the cached range images of a scan and its previous scan(s), the relative
poses, and per-pixel targets projected from the point labels through the stored index map.

Range images are memory-mapped, so a DataLoader worker reads only the pages a sample touches.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.utils.data import Dataset

from ..errors import ConfigError, InputError
from ..io.kitti import read_label
from ..labels import MOS_UNLABELED, NUM_SEMANTIC, to_mos, to_semantic20
from ..store.predictions import read_probability
from ..store.reader import SequenceStore
from ..store.residuals import read_residuals
from ..store.windows import scan_inputs
from .augment import Augmenter

GROUND_TRUTH = "ground-truth"


def pixel_targets(index: np.ndarray, point_classes: np.ndarray) -> np.ndarray:
    """(H, W) int64 class of the point that won each pixel; 0 (ignored) on empty pixels."""
    out = np.zeros(index.shape, dtype=np.int64)
    hit = index >= 0
    out[hit] = point_classes[index[hit]]
    return out


class PointLabels:
    """Where a store's training labels come from: its ground truth, or a predictions folder (9 / 251 per point).

    With ``confidence`` and a predictions folder that holds ``NNNNNN.prob.npy`` moving probabilities, points whose
    probability lies within ``confidence`` of 0.5 get class 0 and are ignored by the loss.
    """

    def __init__(self, store: SequenceStore, source: str | Path = GROUND_TRUTH, *, confidence: float | None = None):
        self.store = store
        self.source = source
        self.confidence = confidence
        if source == GROUND_TRUTH:
            if not store.has_labels:
                raise InputError(store.root, "store has no ground-truth labels; use --labels geometric or a folder")
            self.folder = None
        else:
            self.folder = Path(source)
            if not self.folder.is_dir():
                raise InputError(self.folder, "labels folder not found")

    @property
    def has_semantics(self) -> bool:
        return self.folder is None

    def raw(self, t: int) -> np.ndarray:
        """Raw SemanticKITTI labels of every point of scan t."""
        n = self.store.num_points(t)
        if self.folder is None:
            labels = self.store.labels(t)
            assert labels is not None
            return labels
        return read_label(self.folder / f"{self.store.names[t]}.label", expected=n)

    def mos(self, t: int) -> np.ndarray:
        """MOS class (0/1/2) of every point of scan t, unconfident ones set to 0."""
        cls = to_mos(self.raw(t))
        if self.folder is not None and self.confidence is not None:
            prob_file = self.folder / f"{self.store.names[t]}.prob.npy"
            if prob_file.is_file():
                prob = read_probability(prob_file).astype(np.float32)  # checked: one line when damaged
                if prob.shape != cls.shape:
                    raise InputError(prob_file, f"has {prob.size} values for {cls.size} points")
                cls[np.abs(prob - 0.5) < self.confidence] = MOS_UNLABELED
        return cls

    def semantic(self, t: int) -> np.ndarray:
        if not self.has_semantics:
            raise ConfigError("semantic training needs ground-truth semantic labels (--labels ground-truth)")
        return to_semantic20(self.raw(t))


class MOSDataset(Dataset):
    """Samples over every scan of every store: ranges (S,5,H,W), poses (S-1,4,4), target (H,W) long.

    ``stage`` 'mos' gives MOS targets (0 ignored, 1 static, 2 moving), 'semantic' the 20 learning classes;
    ``every`` k keeps scans 0, k, 2k, ... of each store as samples.
    """

    def __init__(
        self,
        stores: list[SequenceStore],
        *,
        labels: list[PointLabels] | None = None,
        n_scans: int = 2,
        stage: str = "mos",
        augment: Augmenter | None = None,
        every: int = 1,
        residuals: int = 0,
    ) -> None:
        if every < 1:
            raise ConfigError(f"--every must be at least 1, got {every}")
        if stage not in {"mos", "semantic"}:
            raise ConfigError(f"--stage must be mos or semantic, got {stage!r}")
        if not stores:
            raise ConfigError("no training stores given")
        sensors = {(s.sensor.H, s.sensor.W) for s in stores}
        if len(sensors) > 1:
            raise ConfigError(f"training stores have different image sizes: {sorted(sensors)}")
        self.stores = stores
        self.labels = labels or [PointLabels(s) for s in stores]
        self.n_scans = n_scans
        self.stage = stage
        self.augment = augment
        if residuals and augment is not None:
            raise ConfigError("cached residuals describe the stored scans; with augmentation they are computed")
        self.residuals = residuals  # cached residual images per sample (store/residuals.py), 0: none read
        # every k-th scan of each store (the paper's ablation subset, sampled at equal intervals); a sample's
        # previous scans stay the adjacent ones
        self.items = [(si, t) for si, s in enumerate(stores) for t in range(0, len(s), every)]
        self.epoch = 0

    def __len__(self) -> int:
        return len(self.items)

    @property
    def n_classes(self) -> int:
        return 3 if self.stage == "mos" else NUM_SEMANTIC

    def set_epoch(self, epoch: int) -> None:
        """Reseeds the augmentation per epoch (and per item), so runs and resumed runs are reproducible."""
        self.epoch = epoch

    def point_classes(self, si: int, t: int) -> np.ndarray:
        lab = self.labels[si]
        return lab.mos(t) if self.stage == "mos" else lab.semantic(t)

    def __getitem__(self, i: int) -> dict[str, Any]:
        si, t = self.items[i]
        store = self.stores[si]
        ranges, poses = scan_inputs(store, t, self.n_scans)
        target = pixel_targets(store.index_map(t), self.point_classes(si, t))
        if self.augment is not None:
            rng = np.random.default_rng([self.augment.seed, self.epoch, i])
            ranges, poses, target = self.augment(ranges, poses, target, store.sensor, rng)
        item = {
            "ranges": torch.from_numpy(np.ascontiguousarray(ranges, dtype=np.float32)),
            "poses": torch.from_numpy(np.ascontiguousarray(poses, dtype=np.float32)),
            "target": torch.from_numpy(target),
        }
        if self.residuals:
            item["residuals"] = torch.from_numpy(read_residuals(store, t, self.residuals))
        return item

    def class_counts(self) -> np.ndarray:
        """Pixel count per class over all samples (no augmentation), for the class weights."""
        counts = np.zeros(self.n_classes, dtype=np.int64)
        for si, t in self.items:
            target = pixel_targets(self.stores[si].index_map(t), self.point_classes(si, t))
            counts += np.bincount(target.ravel(), minlength=self.n_classes)[: self.n_classes]
        return counts


__all__ = ["GROUND_TRUTH", "MOSDataset", "PointLabels", "pixel_targets"]
