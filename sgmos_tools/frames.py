"""`--frames A:B` selections of a store's scans (Python slice semantics: A included, B excluded, either empty)."""

from __future__ import annotations

from ..errors import ConfigError


def parse_frames(spec: str | None, n: int) -> range:
    """The scan indices ``spec`` ('A:B', 'A:', ':B', or None for all) selects out of ``n`` scans."""
    if spec is None or spec.strip() in {"", ":"}:
        return range(n)
    parts = spec.split(":")
    if len(parts) != 2:
        raise ConfigError(f"--frames must look like A:B (e.g. 0:100), got {spec!r}")
    try:
        a = int(parts[0]) if parts[0].strip() else 0
        b = int(parts[1]) if parts[1].strip() else n
    except ValueError:
        raise ConfigError(f"--frames must look like A:B with integers, got {spec!r}") from None
    if a < 0 or b < 0:
        raise ConfigError(f"--frames {spec!r}: indices must not be negative")
    if a >= b:
        raise ConfigError(f"--frames {spec!r} selects no scans (A must be smaller than B)")
    if a >= n:
        raise ConfigError(f"--frames {spec!r} starts past the end of the store ({n} scans)")
    return range(a, min(b, n))
