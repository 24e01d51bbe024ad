"""The SG-MOS network (method.md section 1): semantic SalsaNext on every scan, ASA, MOS SalsaNext.

Callers pass the range images as stored (range, x, y, z, intensity; range -1 where empty); the per-channel
normalisation and the valid mask are applied inside, from buffers set from the sensor's statistics.
"""

from __future__ import annotations

from typing import Any

import torch
from torch import nn

from ..labels import NUM_SEMANTIC
from ..sensors import Sensor
from .asa import asa
from .salsanext import PUBLISHED_WIDTH, SalsaNext

N_MOS_CLASSES = 3


class SGMOS(nn.Module):
    """Semantics-guided MOS: ``forward(ranges (B, S, 5, H, W), rel_poses (B, S-1, 4, 4)) -> (B, 3, H, W)`` probs.

    Scan 0 of ``ranges`` is the current scan, scan k the k-th previous; rel_poses[:, k-1] = T_k^0 takes the points
    of scan k into the frame of scan 0. The MOS module sees [R0 normalised, F0, F1->0, ..., F(S-1)->0], i.e.
    5 + 20 * n_scans channels. The semantic module is frozen by default (no gradients, kept in eval mode).
    """

    def __init__(
        self,
        sensor: Sensor,
        n_scans: int = 2,
        *,
        width: int = PUBLISHED_WIDTH,
        semantic_width: int | None = None,
        n_semantic: int = NUM_SEMANTIC,
        n_classes: int = N_MOS_CLASSES,
        freeze_semantic: bool = True,
    ) -> None:
        super().__init__()
        if n_scans < 2:
            raise ValueError(f"SG-MOS needs at least 2 scans (the current and one previous), got {n_scans}")
        self.sensor = sensor
        self.n_scans = n_scans
        self.n_semantic = n_semantic
        self.n_classes = n_classes
        self.width = width
        self.semantic_width = width if semantic_width is None else semantic_width
        self.semantic = SalsaNext(5, n_semantic, width=self.semantic_width)
        self.mos = SalsaNext(5 + n_semantic * n_scans, n_classes, width=width)
        self.register_buffer("means", torch.tensor(sensor.means, dtype=torch.float32).view(1, 5, 1, 1))
        self.register_buffer("stds", torch.tensor(sensor.stds, dtype=torch.float32).view(1, 5, 1, 1))
        self.freeze_semantic = False
        self.set_semantic_frozen(freeze_semantic)

    def config(self) -> dict[str, Any]:
        """What it takes to rebuild this network (stored in checkpoints)."""
        return {
            "n_scans": self.n_scans,
            "width": self.width,
            "semantic_width": self.semantic_width,
            "n_semantic": self.n_semantic,
            "n_classes": self.n_classes,
            "freeze_semantic": self.freeze_semantic,
        }

    def set_semantic_frozen(self, frozen: bool = True) -> None:
        """Freeze (no gradients, eval mode kept even under .train()) or unfreeze the semantic module."""
        self.freeze_semantic = frozen
        for p in self.semantic.parameters():
            p.requires_grad_(not frozen)
        if frozen:
            self.semantic.eval()
        else:
            self.semantic.train(self.training)

    def train(self, mode: bool = True) -> SGMOS:
        super().train(mode)
        if self.freeze_semantic:
            self.semantic.eval()
        return self

    def normalise(self, images: torch.Tensor) -> torch.Tensor:
        """(N, 5, H, W) stored range images -> network input: (value - mean) / std, zero on empty pixels."""
        valid = (images[:, :1] > 0).to(images.dtype)
        return (images - self.means.to(images.dtype)) / self.stds.to(images.dtype) * valid

    def semantic_features(self, ranges: torch.Tensor) -> torch.Tensor:
        """(B, S, 5, H, W) -> (B, S, n_semantic, H, W) softmax features, all scans in one pass."""
        B, S = ranges.shape[:2]
        x = self.normalise(ranges.reshape(B * S, *ranges.shape[2:]))
        with torch.set_grad_enabled(torch.is_grad_enabled() and not self.freeze_semantic):
            f = self.semantic(x)
        return f.reshape(B, S, *f.shape[1:])

    def mos_input(
        self, ranges: torch.Tensor, rel_poses: torch.Tensor, features: torch.Tensor | None = None
    ) -> torch.Tensor:
        """The (B, 5 + 20 * S, H, W) input of the MOS module: [R0 normalised, F0, F1->0, ...].

        ``features`` (B, S, n_semantic, H, W): semantic features computed before (a sequence reuses the previous
        scan's); by default they are computed here from ``ranges``.
        """
        self._check(ranges, rel_poses)
        S = ranges.shape[1]
        feats = self.semantic_features(ranges) if features is None else features
        parts = [self.normalise(ranges[:, 0]), feats[:, 0]]
        for k in range(1, S):
            prev = ranges[:, k]
            parts.append(asa(feats[:, k], prev[:, 1:4], prev[:, 0] > 0, rel_poses[:, k - 1], self.sensor))
        return torch.cat(parts, dim=1)

    def forward_logits(
        self, ranges: torch.Tensor, rel_poses: torch.Tensor, features: torch.Tensor | None = None
    ) -> torch.Tensor:
        """MOS scores before the softmax, (B, 3, H, W) (for a numerically stable loss)."""
        return self.mos.forward_logits(self.mos_input(ranges, rel_poses, features))

    def forward(
        self, ranges: torch.Tensor, rel_poses: torch.Tensor, features: torch.Tensor | None = None
    ) -> torch.Tensor:
        return torch.softmax(self.forward_logits(ranges, rel_poses, features), dim=1)

    def _check(self, ranges: torch.Tensor, rel_poses: torch.Tensor) -> None:
        H, W = self.sensor.H, self.sensor.W
        if ranges.ndim != 5 or ranges.shape[1] != self.n_scans or ranges.shape[2:] != (5, H, W):
            raise ValueError(f"ranges must be (B, {self.n_scans}, 5, {H}, {W}), got {tuple(ranges.shape)}")
        want = (ranges.shape[0], self.n_scans - 1, 4, 4)
        if tuple(rel_poses.shape) != want:
            raise ValueError(f"rel_poses must be {want}, got {tuple(rel_poses.shape)}")
