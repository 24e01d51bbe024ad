"""Parameters of the model-free moving-point detector (map-cleaning.md section 6), validated once."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from ..errors import ConfigError

# The uniform image width the geometric method reads a beam table's scans in (`run` preprocesses so): every
# setting was tuned at 512 columns, where each pixel bins several firings; at a table's own 1024-2080 columns a
# fifth of the pixels stay empty and withhold votes (HDL-64E table, 80 scans: 95.0 % moving IoU at 512 against
# 82.6 % at 2080).
GEOMETRIC_COLUMNS = 512


@dataclass(frozen=True)
class GeometricParams:
    """Thresholds of the visibility test; distances in metres, angles in degrees.

    A point is FREE in a query scan when every range of a (2*window_rows+1) x (2*window_cols+1) window around its
    pixel there is valid and beyond ``r + tau``; HIT when one of them lies within ``tau``;
    ``tau = tau0 + tau_rel * r + r * beam_scale * beam_spacing * tan(incidence)``.
    """

    near: int = 10  # every scan within +-near
    far: int = 50  # plus every far_step-th scan up to +-far (slow and stopped objects)
    far_step: int = 5
    window_rows: int = 1  # half window (pose noise, beam spacing)
    window_cols: int = 1
    dense_columns: float = 1.5  # a scan with this many points per pixel or more tests with no column window (0: off)
    dense_wide_from: float = 50.0  # ... except one column either side from this query range on (metres; 0: never)
    tau0: float = 0.2  # sensor noise band (DUFOMap d_s)
    tau_rel: float = 0.01  # share of range (pose noise grows with range)
    beam_scale: float = 1.0  # multiplies the angular pixel size in the incidence term
    max_incidence: float = 89.0  # no FREE evidence at more grazing incidence (80 hid the roofs of passing cars)
    default_incidence: float = 60.0  # where no normal could be estimated
    ego_range: float = 2.5  # points and query returns nearer than this carry no evidence
    max_view_change: float = 10.0  # a view turned further than this from the target's ...
    lateral_margin: float = 0.2  # ... counts a return within tau this far aside as HIT (poles seen from the side)
    min_free: int = 2  # vote: n_free >= min_free and n_free >= free_ratio * (n_free + n_hit)
    free_ratio: float = 0.5
    vote_from: tuple[int, ...] = (1, 5)  # also vote over only the scans at least this far apart (slow movers)
    refine_poses: bool = True  # point-to-plane ICP of every pair of scans before the test (odometry error)
    firing_poses: bool = False  # read a deskewed query as fired: its skewed image, each column from its own pose
    refine_points: int = 3000  # target points used for it
    grow: bool = True  # region growing from moving seeds over connected pixels of similar range
    grow_tau0: float = 0.15
    grow_rel: float = 0.02
    grow_steps: int = 20  # at most this many pixels away from a seed (0: unbounded)
    grow_max_hits: int = 10  # never grow into pixels this many scans (at most half of them) saw occupied and none
    # saw through (0: no limit)
    ground_normal_z: float = 0.9  # pixels with |normal z| above this (level surfaces) are not grown into
    grow_radius: float = 0.5  # then grow in 3-D: points this near a moving point join (metres; 0: off) ...
    grow_radius_steps: int = 3  # ... repeated from the newly joined points this many times, blocked by level
    static_from: int = 5  # points and by those grow_max_hits scans at least this far apart (the widest vote_from
    # band not beyond it) saw occupied and none saw through (a moving object's side answers HIT from near scans)

    def __post_init__(self) -> None:
        ints = ("near", "far", "far_step", "window_rows", "window_cols", "min_free", "grow_steps", "grow_max_hits",
                "refine_points", "grow_radius_steps")  # fmt: skip
        for name in ints:
            if getattr(self, name) < 0:
                raise ConfigError(f"geometric parameter {name} must be >= 0, got {getattr(self, name)}")
        if self.far_step < 1:
            raise ConfigError("geometric parameter far_step must be >= 1")
        if self.near < 1 and self.far < self.far_step:
            raise ConfigError("geometric parameters near/far select no neighbouring scans")
        if not 0.0 < self.max_view_change <= 180.0:
            raise ConfigError("geometric parameter max_view_change must lie in (0, 180] degrees")
        if not 0.0 < self.max_incidence < 90.0 or not 0.0 <= self.default_incidence < 90.0:
            raise ConfigError("geometric incidence angles must lie in [0, 90) degrees")
        object.__setattr__(self, "vote_from", tuple(int(m) for m in self.vote_from))
        if not self.vote_from or min(self.vote_from) < 1:
            raise ConfigError("geometric parameter vote_from needs offsets >= 1")
        if self.static_from < 1:
            raise ConfigError("geometric parameter static_from must be >= 1")
        if not 0.0 <= self.free_ratio <= 1.0:
            raise ConfigError("geometric parameter free_ratio must lie in [0, 1]")
        for name in ("tau0", "tau_rel", "beam_scale", "ego_range", "grow_tau0", "grow_rel", "lateral_margin",
                     "grow_radius", "dense_columns", "dense_wide_from"):  # fmt: skip
            if getattr(self, name) < 0:
                raise ConfigError(f"geometric parameter {name} must be >= 0")

    @classmethod
    def from_kwargs(cls, **kwargs: Any) -> GeometricParams:
        """Build from keyword overrides, naming any unknown key (a typo must not be ignored silently)."""
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(kwargs) - known)
        if unknown:
            raise ConfigError(
                f"unknown geometric parameter(s): {', '.join(unknown)}; known: {', '.join(sorted(known))}"
            )
        try:
            return cls(**kwargs)
        except TypeError as e:
            raise ConfigError(f"bad geometric parameters: {e}") from None

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def neighbour_offsets(p: GeometricParams) -> list[int]:
    """Signed scan offsets to test against: all within +-near, then every far_step-th up to +-far."""
    offs = set(range(1, p.near + 1))
    offs |= set(range(p.far_step, p.far + 1, p.far_step))
    pos = sorted(offs)
    return [-k for k in reversed(pos)] + pos


def neighbours(t: int, n: int, p: GeometricParams) -> list[int]:
    """Scan indices (past and future, inside the sequence) used as evidence for scan ``t`` of ``n``."""
    return [t + k for k in neighbour_offsets(p) if 0 <= t + k < n]


def parse_overrides(items: list[str] | None) -> dict[str, Any]:
    """'key=value' strings (command line) -> typed overrides of GeometricParams; unknown keys and bad values raise
    ConfigError. Tuples take comma-separated integers (vote_from=1,5); booleans true/false."""
    fields = {f.name: f for f in dataclasses.fields(GeometricParams)}
    out: dict[str, Any] = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        key = key.strip().replace("-", "_")
        if not sep or not key:
            raise ConfigError(f"geometric parameter {item!r} must look like key=value")
        if key not in fields:
            raise ConfigError(f"unknown geometric parameter {key!r}; known: {', '.join(sorted(fields))}")
        default = getattr(GeometricParams, key)
        try:
            if isinstance(default, bool):
                if value.lower() not in {"true", "false", "1", "0", "yes", "no"}:
                    raise ValueError(value)
                out[key] = value.lower() in {"true", "1", "yes"}
            elif isinstance(default, int):
                out[key] = int(value)
            elif isinstance(default, float):
                out[key] = float(value)
            else:
                out[key] = tuple(int(v) for v in value.split(",") if v.strip())
        except ValueError:
            raise ConfigError(f"geometric parameter {key}: cannot read {value!r}") from None
    return out
