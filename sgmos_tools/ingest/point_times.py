"""Per-point times checked before anything deskews with them: usable seconds from the scan's first firing, or None.

Drivers send times that are constant (left at zero), NaN, negative, in another unit, wrapped at the sweep
boundary, or spanning more than a sweep. Deskewing with such times divides by a zero span inside KISS-ICP (a
SIGABRT in Sophus) or smears the scan, so :func:`sanitize_point_times` either repairs them (shift to the first
firing, nanoseconds in a float field, one wrap in firing order) or gives None: no deskewing for that scan.
"""

from __future__ import annotations

import numpy as np

# The longest sweep a spinning LiDAR takes (5 Hz is 0.2 s) with a margin; longer spans are not one sweep.
MAX_SWEEP_S = 0.25
# Spans shorter than this read as nanoseconds are not a sweep either (a float field holding garbage seconds).
MIN_SWEEP_S = 1e-3
# Steps backwards in firing order smaller than this share of the span are interleaved lasers, not a wrap.
_JITTER = 0.05


def sanitize_point_times(
    times: np.ndarray | None, n_points: int, *, max_span_s: float = MAX_SWEEP_S
) -> tuple[np.ndarray | None, str | None]:
    """(times or None, problem): float64 seconds from the scan's first firing in [0, span], or None to not deskew.

    ``times`` are per-point times in any offset (relative to the stamp, or absolute); ``problem`` is None when
    they were usable as they are, else says what was repaired (times given) or why they were dropped (None).
    """
    if times is None:
        return None, None
    t = np.asarray(times)
    if t.ndim != 1 or t.shape[0] != n_points:
        return None, f"{t.shape[0] if t.ndim else 0} point times for {n_points} points"
    if n_points == 0:
        return None, None
    if t.dtype.kind not in "fiu":
        return None, f"point times of dtype {t.dtype}"
    t = t.astype(np.float64)
    bad = int(np.count_nonzero(~np.isfinite(t)))
    if bad:
        return None, f"{bad} non-finite point times"
    rel = t - t.min()
    span = float(rel.max())
    if span <= 0.0:
        return None, "constant point times"
    problem = None
    if n_points > 2:
        steps = np.diff(rel)
        back = np.flatnonzero(steps < -0.5 * span)
        if back.size == 1 and steps.min(initial=0.0, where=np.arange(steps.size) != back[0]) >= -_JITTER * span:
            # firing order restarts once: the points after the restart were fired one sweep later
            forward = steps[steps > 0]
            period = float(-steps[back[0]] + (np.median(forward) if forward.size else 0.0))
            rel[back[0] + 1 :] += period
            rel -= rel.min()
            span = float(rel.max())
            problem = "point times wrapped at the sweep boundary (unwrapped)"
    if span > max_span_s:
        if MIN_SWEEP_S <= span * 1e-9 <= max_span_s:
            return rel * 1e-9, "nanosecond point times in a float field (read as nanoseconds)"
        return None, f"point times span {span:.4g} s, longer than a sweep ({max_span_s:g} s)"
    return rel, problem


def deskew_fractions(times: np.ndarray | None) -> np.ndarray:
    """Sanitised times scaled to [0, 1] for KISS-ICP; an empty array (no deskewing) when there is no span."""
    if times is None or times.size < 2:
        return np.zeros(0, dtype=np.float64)
    t = np.asarray(times, dtype=np.float64)
    lo, hi = float(t.min()), float(t.max())
    if not (np.isfinite(lo) and np.isfinite(hi)) or hi <= lo:
        return np.zeros(0, dtype=np.float64)
    return np.ascontiguousarray((t - lo) / (hi - lo))
