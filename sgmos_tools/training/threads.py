"""How many CPU threads torch uses: one command-line option for every command that runs the network.

On the development machine (2 shared cores, other jobs running) one intra-op thread was faster than torch's
default of one per core: OpenMP threads waiting for each other spin through scheduler slices (docs/network.md,
"threads").
"""

from __future__ import annotations

from ..errors import ConfigError

DEFAULT_THREADS = 1


def set_threads(n: int) -> int:
    """Set torch's intra-op CPU threads (0: torch's own default, one per core); returns the number in use."""
    import torch

    if n < 0:
        raise ConfigError(f"--threads must be 0 (torch's default) or positive, got {n}")
    if n > 0:
        torch.set_num_threads(n)
    return torch.get_num_threads()
