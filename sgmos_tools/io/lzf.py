"""LZF decompression (liblzf's format), which PCD ``DATA binary_compressed`` uses; compiled, since maps are large.

A stream is a series of runs: a control byte below 32 copies the next ``ctrl + 1`` bytes as they are; any other
is a back reference of ``(ctrl >> 5) + 2`` bytes (7 in the top bits: one more length byte follows) starting
``((ctrl & 31) << 8) + next byte + 1`` bytes back in the output, which may overlap what it writes.
"""

from __future__ import annotations

import numpy as np

from ..native.jit import numba


@numba.njit(cache=True, nogil=True)
def _decompress(src: np.ndarray, out: np.ndarray) -> int:  # pragma: no cover - compiled
    """Bytes written to ``out``, or -1 when ``src`` is not an LZF stream that fills ``out`` exactly."""
    ip, op, n_in, n_out = 0, 0, src.shape[0], out.shape[0]
    while ip < n_in:
        ctrl = int(src[ip])
        ip += 1
        if ctrl < 32:
            run = ctrl + 1
            if op + run > n_out or ip + run > n_in:
                return -1
            out[op : op + run] = src[ip : ip + run]
            ip += run
            op += run
        else:
            length = ctrl >> 5
            ref = op - ((ctrl & 31) << 8) - 1
            if ip >= n_in:
                return -1
            if length == 7:
                length += int(src[ip])
                ip += 1
                if ip >= n_in:
                    return -1
            ref -= int(src[ip])
            ip += 1
            length += 2
            if op + length > n_out or ref < 0:
                return -1
            for k in range(length):  # byte by byte: the source may overlap what is written
                out[op + k] = out[ref + k]
            op += length
    return op


def lzf_decompress(data: bytes | np.ndarray, size: int) -> np.ndarray:
    """The ``size`` bytes (uint8) an LZF stream unpacks to; ValueError when it is corrupt or of another size."""
    src = np.frombuffer(data, dtype=np.uint8) if isinstance(data, bytes | bytearray | memoryview) else data
    out = np.empty(size, dtype=np.uint8)
    if size == 0 and src.size == 0:
        return out
    got = _decompress(np.ascontiguousarray(src, dtype=np.uint8), out)
    if got != size:
        raise ValueError("corrupt LZF data" if got < 0 else f"LZF data unpacks to {got} bytes, not {size}")
    return out
