"""Shared by the network tests: run torch on one thread.

These tests use tiny tensors; on the shared 2-core runners torch's worker threads only wait for each other
(a width-4 forward pass took 3 s on 2 busy threads and 0.04 s on one).
"""

from __future__ import annotations

from collections.abc import Iterator

import pytest
import torch


@pytest.fixture(autouse=True)
def one_torch_thread() -> Iterator[None]:
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)
