"""The package's numba set-up: 512-bit vectors on AVX-512 hosts, user overrides kept, outputs bit-identical."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest
from numba.core import config

from sgmos_tools.native.jit import PREFER_256, wide_vector_features

AVX512 = "+sse4.2,+avx,+avx2,+avx512f,+avx512vl,-amx-tile"
AVX2 = "+sse4.2,+avx,+avx2,-avx512f,-avx512vl"


def test_avx512_hosts_get_wide_vectors_and_others_are_left_alone(monkeypatch):
    monkeypatch.setattr(config, "CPU_NAME", None)
    monkeypatch.setattr(config, "CPU_FEATURES", None)
    monkeypatch.delenv("SGMOS_VECTOR_BITS", raising=False)
    assert wide_vector_features(AVX512) == f"{AVX512},{PREFER_256}"
    assert wide_vector_features(AVX2) is None  # "-avx512f" is not "+avx512f"
    assert wide_vector_features("") is None


def test_user_overrides_and_the_opt_out_win(monkeypatch):
    monkeypatch.setattr(config, "CPU_NAME", None)
    monkeypatch.setattr(config, "CPU_FEATURES", None)
    monkeypatch.setenv("SGMOS_VECTOR_BITS", "256")
    assert wide_vector_features(AVX512) is None
    monkeypatch.delenv("SGMOS_VECTOR_BITS")
    monkeypatch.setattr(config, "CPU_FEATURES", "+avx2")  # NUMBA_CPU_FEATURES set by the user
    assert wide_vector_features(AVX512) is None
    monkeypatch.setattr(config, "CPU_FEATURES", None)
    monkeypatch.setattr(config, "CPU_NAME", "generic")  # NUMBA_CPU_NAME set by the user
    assert wide_vector_features(AVX512) is None


def test_an_unknown_width_is_warned_about_and_ignored(monkeypatch):
    monkeypatch.setattr(config, "CPU_NAME", None)
    monkeypatch.setattr(config, "CPU_FEATURES", None)
    monkeypatch.setenv("SGMOS_VECTOR_BITS", "128")
    with pytest.warns(UserWarning, match="SGMOS_VECTOR_BITS='128' is neither 256 nor 512"):
        assert wide_vector_features(AVX512) == f"{AVX512},{PREFER_256}"
    monkeypatch.setenv("SGMOS_VECTOR_BITS", "512")
    assert wide_vector_features(AVX512) == f"{AVX512},{PREFER_256}"


_PROBE = """
import hashlib, json
import numpy as np
from numba.core.registry import cpu_target
from sgmos_tools.geometry import transform_points
from sgmos_tools.projection import project
from sgmos_tools.sensors import get_sensor

rng = np.random.default_rng(3)
pts = rng.normal(0.0, 20.0, (50_000, 4)).astype(np.float32)
T = np.eye(4)
T[:3, :3] = np.linalg.qr(rng.normal(size=(3, 3)))[0]
T[:3, 3] = [1.5, -2.0, 0.3]
pr = project(pts, get_sensor("hdl64"))
moved = transform_points(T, pts[:, :3].astype(np.float64))
digest = hashlib.sha256(pr.image.tobytes() + pr.row.tobytes() + pr.col.tobytes() + moved.tobytes()).hexdigest()
features = cpu_target.target_context.codegen()._tm_features
print(json.dumps({"digest": digest, "wide": features.endswith("-prefer-256-bit")}))
"""


def _probe(**extra: str) -> dict:
    """Run _PROBE in a fresh interpreter (numba's width is fixed once per process), without the user's CPU
    overrides, plus ``extra``."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_CPU") and k != "SGMOS_VECTOR_BITS"}
    run = subprocess.run([sys.executable, "-c", _PROBE], capture_output=True, text=True, env={**env, **extra},
                         timeout=600, check=True)  # fmt: skip
    return json.loads(run.stdout.strip().splitlines()[-1])


def _host_has_avx512() -> bool:
    from numba.core.codegen import get_host_cpu_features

    return "+avx512f" in get_host_cpu_features().split(",")


@pytest.mark.skipif(not _host_has_avx512(), reason="this CPU has no AVX-512: numba keeps its own vector width")
def test_projection_and_transforms_are_bit_identical_at_both_vector_widths():
    # the fast projection (vectorised angles, floor, guard) and the compiled transform, compiled at 512 bits
    # (the default here) and at LLVM's 256, must give the same bytes: no kernel allows reassociation
    wide = _probe()
    narrow = _probe(SGMOS_VECTOR_BITS="256")
    assert wide["wide"] and not narrow["wide"]
    assert wide["digest"] == narrow["digest"]
