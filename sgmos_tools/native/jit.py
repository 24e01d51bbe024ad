"""numba as this package compiles with it: every module with a kernel imports numba from here.

On a CPU with AVX-512, LLVM's tuning for it keeps loops at 256-bit vectors (older chips slowed their clock for
512-bit ones). The package's element-wise kernels are bound by arithmetic, not by that clock: the visibility test
runs about 20 % faster at 512 bits. Each element still goes through the same IEEE operations, because no kernel
allows fast-math reassociation, so every output is bit-identical.

A user's own ``NUMBA_CPU_NAME`` or ``NUMBA_CPU_FEATURES`` wins. ``SGMOS_VECTOR_BITS=256`` keeps LLVM's choice;
512 is the default, and any other value is warned about and ignored.
The setting only acts before numba's CPU code generator starts, so code numba built earlier in the process keeps
its own width.
"""

from __future__ import annotations

import os
import warnings

import numba
from numba.core import config

__all__ = ["numba", "wide_vector_features"]

PREFER_256 = "-prefer-256-bit"


def wide_vector_features(host_features: str) -> str | None:
    """The feature string that lets LLVM use 512-bit vectors on this host, or None to leave numba as it is.

    Returns None without AVX-512, with a user's CPU override, or with ``SGMOS_VECTOR_BITS=256``.
    ``host_features``: numba's comma-separated ``+name`` / ``-name`` list for this CPU.
    """
    # numba.core.config sets its options through globals() at import, so its stubs do not know them
    if config.CPU_NAME is not None or config.CPU_FEATURES is not None:  # type: ignore[attr-defined]
        return None
    bits = os.environ.get("SGMOS_VECTOR_BITS", "").strip()
    if bits == "256":
        return None
    if bits not in ("", "512"):
        warnings.warn(f"SGMOS_VECTOR_BITS={bits!r} is neither 256 nor 512: ignored", stacklevel=2)
    if "+avx512f" not in host_features.split(","):
        return None
    return f"{host_features},{PREFER_256}"


def _configure() -> None:
    from numba.core.codegen import get_host_cpu_features

    features = wide_vector_features(get_host_cpu_features())
    if features is not None:
        config.CPU_FEATURES = features  # type: ignore[attr-defined]  # set through globals() (see above)


_configure()
