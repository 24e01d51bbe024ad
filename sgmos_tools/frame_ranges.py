"""`--frames A:B` selections of a sequence's scans (Python slice semantics: A included, B excluded, either empty)."""

from __future__ import annotations

from .errors import ConfigError


def parse_slice(spec: str | None) -> slice | None:
    """'A:B', 'A:', ':B' -> slice; None, '' or ':' -> None (all scans). Negative or reversed bounds are refused."""
    if spec is None or spec.strip() in {"", ":"}:
        return None
    parts = spec.split(":")
    if len(parts) != 2:
        raise ConfigError(f"--frames must look like A:B (e.g. 0:100), got {spec!r}")
    try:
        a = int(parts[0]) if parts[0].strip() else None
        b = int(parts[1]) if parts[1].strip() else None
    except ValueError:
        raise ConfigError(f"--frames must look like A:B with integers, got {spec!r}") from None
    if (a is not None and a < 0) or (b is not None and b < 0):
        raise ConfigError(f"--frames {spec!r}: indices must not be negative")
    if a is not None and b is not None and a >= b:
        raise ConfigError(f"--frames {spec!r} selects no scans (A must be smaller than B)")
    return slice(a, b)


def select_frames(spec: str | None, n: int) -> range:
    """The scan indices ``spec`` selects out of ``n`` scans."""
    s = parse_slice(spec)
    if s is None:
        return range(n)
    a = s.start or 0
    if a >= n:
        raise ConfigError(f"--frames {spec!r} starts past the end of the sequence ({n} scans)")
    return range(a, n if s.stop is None else min(s.stop, n))
