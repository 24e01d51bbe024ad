"""sgmos-tools: LiDAR preprocessing, semantics-guided moving object segmentation and map cleaning.

Heavy modules (numba, torch, open3d) load on first use, so importing the package stays fast.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from .version import __version__

if TYPE_CHECKING:
    from .projection import Projection, project
    from .sensors.model import Sensor
    from .sensors.presets import get_sensor
    from .store.reader import SequenceStore, open_store

_LAZY = {
    "Projection": ".projection",
    "project": ".projection",
    "Sensor": ".sensors",
    "get_sensor": ".sensors",
    "SequenceStore": ".store",
    "open_store": ".store",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name], __name__), name)
    raise AttributeError(f"module 'sgmos_tools' has no attribute {name!r}")


__all__ = ["Projection", "Sensor", "SequenceStore", "__version__", "get_sensor", "open_store", "project"]
