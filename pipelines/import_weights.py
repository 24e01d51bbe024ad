"""import-weights: a published SalsaNext semantic state_dict -> an SG-MOS checkpoint (semantic module filled in),
or LiDAR-MOS's published LMNet weights (a SalsaNext with 5 + N inputs and 3 classes) -> an ``lmnet`` checkpoint.

The published SalsaNext files are ``torch.save({'state_dict': ..., ...})`` of a DataParallel model, so keys may
start with ``module.``; a bare state_dict is accepted too. Like checkpoints they are untrusted: read with
``weights_only=True``. The MOS module is fresh (seeded), or taken from an sgmos-tools checkpoint or from a bare
SalsaNext state_dict with 5 + 20 * n_scans inputs and 3 classes.
"""

from __future__ import annotations

import pickle
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sgmos_tools.errors import CheckpointError, ConfigError, InputError
from sgmos_tools.sensors import get_sensor

PREFIXES = ("module.", "model.")


@dataclass
class ImportResult:
    out: Path
    semantic_keys: int
    semantic_width: int
    mos: str  # "fresh (seed N)" or where the MOS weights came from
    n_scans: int
    sensor: str
    variant: str = "sgmos"


def _numpy_scalar_globals() -> list[Any]:
    """numpy scalars and dtypes, which training scripts leave in their saved 'info' dicts: plain numbers, no code."""
    import numpy as np

    core = getattr(np, "_core", None) or np.core
    return [core.multiarray.scalar, np.dtype, *(type(np.dtype(t)) for t in ("f4", "f8", "i4", "i8", "?"))]


def read_state_dict(path: str | Path) -> dict[str, Any]:
    """The tensors of a SalsaNext weights file: {'state_dict': ...} or a bare state_dict, 'module.' stripped."""
    import torch

    path = Path(path)
    if not path.is_file():
        raise CheckpointError(path, "weights file not found")
    from sgmos_tools.models.checkpoint import refusal

    try:
        with torch.serialization.safe_globals(_numpy_scalar_globals()):
            obj = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as e:
        raise CheckpointError(path, refusal(e)) from None
    except Exception as e:  # damaged or foreign files raise many types
        raise CheckpointError(path, f"not a readable torch file ({type(e).__name__})") from None
    if isinstance(obj, dict) and isinstance(obj.get("state_dict"), dict):
        obj = obj["state_dict"]
    if not isinstance(obj, dict) or not obj or not all(isinstance(v, torch.Tensor) for v in obj.values()):
        raise CheckpointError(path, "not a state_dict (expected a dict of tensors, or a dict with 'state_dict')")
    out: dict[str, Any] = {}
    for key, value in obj.items():
        k = str(key)
        for p in PREFIXES:
            if k.startswith(p):
                k = k[len(p) :]
        out[k] = value
    return out


def salsanext_from_state(state: dict[str, Any], path: str | Path, *, what: str) -> Any:
    """A SalsaNext whose input channels, classes and width are read off the weights, loaded strictly."""
    from sgmos_tools.models.checkpoint import load_module_state
    from sgmos_tools.models.salsanext import SalsaNext

    try:
        first, logits = state["downCntx.conv1.weight"], state["logits.weight"]
    except KeyError as e:
        raise CheckpointError(path, f"{what}: not SalsaNext weights (no {e.args[0]})") from None
    width, cin = int(first.shape[0]), int(first.shape[1])
    try:
        net = SalsaNext(cin, int(logits.shape[0]), width=width)
    except ValueError as e:
        raise CheckpointError(path, f"{what}: {e}") from None
    load_module_state(net, state, path, what=what)
    return net


def import_lmnet(src: Path, out: Path, net: Any, *, sensor: str | None) -> ImportResult:
    """LMNet residual weights (SalsaNext, 5 + N inputs, 3 classes) as the MOS module of the ``lmnet`` variant."""
    from sgmos_tools.models.checkpoint import file_sha256, save_checkpoint
    from sgmos_tools.models.sgmos import SGMOS
    from sgmos_tools.models.variants import get_variant

    n = net.in_channels - 5
    if n < 1:
        raise CheckpointError(
            src,
            f"weights map {net.in_channels} inputs to 3 classes: neither a semantic module (5 inputs, 20 classes) "
            "nor LMNet (5 + N inputs, N >= 1, 3 classes)",
        )
    try:
        variant = get_variant("lmnet", residuals=n)
    except ConfigError as e:
        raise CheckpointError(src, f"LMNet weights with {n} residual images: {e}") from None
    sens = get_sensor(sensor or "hdl64")
    model = SGMOS(sens, width=net.width, variant=variant)
    assert model.mos is not None
    model.mos.load_state_dict(net.state_dict())
    provenance = {
        "made_by": "sgmos-tools import-weights",
        "mos_from": str(src),
        "mos_sha256": file_sha256(src),
        "layout": f"LMNet (LiDAR-MOS) SalsaNext residual, N={n}",
        "trained": True,
    }
    save_checkpoint(out, model, provenance=provenance)
    return ImportResult(out, 0, 0, f"{src} (LMNet, {n} residual images)", model.n_scans, sens.name, variant.name)


