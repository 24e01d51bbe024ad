"""Network variants as configuration: which module does semantics, which does MOS, and what the MOS module sees.

Every row of the paper's tables (and LMNet) is a ``Variant``: a list of MOS inputs, a number of scans, a number of
LMNet residual images, a module choice per stage. ``SGMOS`` builds any of them; checkpoints record the variant.

MOS inputs (in the order given; channels with 20 semantic classes):
  r0        the current range image, normalised (5)
  residual  LMNet residual images |r0 - r_k->0| / r0 for k = 1..residuals (1 each)
  sresidual signed residual images (r_k->0 - r0) / r0 clipped to [-1, 1], k = 1..residuals (1 each): positive where
            the current point lies in space scan k saw through, which motion makes and a parked car cannot
  free      free-space images, k = 1..residuals (1 each): each current point moved into scan k's frame and looked up
            in scan k's image, (r_k - |x_k|) / |x_k| clipped to [-1, 1]; the geometric method's free-space test
            along scan k's own rays, so a surface scan k could not see reads as hidden, not moved
  f0        semantic features of the current scan (20)
  fk        F_k->0: features of each previous scan moved by ASA, k = 1..scans-1 (20 each)
  fk-raw    F_k without ASA (concatenated as they are), k = 1..scans-1 (20 each)
  f0-f1     the feature residual F0 - F1->0 (20)
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from ..errors import ConfigError

INPUTS = ("r0", "residual", "sresidual", "free", "f0", "fk", "fk-raw", "f0-f1")
RESIDUAL_INPUTS = frozenset({"residual", "sresidual", "free"})  # those that take --residuals N images
FEATURE_INPUTS = frozenset({"f0", "fk", "fk-raw", "f0-f1"})
ARCHS = ("salsanext", "rangenet")


@dataclass(frozen=True)
class Variant:
    """One network composition; ``name`` is the variant it was built from ("custom" for a free composition)."""

    name: str
    inputs: tuple[str, ...]
    scans: int = 2
    residuals: int = 0
    semantic: str | None = "salsanext"
    mos: str | None = "salsanext"
    semantics_at_end: bool = False
    description: str = ""

    def check(self) -> Variant:
        """Raise ConfigError unless the parts fit together; returns self."""
        bad = [i for i in self.inputs if i not in INPUTS]
        if bad:
            raise ConfigError(f"unknown MOS input {bad[0]!r} (choose from {', '.join(INPUTS)})")
        if len(set(self.inputs)) != len(self.inputs):
            raise ConfigError(f"MOS inputs repeat: {'+'.join(self.inputs)}")
        for arch in (self.semantic, self.mos):
            if arch is not None and arch not in ARCHS:
                raise ConfigError(f"unknown module {arch!r} (choose from {', '.join(ARCHS)})")
        if self.mos is None and (self.inputs or self.semantic is None):
            raise ConfigError("a variant without a MOS module is the semantic module alone (no inputs)")
        if self.mos is not None and not self.inputs:
            raise ConfigError("the MOS module needs at least one input")
        if self.needs_semantic and self.semantic is None:
            raise ConfigError(f"inputs {'+'.join(self.inputs)} need a semantic module")
        if not 1 <= self.scans <= 16:
            raise ConfigError(f"--scans must be 1..16, got {self.scans}")
        if {"fk", "fk-raw", "f0-f1"} & set(self.inputs) and self.scans < 2:
            raise ConfigError("previous-scan features (fk, fk-raw, f0-f1) need --scans 2 or more")
        if bool(RESIDUAL_INPUTS & set(self.inputs)) != (self.residuals > 0):
            raise ConfigError("the residual inputs (residual, sresidual, free) and --residuals N (N >= 1) go together")
        if self.residuals > 15:
            raise ConfigError(f"--residuals must be 1..15, got {self.residuals}")
        return self

    @property
    def needs_semantic(self) -> bool:
        return bool(FEATURE_INPUTS & set(self.inputs)) or self.semantics_at_end or self.mos is None

    @property
    def feature_scans(self) -> int:
        """Scans the semantic module runs on (current included)."""
        if {"fk", "fk-raw"} & set(self.inputs):
            return self.scans
        if "f0-f1" in self.inputs:
            return 2
        return 1 if self.needs_semantic else 0

    @property
    def loaded_scans(self) -> int:
        """Scans per sample the data loader gives the network (current plus previous ones)."""
        return max(1, self.feature_scans, 1 + self.residuals)

    def mos_channels(self, n_semantic: int = 20) -> int:
        """Input channels of the MOS module (0 without one)."""
        per = {"r0": 5, "f0": n_semantic, "f0-f1": n_semantic} | dict.fromkeys(RESIDUAL_INPUTS, self.residuals)
        prev = n_semantic * (self.scans - 1)
        return sum(per.get(i, prev) for i in self.inputs)

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["inputs"] = list(self.inputs)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Variant:
        fields = {f.name for f in dataclasses.fields(cls)}
        unknown = set(d) - fields
        if unknown:
            raise ConfigError(f"unknown variant fields: {', '.join(sorted(unknown))}")
        return cls(**{**d, "inputs": tuple(d.get("inputs", ()))}).check()


def _v(name: str, inputs: str, description: str, **kw: Any) -> Variant:
    return Variant(name, tuple(inputs.split("+")) if inputs else (), description=description, **kw)


SGMOS_DEFAULT = "sgmos"

# Named variants: the paper's rows and LMNet. Names: the row, lower case, words and signs as '-'.
VARIANTS: dict[str, Variant] = {
    v.name: v
    for v in (
        _v("rxyzi", "r0", "RXYZI: SalsaNext retrained for MOS, no semantic module", semantic=None),
        _v("features-current", "f0", "Features(current): F0 only"),
        _v("rxyzi-features-current", "r0+f0", "RXYZI + Features(current): R0, F0"),
        _v(
            "rxyzi-range-residual",
            "r0+residual",
            "RXYZI + Range Residual (= LMNet N=1), no semantic module",
            residuals=1,
            semantic=None,
        ),
        _v(SGMOS_DEFAULT, "r0+f0+fk", "RXYZI + Features: SG-MOS, R0, F0, F1->0 (ASA)"),
        _v(
            "rxyzi-range-residual-features",
            "r0+residual+f0+fk",
            "RXYZI + Range Residual + Features: R0, residual, F0, F1->0",
            residuals=1,
        ),
        _v("features", "f0+fk", "Features: F0, F1->0"),
        _v("rxyzi-feature-residuals", "r0+f0-f1", "RXYZI + Feature Residuals: R0, F0 - F1->0"),
        _v("rxyzi-features-concat", "r0+f0+fk-raw", "RXYZI + Features(concat): R0, F0, F1 without ASA"),
        *(
            _v(f"scans-{n}", "r0+f0+fk", f"SG-MOS with {n} scans: R0, F0, F1->0 .. F{n - 1}->0", scans=n)
            for n in range(3, 9)
        ),
        _v(
            "mos-rxyzi-range-residual-semantics",
            "r0+residual",
            "MOS(RXYZI + Range Residual) + Semantics: moving only where the semantic class is movable",
            residuals=1,
            semantics_at_end=True,
        ),
        _v(
            "ss-rangenet-mos-rangenet",
            "r0+f0+fk",
            "SS(RangeNet++) + MOS(RangeNet++)",
            semantic="rangenet",
            mos="rangenet",
        ),
        _v("ss-rangenet-mos-salsanext", "r0+f0+fk", "SS(RangeNet++) + MOS(SalsaNext)", semantic="rangenet"),
        _v("ss-salsanext-mos-rangenet", "r0+f0+fk", "SS(SalsaNext) + MOS(RangeNet++)", mos="rangenet"),
        _v(
            "salsanext-movable", "", "SalsaNext(movable classes): the semantic module alone, movable = moving", mos=None
        ),
        _v(
            "lmnet",
            "r0+residual",
            "LMNet: SalsaNext on R0 and N residual images (--residuals N, default 1)",
            residuals=1,
            semantic=None,
        ),
    )
}

# The paper's rows: (variant, overrides, row label, parameters of the whole network, validation moving IoU %).
PAPER_ROWS: tuple[tuple[str, dict[str, Any], str, int, float], ...] = (
    ("rxyzi", {}, "RXYZI", 6_711_011, 26.9),
    ("features-current", {}, "Features(current)", 13_423_063, 45.2),
    ("rxyzi-features-current", {}, "RXYZI + Features(current)", 13_423_223, 51.8),
    ("rxyzi-range-residual", {}, "RXYZI + Range Residual", 6_711_043, 38.6),
    ("sgmos", {}, "RXYZI + Features (SG-MOS)", 13_423_863, 60.5),
    ("rxyzi-range-residual-features", {}, "RXYZI + Range Residual + Features", 13_423_895, 58.9),
    ("features", {}, "Features", 13_423_703, 56.1),
    ("rxyzi-feature-residuals", {}, "RXYZI + Feature Residuals", 13_423_223, 39.1),
    ("rxyzi-features-concat", {}, "RXYZI + Features(concat)", 13_423_863, 48.7),
    ("scans-3", {}, "scans 3", 13_424_503, 59.3),
    ("scans-4", {}, "scans 4", 13_425_143, 57.0),
    ("scans-5", {}, "scans 5", 13_425_783, 59.0),
    ("scans-6", {}, "scans 6", 13_426_423, 54.4),
    ("scans-7", {}, "scans 7", 13_427_063, 60.0),
    ("scans-8", {}, "scans 8", 13_427_703, 58.3),
    ("mos-rxyzi-range-residual-semantics", {}, "MOS(RXYZI + Range Residual) + Semantics", 13_422_615, 41.4),
    ("ss-rangenet-mos-rangenet", {}, "SS(RangeNet++) + MOS(RangeNet++)", 100_761_335, 29.5),
    ("ss-rangenet-mos-salsanext", {}, "SS(RangeNet++) + MOS(SalsaNext)", 57_089_655, 48.4),
    ("ss-salsanext-mos-rangenet", {}, "SS(SalsaNext) + MOS(RangeNet++)", 57_095_543, 35.7),
    ("salsanext-movable", {}, "SalsaNext(movable classes) (test)", 6_711_572, 4.4),
)


def get_variant(
    name: str = SGMOS_DEFAULT,
    *,
    scans: int | None = None,
    residuals: int | None = None,
    semantic: str | None = None,
    mos: str | None = None,
) -> Variant:
    """A named variant, or a free composition given as inputs joined by '+' (e.g. ``r0+residual+fk``), with
    optional overrides of the number of scans, residual images and the module of either stage."""
    key = name.strip().lower()
    if key in VARIANTS:
        base = VARIANTS[key]
    elif "+" in key or key in INPUTS:
        base = Variant("custom", tuple(key.split("+")), description="free composition")
    else:
        raise ConfigError(f"unknown variant {name!r}; `sgmos-tools variants` lists them (or give inputs like r0+f0+fk)")
    changes: dict[str, Any] = {}
    if base.name == "custom" and RESIDUAL_INPUTS & set(base.inputs) and residuals is None:
        changes["residuals"] = 1
    if scans is not None:
        changes["scans"] = scans
    if residuals is not None:
        changes["residuals"] = residuals
        if residuals > 0 and not RESIDUAL_INPUTS & set(base.inputs) and base.name == "custom":
            raise ConfigError("--residuals needs a residual input (e.g. r0+residual, r0+sresidual or r0+free)")
    if semantic is not None:
        changes["semantic"] = None if semantic == "none" else semantic
    if mos is not None:
        changes["mos"] = mos
    return dataclasses.replace(base, **changes).check()


__all__ = ["INPUTS", "PAPER_ROWS", "SGMOS_DEFAULT", "VARIANTS", "Variant", "get_variant"]
