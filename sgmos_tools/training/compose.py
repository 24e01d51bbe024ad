"""The network a training run starts from: a resumed state's, an --init checkpoint's, or a new variant (which may
take an --init checkpoint's semantic module), and the sensor the training stores agree on. Torch loads lazily."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import ConfigError
from ..sensors.model import Sensor
from ..store.reader import SequenceStore

if TYPE_CHECKING:
    from torch import nn

    from ..models.sgmos import SGMOS
    from ..models.variants import Variant


@dataclass(frozen=True)
class SemanticDonor:
    """The semantic module an --init checkpoint lends a new variant (None: it has none), its width, and the sensor
    whose normalisation it was trained with."""

    module: nn.Module | None
    width: int
    sensor: Sensor


def load_donor(init: str | Path) -> SemanticDonor:
    """The semantic module of the --init checkpoint (a path, or 'demo' for the packaged one)."""
    from ..models.checkpoint import load_checkpoint
    from .demo import resolve_model

    model = load_checkpoint(resolve_model(init))[0]
    return SemanticDonor(model.semantic, model.semantic_width, model.sensor)


def training_sensor(
    stores: list[SequenceStore], sensor: str | None, data_stats: bool, donor: SemanticDonor | None = None
) -> Sensor:
    """The sensor to train with: the stores' common image geometry (ConfigError when they differ), the named
    ``sensor`` when its image size matches, normalised by the stores' own pixel statistics with ``data_stats``,
    else by the ``donor``'s when there is one (its semantic module expects its own normalisation)."""
    from ..sensors import get_sensor

    base = stores[0].sensor
    for s in stores[1:]:
        if (s.sensor.H, s.sensor.W, s.sensor.fov_up, s.sensor.fov_down, s.sensor.projection) != (
            base.H,
            base.W,
            base.fov_up,
            base.fov_down,
            base.projection,
        ):
            raise ConfigError(f"store {s.root} has sensor {s.sensor.name}, {stores[0].root} has {base.name}")
    if sensor is not None:
        chosen = get_sensor(sensor)
        if (chosen.H, chosen.W) != (base.H, base.W):
            raise ConfigError(f"--sensor {chosen.name} is {chosen.H}x{chosen.W}, the stores hold {base.H}x{base.W}")
        base = chosen
    if data_stats:
        stats = [s.stats for s in stores if s.stats]
        if not stats:
            raise ConfigError("--data-stats: the stores carry no statistics")
        w = np.array([st.get("pixels", 1) for st in stats], dtype=np.float64)
        means = np.average([st["means"] for st in stats], axis=0, weights=w)
        stds = np.average([st["stds"] for st in stats], axis=0, weights=w)
        base = base.with_stats(tuple(means.tolist()), tuple(np.maximum(stds, 1e-3).tolist()))
    elif donor is not None:
        base = base.with_stats(tuple(donor.sensor.means), tuple(donor.sensor.stds))
    return base


def take_semantic(model: SGMOS, donor: nn.Module | None, init: str | Path | None) -> None:
    """Copy the semantic module of the --init checkpoint into a new variant (same module type required)."""
    if model.semantic is None:
        return
    if donor is None or type(donor) is not type(model.semantic):
        have = "none" if donor is None else type(donor).__name__
        raise ConfigError(
            f"--init {init}: its semantic module ({have}) is not the variant's ({type(model.semantic).__name__})"
        )
    model.semantic.load_state_dict(donor.state_dict())


def compose_model(
    sensor: Sensor,
    variant: Variant,
    *,
    width: int,
    state: dict[str, Any] | None,
    init: str | Path | None,
    donor: SemanticDonor | None,
) -> SGMOS:
    """The network to train, on the CPU: the resumed training ``state``'s; else, with ``init`` and no ``donor`` (no
    variant option given), the --init checkpoint's; else a new ``variant`` for ``sensor``, taking the ``donor``'s
    semantic module when it has one (without, the new one starts afresh).

    Seed torch first: a new network's weights are drawn here."""
    from ..models.sgmos import SGMOS

    if state is not None:
        model = SGMOS.from_config(Sensor.from_dict(dict(state["sensor"])), dict(state["model_config"]))
        model.load_state_dict(state["model"])
        return model
    if init is not None and donor is None:
        from ..models.checkpoint import load_checkpoint
        from .demo import resolve_model

        return load_checkpoint(resolve_model(init))[0]
    lent = None if donor is None else donor.module  # a donor without a semantic module lends nothing
    semantic_width = donor.width if donor is not None and lent is not None else None
    model = SGMOS(sensor, width=width, variant=variant, semantic_width=semantic_width)
    if lent is not None:
        take_semantic(model, lent, init)
    return model
