"""SG-MOS checkpoints: both modules' weights plus everything needed to run them, as untrusted input.

A checkpoint is a torch zip file holding only plain containers, numbers, strings and tensors; it is read with
``torch.load(..., weights_only=True)``, so a file whose pickle would run code is refused, never executed.
"""

from __future__ import annotations

import hashlib
import io
import json
import pickle
import re
from pathlib import Path
from typing import Any

import torch

from ..errors import CheckpointError, ConfigError
from ..io.atomic import atomic_write_bytes
from ..labels import MOS_NAMES, SEMANTIC_NAMES
from ..sensors.model import Sensor
from .sgmos import SGMOS

CHECKPOINT_FORMAT = "sgmos-checkpoint"
CHECKPOINT_VERSION = 2  # 2: config records the variant; a module a variant lacks is stored as {}
READABLE_VERSIONS = (1, 2)  # 1: always the SG-MOS row (R0, F0, F1->0 ...), both modules SalsaNext
REQUIRED = ("format", "version", "config", "sensor", "normalisation", "classes", "semantic", "mos", "provenance")


def _plain(value: Any) -> Any:
    """JSON-safe copy (paths, numpy scalars -> str/float): provenance must load under weights_only."""
    return json.loads(json.dumps(value, default=str))


def refusal(error: Exception) -> str:
    """The one-line reason a weights-only load refused a file (the global it would have had to import)."""
    found = re.search(r"nsupported (?:global: )?GLOBAL ([\w.]+)", str(error))
    what = f"it needs {found.group(1)}" if found else "not plain weights"
    return f"refused: the file holds objects that could run code when loaded ({what})"


def checkpoint_dict(model: SGMOS, *, provenance: dict[str, Any]) -> dict[str, Any]:
    """The checkpoint content for ``model`` (weights on the CPU)."""
    cpu = {name: {} if m is None else m.state_dict() for name, m in (("semantic", model.semantic), ("mos", model.mos))}
    return {
        "format": CHECKPOINT_FORMAT,
        "version": CHECKPOINT_VERSION,
        "config": model.config(),
        "sensor": model.sensor.to_dict(),
        "normalisation": {"means": list(model.sensor.means), "stds": list(model.sensor.stds)},
        "classes": {"mos": list(MOS_NAMES), "semantic": list(SEMANTIC_NAMES)},
        "semantic": {k: v.detach().cpu().clone() for k, v in cpu["semantic"].items()},
        "mos": {k: v.detach().cpu().clone() for k, v in cpu["mos"].items()},
        "provenance": _plain(provenance),
    }


def save_checkpoint(path: str | Path, model: SGMOS, *, provenance: dict[str, Any]) -> None:
    """Write ``model`` to ``path`` atomically (temporary name, then rename)."""
    buf = io.BytesIO()
    torch.save(checkpoint_dict(model, provenance=provenance), buf)
    atomic_write_bytes(path, buf.getvalue())


def read_checkpoint(path: str | Path, device: str | torch.device = "cpu") -> dict[str, Any]:
    """Load and validate the raw checkpoint dict; CheckpointError naming the file on any problem."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(path, "checkpoint not found")
    try:
        ckpt = torch.load(path, map_location=device, weights_only=True)
    except pickle.UnpicklingError as e:
        raise CheckpointError(path, refusal(e)) from None
    except Exception as e:  # torch raises RuntimeError, EOFError, ... for damaged files
        raise CheckpointError(path, f"not a readable checkpoint ({type(e).__name__}: {str(e)[:160]})") from None
    if not isinstance(ckpt, dict) or ckpt.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointError(
            path, "not an sgmos-tools checkpoint (for published SalsaNext weights use import-weights)"
        )
    if ckpt.get("version") not in READABLE_VERSIONS:
        raise CheckpointError(
            path,
            f"checkpoint format version {ckpt.get('version')!r} is not supported "
            f"(this reads {', '.join(map(str, READABLE_VERSIONS))})",
        )
    missing = [k for k in REQUIRED if k not in ckpt]
    if missing:
        raise CheckpointError(path, f"checkpoint lacks: {', '.join(missing)}")
    return ckpt


def model_from_checkpoint(ckpt: dict[str, Any], path: str | Path = "<checkpoint>") -> SGMOS:
    """Build the SG-MOS network a validated checkpoint dict describes and load its weights."""
    try:
        sensor = Sensor.from_dict(dict(ckpt["sensor"]))
        norm = ckpt["normalisation"]
        sensor = sensor.with_stats(tuple(norm["means"]), tuple(norm["stds"]))
        cfg = dict(ckpt["config"])
        if ckpt["version"] == 1:
            cfg.pop("variant", None)
        model = SGMOS.from_config(sensor, cfg)
    except (ConfigError, KeyError, TypeError, ValueError) as e:
        raise CheckpointError(path, f"bad network description in checkpoint: {e}") from None
    for name, module in (("semantic", model.semantic), ("mos", model.mos)):
        if module is None:
            if ckpt[name]:
                raise CheckpointError(path, f"variant {model.variant.name} has no {name} module but weights for one")
            continue
        load_module_state(module, ckpt[name], path, what=f"{name} module")
    return model


def load_checkpoint(path: str | Path, device: str | torch.device = "cpu") -> tuple[SGMOS, dict[str, Any]]:
    """(model in eval mode on ``device``, checkpoint metadata without the weights)."""
    ckpt = read_checkpoint(path, "cpu")
    model = model_from_checkpoint(ckpt, path).to(device).eval()
    meta = {k: v for k, v in ckpt.items() if k not in ("semantic", "mos")}
    return model, meta


def load_module_state(module: torch.nn.Module, state: Any, path: str | Path, *, what: str) -> None:
    """Load a state_dict, turning missing/unexpected keys and shape mismatches into one CheckpointError."""
    if not isinstance(state, dict):
        raise CheckpointError(path, f"{what}: weights are not a state_dict")
    own = module.state_dict()
    missing = [k for k in own if k not in state]
    unexpected = [k for k in state if k not in own]
    shapes = [
        f"{k} {_shape(state[k])} != {tuple(v.shape)}"
        for k, v in own.items()
        if k in state and (not isinstance(state[k], torch.Tensor) or state[k].shape != v.shape)
    ]
    problems = []
    if missing:
        problems.append(f"{len(missing)} missing keys (e.g. {', '.join(missing[:3])})")
    if unexpected:
        problems.append(f"{len(unexpected)} unexpected keys (e.g. {', '.join(unexpected[:3])})")
    if shapes:
        problems.append(f"{len(shapes)} shape mismatches (e.g. {'; '.join(shapes[:2])})")
    if problems:
        raise CheckpointError(path, f"{what} does not fit: " + "; ".join(problems))
    module.load_state_dict(state, strict=True)


def _shape(value: Any) -> str:
    return str(tuple(value.shape)) if isinstance(value, torch.Tensor) else type(value).__name__


def file_sha256(path: str | Path) -> str:
    h = hashlib.sha256()
    with Path(path).open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()