def import_weights(
    src: str | Path,
    out: str | Path,
    *,
    sensor: str | None = None,
    n_scans: int | None = None,
    mos: str | Path | None = None,
    mos_width: int | None = None,
    seed: int = 0,
    force: bool = False,
    variant: str | None = None,
) -> ImportResult:
    """Write ``out`` (an SG-MOS checkpoint, or the ``variant`` named) with the semantic module from ``src``;
    3-class weights in ``src`` are LMNet's and become an ``lmnet`` checkpoint."""
    import torch

    from sgmos_tools.models.checkpoint import (
        CHECKPOINT_FORMAT,
        file_sha256,
        load_module_state,
        model_from_checkpoint,
        read_checkpoint,
        save_checkpoint,
    )
    from sgmos_tools.models.sgmos import SGMOS
    from sgmos_tools.models.variants import SGMOS_DEFAULT, get_variant
    from sgmos_tools.sensors import Sensor

    src, out = Path(src), Path(out)
    if out.exists() and not force:
        raise InputError(out, "exists; use --force to overwrite it")
    semantic = salsanext_from_state(read_state_dict(src), src, what="semantic module")
    if semantic.n_classes == 3 and mos is None and variant in (None, "lmnet"):
        return import_lmnet(src, out, semantic, sensor=sensor)
    if semantic.in_channels != 5 or semantic.n_classes != 20:
        raise CheckpointError(
            src,
            f"semantic module must map 5 inputs to 20 classes, these weights map {semantic.in_channels} "
            f"to {semantic.n_classes}",
        )
    mos_net = None
    mos_sensor: Sensor | None = None
    mos_desc = f"fresh (seed {seed})"
    if mos is not None:
        mos = Path(mos)
        try:
            raw = torch.load(mos, map_location="cpu", weights_only=True)
        except Exception:  # refused or unreadable: read_state_dict below reports it
            raw = None
        if isinstance(raw, dict) and raw.get("format") == CHECKPOINT_FORMAT:
            donor = model_from_checkpoint(read_checkpoint(mos), mos)
            mos_net, mos_sensor = donor.mos, donor.sensor
        else:
            mos_net = salsanext_from_state(read_state_dict(mos), mos, what="MOS module")
        mos_desc = f"{mos} (sha256 {file_sha256(mos)[:16]})"
        if mos_net is None:
            raise CheckpointError(mos, "checkpoint has no MOS module")
    if mos_net is not None and variant is None:
        assert mos is not None
        if mos_net.n_classes != 3 or (mos_net.in_channels - 5) % 20 or mos_net.in_channels < 45:
            raise CheckpointError(
                mos,
                f"MOS module must map 5 + 20 * n_scans inputs to 3 classes, it maps {mos_net.in_channels} "
                f"to {mos_net.n_classes}",
            )
        scans_in_mos = (mos_net.in_channels - 5) // 20
        if n_scans is not None and n_scans != scans_in_mos:
            raise CheckpointError(mos, f"MOS module takes {scans_in_mos} scans, --scans asked for {n_scans}")
        n_scans = scans_in_mos
    sens = get_sensor(sensor) if sensor is not None else (mos_sensor or get_sensor("hdl64"))
    width = mos_net.width if mos_net is not None else (mos_width or semantic.width)
    try:
        scans = n_scans if variant is not None else (2 if n_scans is None else n_scans)
        chosen = get_variant(variant or SGMOS_DEFAULT, scans=scans)
    except ConfigError as e:
        raise ConfigError(f"--variant: {e}") from None
    if chosen.semantic != "salsanext":
        raise ConfigError(f"variant {chosen.name} has no SalsaNext semantic module to put these weights in")
    torch.manual_seed(seed)
    model = SGMOS(sens, width=width, semantic_width=semantic.width, variant=chosen)
    assert model.semantic is not None
    model.semantic.load_state_dict(semantic.state_dict())
    if mos_net is not None:
        assert mos is not None  # a MOS module came from the --mos file
        if model.mos is None or type(model.mos) is not type(mos_net):
            raise CheckpointError(mos, f"variant {chosen.name} has no SalsaNext MOS module for these weights")
        load_module_state(model.mos, mos_net.state_dict(), mos, what=f"MOS module of {chosen.name}")
    if model.mos is None:
        mos_desc = "none (the variant has no MOS module)"
    provenance = {
        "made_by": "sgmos-tools import-weights",
        "semantic_from": str(src),
        "semantic_sha256": file_sha256(src),
        "mos_from": mos_desc,
        "trained": mos_net is not None,
    }
    save_checkpoint(out, model, provenance=provenance)
    return ImportResult(
        out, len(semantic.state_dict()), semantic.width, mos_desc, model.n_scans, sens.name, chosen.name
    )
