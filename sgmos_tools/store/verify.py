"""What a store promises and what is wrong with it (`sgmos-tools verify`, `info --verify`).

:func:`verify_store` reads every file the manifest promises (range, index, pixels, points or the referenced
KITTI .bin files, raw points, point times, labels, poses, times, residuals, and every predictions folder),
checks each against its shape, dtype and point count from the manifest and against the size and digest recorded
when it was written (files.py), and returns one :class:`Damage` per damaged or missing file with the command that
rebuilds it. A store written before digests were recorded is checked by shapes, dtypes and sizes alone, and the
report says so.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from ..errors import StoreDamagedError, StoreError
from ..sensors.model import Sensor
from .files import DIGEST_FILE, Expect, Record, preprocess_command, read_checked, read_digests, scan_expect, scan_file
from .manifest import MANIFEST, manifest_problems, read_manifest
from .predictions import META, segment_command
from .residuals import RESIDUALS_DIR


@dataclass
class Damage:
    """One damaged or missing file: where, what is wrong, and the command that writes it again."""

    path: str
    problem: str
    rebuild: str

    def line(self) -> str:
        return f"{self.path}: {self.problem}; rebuild: {self.rebuild}"


@dataclass
class Report:
    """What :func:`verify_store` found: files checked, damage, and whether digests were recorded."""

    root: str
    files: int = 0
    damage: list[Damage] = field(default_factory=list)
    digests: bool = True
    notes: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.damage

    def as_dict(self) -> dict[str, Any]:
        return {
            "store": self.root,
            "ok": self.ok,
            "files_checked": self.files,
            "digests_recorded": self.digests,
            "damage": [asdict(d) for d in self.damage],
            "notes": self.notes,
        }


class _Checker:
    """Checks files one by one into a report."""

    def __init__(self, root: Path, report: Report, records: dict[str, Record]) -> None:
        self.root = root
        self.report = report
        self.records = records

    def file(self, path: Path, expect: Expect, rebuild: str, *, record: Record | None = None, rel: str = "") -> None:
        """Check one file (its record: ``record``, else the store's record of ``rel``)."""
        self.report.files += 1
        rec = record if record is not None else self.records.get(rel) if rel else None
        why: str | None = None
        try:
            data = read_checked(path, expect, rec, rebuild)
        except StoreDamagedError as e:
            why = e.problem
        else:
            if expect.dtype is None and expect.count is not None:
                lines = sum(1 for ln in data.splitlines() if ln.strip() and not ln.startswith(b"#"))
                if lines != expect.count:
                    why = f"has {lines} lines, expected {expect.count}"
        if why is not None:
            self.report.damage.append(Damage(str(path), why, rebuild))


def verify_store(root: str | Path) -> Report:
    """Check every file of the store at ``root`` (see the module docstring); never raises for damage."""
    root = Path(root)
    report = Report(str(root))
    force = preprocess_command(root, None, extra=" --force")
    if not root.is_dir():
        report.damage.append(Damage(str(root), "not found (or not a folder)", "`sgmos-tools preprocess SOURCE --out`"))
        return report
    try:
        m = read_manifest(root)
    except StoreError as e:
        report.damage.append(Damage(str(root / MANIFEST), e.problem, force))
        return report
    force = preprocess_command(root, m, extra=" --force")
    bad = manifest_problems(m)
    if bad:
        report.damage.extend(Damage(str(root / MANIFEST), b, force) for b in bad)
        return report
    rebuild = preprocess_command(root, m)
    report.files += 1
    if not m.get("complete"):
        report.damage.append(Damage(str(root / MANIFEST), "store is incomplete (an interrupted preprocess)", rebuild))
        return report
    got = read_digests(root)
    records: dict[str, Record] = {}
    if got is None:
        report.digests = False
        if isinstance(m.get("digests"), dict):
            report.damage.append(Damage(str(root / DIGEST_FILE), "missing (the digests of every file)", rebuild))
        else:
            report.notes.append("digests were not recorded (a store written before they were): checked shapes, "
                                "dtypes and sizes only")  # fmt: skip
    else:
        records, unreadable = got
        if unreadable:
            report.damage.append(Damage(str(root / DIGEST_FILE), f"has {unreadable} unreadable line(s)", rebuild))
    check = _Checker(root, report, records)
    sensor = Sensor.from_dict(m["sensor"])
    H, W = sensor.H, sensor.W
    scans = m["scans"]
    ref = m.get("points_ref")
    for s in scans:
        name, n = s["name"], int(s["points"])
        for kind in ("range", "index", "pixels", "points", "raw_points", "point_times", "labels"):
            rel = scan_file(kind, name)
            path = root / rel
            present = path.exists() or rel in records
            if kind == "points" and ref and not present:
                src = Path(ref) / f"{name}.bin"
                check.file(src, scan_expect(kind, H, W, n), "restore it from the dataset (the store references it)")
                continue
            optional = kind in ("raw_points", "point_times") or (kind == "labels" and not m.get("has_labels"))
            if kind == "point_times" and not m.get("has_point_times"):
                continue
            if optional and not present:
                continue
            check.file(path, scan_expect(kind, H, W, n), rebuild, rel=rel)
    N = len(scans)
    check.file(root / "poses.npy", Expect("<f8", (N, 4, 4)), rebuild, rel="poses.npy")
    check.file(root / "times.npy", Expect("<f8", (N,)), rebuild, rel="times.npy")
    check.file(root / "poses.txt", Expect(None, count=N), rebuild, rel="poses.txt")
    check.file(root / "poses.tum", Expect(None, count=N), rebuild, rel="poses.tum")
    res = m.get("residuals")
    if isinstance(res, dict) and res.get("complete") and isinstance(res.get("n"), int):
        again = preprocess_command(root, m, extra=f" --residuals {res['n']}")
        for s in scans:
            rel = f"{RESIDUALS_DIR}/{s['name']}.npy"
            check.file(root / rel, Expect("<f4", (res["n"], H, W)), again, rel=rel)
    for folder in sorted(p for p in root.iterdir() if p.is_dir() and (p / META).exists()):
        _verify_predictions(folder, scans, report)
    return report


def _verify_predictions(out: Path, scans: list[dict[str, Any]], report: Report) -> None:
    """Check a predictions folder of the store: its meta.json, one label file a scan, the probabilities."""
    from .predictions import read_meta

    meta = read_meta(out)
    rebuild = segment_command(out, meta)
    report.files += 1
    if meta is None:
        report.damage.append(Damage(str(out / META), "unreadable (not a JSON object)", rebuild))
        return
    got = read_digests(out)
    records = got[0] if got else {}
    if got and got[1]:
        report.damage.append(Damage(str(out / DIGEST_FILE), f"has {got[1]} unreadable line(s)", rebuild))
    check = _Checker(out, report, records)
    missing = []
    for s in scans:
        name, n = s["name"], int(s["points"])
        label = out / f"{name}.label"
        if not label.exists() and f"{name}.label" not in records:
            missing.append(name)
            continue
        check.file(label, Expect("<u4", count=n, npy=False, what="labels"), rebuild, rel=label.name)
        prob = out / f"{name}.prob.npy"
        if prob.exists() or prob.name in records or meta.get("save_prob"):
            check.file(prob, Expect("<f2", (n,)), rebuild, rel=prob.name)
    if missing:
        report.damage.append(
            Damage(
                str(out / f"{missing[0]}.label"),
                f"missing ({len(missing)} of {len(scans)} scans have no prediction: an unfinished segment)",
                rebuild,
            )
        )
