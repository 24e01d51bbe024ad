"""A Foxglove layout (File > Import layout) whose 3D panel colours the exported scans by their ``moving`` field.

The layout JSON holds ``configById`` (panel id -> settings) and ``layout`` (the panel tree; one panel here). The
3D panel ("3D!...") keys its per-topic settings by topic name; a PointCloud2 topic coloured by a field uses
``colorMode: "gradient"`` with ``colorField``, a two-colour ``gradient`` and ``minValue``/``maxValue``, so static
points (0) take the first colour and moving points (1) the second.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

PANEL_ID = "3D!sgmos-export"
STATIC_COLOR, MOVING_COLOR = "#9e9e9eff", "#ff1a1aff"


def cloud_topic_settings(
    field: str = "moving", *, point_size: float = 2.0, decay_time: float = 0.0, flat: str | None = None
) -> dict[str, Any]:
    """3D-panel settings of one PointCloud2 topic: gradient by ``field`` over [0, 1], or one ``flat`` colour."""
    s: dict[str, Any] = {"visible": True, "pointSize": point_size, "pointShape": "circle", "decayTime": decay_time}
    if flat is not None:
        return s | {"colorMode": "flat", "flatColor": flat}
    return s | {
        "colorMode": "gradient",
        "colorField": field,
        "gradient": [STATIC_COLOR, MOVING_COLOR],
        "minValue": 0,
        "maxValue": 1,
    }


def export_layout(
    *, points: str, moving: str, map_topic: str | None, path: str, sensor_frame: str, world_frame: str
) -> dict[str, Any]:
    """The layout of an exported log: scans by ``moving``, moving points alone in red, map grey, path, follow sensor."""
    topics: dict[str, Any] = {
        points: cloud_topic_settings("moving"),
        moving: cloud_topic_settings(flat=MOVING_COLOR, point_size=3.0),
        path: {"visible": True, "type": "line", "lineWidth": 0.1, "gradient": ["#ffd500ff", "#ffd500ff"]},
    }
    if map_topic is not None:
        topics[map_topic] = cloud_topic_settings(flat="#5a6e8cff", point_size=1.0)
    panel = {
        "followTf": sensor_frame,
        "followMode": "follow-position",
        "scene": {"backgroundColor": "#15171c"},
        "layers": {
            "grid": {
                "visible": True,
                "frameLocked": True,
                "label": "Grid",
                "instanceId": "grid",
                "layerId": "foxglove.Grid",
                "size": 100,
                "divisions": 50,
                "color": "#248eff40",
                "frameId": world_frame,
                "order": 1,
            }
        },
        "transforms": {"editable": False},
        "topics": topics,
        "cameraState": {
            "distance": 60,
            "perspective": True,
            "phi": 50,
            "thetaOffset": 45,
            "fovy": 45,
            "near": 0.5,
            "far": 5000,
            "target": [0, 0, 0],
            "targetOffset": [0, 0, 0],
            "targetOrientation": [0, 0, 0, 1],
        },
    }
    return {
        "configById": {PANEL_ID: panel},
        "globalVariables": {},
        "userNodes": {},
        "playbackConfig": {"speed": 1},
        "layout": PANEL_ID,
    }


def layout_path(out: str | Path) -> Path:
    """Where the layout goes beside an exported file or bag folder: ``drive.mcap`` -> ``drive.mcap.foxglove.json``."""
    out = Path(out)
    return out.with_name(f"{out.name}.foxglove.json")
