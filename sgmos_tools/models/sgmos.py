"""The SG-MOS network (method.md section 1) composed from parts: semantic module on every scan it needs, ASA,
MOS module on the inputs a ``Variant`` names (models/variants.py); every row of the paper's tables and LMNet.

Callers pass the range images as stored (range, x, y, z, intensity; range -1 where empty); the per-channel
normalisation and the valid mask are applied inside, from buffers set from the sensor's statistics.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import torch
from torch import nn

from ..errors import ConfigError
from ..labels import NUM_SEMANTIC
from ..sensors.model import Sensor
from .asa import asa
from .free_space import free_space_images
from .rangenet import RangeNet
from .residual import residual_images
from .salsanext import PUBLISHED_WIDTH, SalsaNext
from .variants import FEATURE_INPUTS, SGMOS_DEFAULT, VARIANTS, Variant

N_MOS_CLASSES = 3
MOVABLE_SEMANTIC = tuple(range(1, 9))  # car, bicycle, motorcycle, truck, other-vehicle, person, bicyclist, motorcyclist


def make_module(arch: str, in_channels: int, n_classes: int, width: int) -> SalsaNext | RangeNet:
    """SalsaNext or RangeNet++ with the given inputs, classes and width."""
    nets: dict[str, type[SalsaNext] | type[RangeNet]] = {"salsanext": SalsaNext, "rangenet": RangeNet}
    return nets[arch](in_channels, n_classes, width=width)


class SGMOS(nn.Module):
    """Semantics-guided MOS: ``forward(ranges (B, S, 5, H, W), rel_poses (B, S-1, 4, 4)) -> (B, 3, H, W)`` probs.

    Scan 0 of ``ranges`` is the current scan, scan k the k-th previous; rel_poses[:, k-1] = T_k^0 takes the points
    of scan k into the frame of scan 0; S is ``n_scans`` (the variant's loaded scans). By default (the paper's
    final row) the MOS module sees [R0 normalised, F0, F1->0, ..., F(S-1)->0] over ``n_scans`` scans; ``variant``
    picks any other row (its own number of scans then replaces ``n_scans``).
    The semantic module is frozen by default (no gradients, kept in eval mode); ``semantic`` / ``mos`` are None in
    variants without that module.
    """

    means: torch.Tensor  # buffers (they move with the module): the sensor's input normalisation
    stds: torch.Tensor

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
        variant: Variant | None = None,
    ) -> None:
        super().__init__()
        if variant is None:
            if n_scans < 2:
                raise ValueError(f"SG-MOS needs at least 2 scans (the current and one previous), got {n_scans}")
            variant = dataclasses.replace(VARIANTS[SGMOS_DEFAULT], scans=n_scans)
        self.variant = variant.check()
        if sensor.H % 16 or sensor.W % 16:
            raise ConfigError(f"sensor {sensor.name!r}: the network needs rows and columns in multiples of 16")
        self.sensor = sensor
        self.n_scans = variant.loaded_scans
        self.n_semantic = n_semantic
        self.n_classes = n_classes
        self.width = width
        self.semantic_width = width if semantic_width is None else semantic_width
        self.semantic: SalsaNext | RangeNet | None = None
        self.mos: SalsaNext | RangeNet | None = None
        if variant.needs_semantic:
            assert variant.semantic is not None
            self.semantic = make_module(variant.semantic, 5, n_semantic, self.semantic_width)
        if variant.mos is not None:
            self.mos = make_module(variant.mos, variant.mos_channels(n_semantic), n_classes, width)
        self.register_buffer("means", torch.tensor(sensor.means, dtype=torch.float32).view(1, 5, 1, 1))
        self.register_buffer("stds", torch.tensor(sensor.stds, dtype=torch.float32).view(1, 5, 1, 1))
        self.freeze_semantic = False
        self.set_semantic_frozen(freeze_semantic)
        self.compiled_asa: bool | None = None  # ASA's compiled CPU form where it applies (asa.asa); not a weight

    def config(self) -> dict[str, Any]:
        """What it takes to rebuild this network (stored in checkpoints)."""
        return {
            "n_scans": self.variant.scans,
            "width": self.width,
            "semantic_width": self.semantic_width,
            "n_semantic": self.n_semantic,
            "n_classes": self.n_classes,
            "freeze_semantic": self.freeze_semantic,
            "variant": self.variant.to_dict(),
        }

    @classmethod
    def from_config(cls, sensor: Sensor, config: dict[str, Any]) -> SGMOS:
        """Rebuild from ``config()`` output; configs without a variant (format 1) are the SG-MOS row."""
        cfg = dict(config)
        variant = Variant.from_dict(dict(cfg["variant"])) if cfg.get("variant") else None
        return cls(
            sensor,
            int(cfg["n_scans"]),
            width=int(cfg["width"]),
            semantic_width=int(cfg["semantic_width"]),
            n_semantic=int(cfg["n_semantic"]),
            n_classes=int(cfg["n_classes"]),
            freeze_semantic=bool(cfg.get("freeze_semantic", True)),
            variant=variant,
        )

    def set_semantic_frozen(self, frozen: bool = True) -> None:
        """Freeze (no gradients, eval mode kept even under .train()) or unfreeze the semantic module."""
        self.freeze_semantic = frozen
        if self.semantic is None:
            return
        for p in self.semantic.parameters():
            p.requires_grad_(not frozen)
        if frozen:
            self.semantic.eval()
        else:
            self.semantic.train(self.training)

    def train(self, mode: bool = True) -> SGMOS:
        super().train(mode)
        if self.freeze_semantic and self.semantic is not None:
            self.semantic.eval()
        return self

    def normalise(self, images: torch.Tensor) -> torch.Tensor:
        """(N, 5, H, W) stored range images -> network input: (value - mean) / std, zero on empty pixels."""
        valid = (images[:, :1] > 0).to(images.dtype)
        return (images - self.means.to(images.dtype)) / self.stds.to(images.dtype) * valid

    def semantic_features(self, ranges: torch.Tensor) -> torch.Tensor:
        """(B, S, 5, H, W) -> (B, S, n_semantic, H, W) softmax features, all scans in one pass."""
        assert self.semantic is not None
        B, S = ranges.shape[:2]
        x = self.normalise(ranges.reshape(B * S, *ranges.shape[2:]))
        with torch.set_grad_enabled(torch.is_grad_enabled() and not self.freeze_semantic):
            f = self.semantic(x)
        return f.reshape(B, S, *f.shape[1:])

    def _moved(self, feats: torch.Tensor, ranges: torch.Tensor, rel_poses: torch.Tensor, k: int) -> torch.Tensor:
        prev = ranges[:, k]
        return asa(feats[:, k], prev[:, 1:4], prev[:, 0] > 0, rel_poses[:, k - 1], self.sensor,
                   compiled=self.compiled_asa)  # type: ignore[return-value]  # fmt: skip

    @property
    def uses_features(self) -> bool:
        """Whether the MOS input takes semantic features (what ``features`` of ``forward`` can supply)."""
        return bool(FEATURE_INPUTS & set(self.variant.inputs))

    def mos_input(
        self,
        ranges: torch.Tensor,
        rel_poses: torch.Tensor,
        features: torch.Tensor | None = None,
        *,
        residuals: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """The input of the MOS module, the variant's parts in order (default [R0 normalised, F0, F1->0, ...]).

        ``features`` (B, S', n_semantic, H, W), S' >= the variant's feature scans: semantic features computed
        before (a sequence reuses the previous scan's); by default they are computed here from ``ranges``.
        ``residuals`` (B, N, H, W), N >= the variant's: residual images cached in the store (store/residuals.py),
        the same numbers as computed here from ``ranges``.
        """
        self._check(ranges, rel_poses)
        v = self.variant
        feats = None
        if self.uses_features:
            scans = v.feature_scans
            feats = self.semantic_features(ranges[:, :scans]) if features is None else features[:, :scans]
        parts: list[torch.Tensor] = []
        for name in v.inputs:
            if name == "r0":
                parts.append(self.normalise(ranges[:, 0]))
            elif name == "residual":
                parts.append(self._residuals(ranges, rel_poses, residuals))
            elif name == "sresidual":  # computed here always: the stores cache the unsigned ones only
                parts.append(residual_images(ranges, rel_poses, v.residuals, self.sensor, signed=True))
            elif name == "free":
                parts.append(free_space_images(ranges, rel_poses, v.residuals, self.sensor))
            else:
                assert feats is not None
                if name == "f0":
                    parts.append(feats[:, 0])
                elif name == "f0-f1":
                    parts.append(feats[:, 0] - self._moved(feats, ranges, rel_poses, 1))
                elif name == "fk":
                    parts += [self._moved(feats, ranges, rel_poses, k) for k in range(1, v.scans)]
                else:  # fk-raw: concatenated without ASA
                    parts += [feats[:, k] for k in range(1, v.scans)]
        return torch.cat(parts, dim=1)

    def _residuals(self, ranges: torch.Tensor, rel_poses: torch.Tensor, cached: torch.Tensor | None) -> torch.Tensor:
        """The variant's N residual images: the cached ones when given (checked for shape), else computed."""
        n = self.variant.residuals
        if cached is None:
            return residual_images(ranges, rel_poses, n, self.sensor)
        B, H, W = ranges.shape[0], self.sensor.H, self.sensor.W
        if cached.ndim != 4 or cached.shape[0] != B or cached.shape[1] < n or tuple(cached.shape[2:]) != (H, W):
            raise ValueError(f"cached residuals must be ({B}, >={n}, {H}, {W}), got {tuple(cached.shape)}")
        return cached[:, :n].to(ranges.dtype)

    def forward_logits(
        self,
        ranges: torch.Tensor,
        rel_poses: torch.Tensor,
        features: torch.Tensor | None = None,
        *,
        residuals: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """MOS scores before the softmax, (B, 3, H, W) (for a numerically stable loss); what the MOS stage trains,
        so the semantics-at-end mask of ``forward`` is not in it."""
        if self.mos is None:
            self._check(ranges, rel_poses)
            return torch.log(self._movable_probs(self.semantic_features(ranges[:, :1])[:, 0]).clamp_min(1e-12))
        return self.mos.forward_logits(self.mos_input(ranges, rel_poses, features, residuals=residuals))

    def forward(
        self,
        ranges: torch.Tensor,
        rel_poses: torch.Tensor,
        features: torch.Tensor | None = None,
        *,
        residuals: torch.Tensor | None = None,
    ) -> torch.Tensor:
        if self.mos is None:
            return torch.exp(self.forward_logits(ranges, rel_poses))
        probs = torch.softmax(self.forward_logits(ranges, rel_poses, features, residuals=residuals), dim=1)
        if self.variant.semantics_at_end:
            sem = self.semantic_features(ranges[:, :1])[:, 0].argmax(dim=1)
            movable = torch.zeros_like(sem, dtype=torch.bool)
            for c in MOVABLE_SEMANTIC:
                movable |= sem == c
            static = probs[:, 1] + torch.where(movable, 0.0, probs[:, 2])
            probs = torch.stack([probs[:, 0], static, torch.where(movable, probs[:, 2], 0.0)], dim=1)
        return probs

    def _movable_probs(self, feats: torch.Tensor) -> torch.Tensor:
        """(B, 3, H, W) from semantic probabilities: moving wins where the best movable class beats the rest."""
        movable = torch.zeros(feats.shape[1], dtype=torch.bool, device=feats.device)
        movable[list(MOVABLE_SEMANTIC)] = True
        best_moving = feats[:, movable].amax(dim=1)
        best_static = feats[:, ~movable].amax(dim=1)
        p = best_moving / (best_moving + best_static).clamp_min(1e-12)
        return torch.stack([torch.zeros_like(p), 1.0 - p, p], dim=1)

    def _check(self, ranges: torch.Tensor, rel_poses: torch.Tensor) -> None:
        H, W = self.sensor.H, self.sensor.W
        if ranges.ndim != 5 or ranges.shape[1] != self.n_scans or ranges.shape[2:] != (5, H, W):
            raise ValueError(f"ranges must be (B, {self.n_scans}, 5, {H}, {W}), got {tuple(ranges.shape)}")
        want = (ranges.shape[0], self.n_scans - 1, 4, 4)
        if tuple(rel_poses.shape) != want:
            raise ValueError(f"rel_poses must be {want}, got {tuple(rel_poses.shape)}")


def variant_summary(
    variant: Variant, *, width: int = PUBLISHED_WIDTH, n_semantic: int = NUM_SEMANTIC
) -> dict[str, Any]:
    """Name, MOS inputs and parameter counts of a variant (built on the meta device: no memory, no weights).

    ``params``: the whole network with every module trainable (as the paper counts); ``mos_params``: what
    ``train --stage mos`` trains (the semantic module frozen).
    """
    from ..sensors.presets import get_sensor
    from .salsanext import count_trainable

    with torch.device("meta"):
        model = SGMOS(get_sensor("hdl64"), width=width, n_semantic=n_semantic, variant=variant, freeze_semantic=False)
    return {
        "name": variant.name,
        "description": variant.description,
        "inputs": list(variant.inputs),
        "mos_channels": variant.mos_channels(n_semantic),
        "scans": variant.scans,
        "residuals": variant.residuals,
        "semantic": variant.semantic if variant.needs_semantic else None,
        "mos": variant.mos,
        "params": count_trainable(model),
        "mos_params": 0 if model.mos is None else count_trainable(model.mos),
    }
