"""Which points of one scan a static map drops as moving: the labels' moving points, less the ones on classes that
cannot move (--movable-only), plus the static-labelled points near them (--dilate); and the classes the removed
cloud is coloured by. Takes the raw label arrays, so any label source (store/scan_labels.py) serves."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..store.scan_labels import has_semantics, movable_mask, moving_mask
from .neighbours import RadiusIndex


class MovingPoints(NamedTuple):
    """One scan's moving points (N,) bool, the semantic class of each point (uint16, for --dynamic-out; else None),
    the moving-labelled points kept for their class, the static-labelled ones dropped by dilation, whether
    --movable-only found no semantic classes to judge by (then every moving point is dropped), and the moving
    points before dilation (N,) bool (what --dilate-world measures from)."""

    moving: np.ndarray
    classes: np.ndarray | None
    spared: int
    dilated: int
    no_semantics: bool
    labelled: np.ndarray


def select_moving(
    raw: np.ndarray,
    valid: np.ndarray,
    xyz: np.ndarray,
    *,
    semantics: np.ndarray | None = None,
    classes: bool = False,
    movable_only: bool = False,
    dilate: float = 0.0,
) -> MovingPoints:
    """The moving points among the ``valid`` ones of a scan with raw labels ``raw`` and points ``xyz`` (N, 3).

    ``semantics``: raw labels that name the classes (a --semantics source) when ``raw`` does not; without them
    ``raw``'s own classes are used, when it has any. ``classes``: also return each point's class. ``movable_only``:
    spare moving-labelled points on classes that cannot move. ``dilate`` R > 0: also drop the valid static-labelled
    points within R m of a moving one.
    """
    moving = moving_mask(raw) & valid
    cls = None
    if classes:
        sem = semantics if semantics is not None else raw
        cls = (sem & 0xFFFF).astype(np.uint16)
    spared = dilated = 0
    no_semantics = False
    if movable_only:
        sem_or_none = semantics if semantics is not None else raw if has_semantics(raw) else None
        if sem_or_none is None:
            no_semantics = True
        else:
            spare = moving & ~movable_mask(sem_or_none)
            spared = int(spare.sum())
            moving &= ~spare
    labelled = moving.copy()
    if dilate > 0 and moving.any():
        cand = valid & ~moving
        near = RadiusIndex(xyz[moving], dilate).within(xyz[cand])
        dilated = int(near.sum())
        moving[np.flatnonzero(cand)[near]] = True
    return MovingPoints(moving, cls, spared, dilated, no_semantics, labelled)
