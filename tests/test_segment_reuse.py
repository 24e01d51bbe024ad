"""Network segment reuses each scan's semantic features for the next scans: the labels are the ones of computing
every scan's features again (any batch size, two and three input scans, gaps in the scan list).

The probabilities agree to float32 rounding, not bit for bit: the semantic module then runs on fewer images per
pass, and the CPU convolution kernels block a batch differently by its size (measured: at most 4e-7).
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from training_fixtures import torch_one_thread  # noqa: F401 (autouse fixture)

from sgmos_tools.models.checkpoint import load_checkpoint
from sgmos_tools.models.sgmos import SGMOS
from sgmos_tools.training.demo import demo_checkpoint
from sgmos_tools.training.inference import predict_store
from sgmos_tools.training.simdata import simulated_store


@pytest.fixture(scope="module")
def store(tmp_path_factory: pytest.TempPathFactory):
    return simulated_store(tmp_path_factory.mktemp("reuse") / "s", seed=23, frames=7)


def _run(model, store, batch, reuse, indices=None):
    return list(predict_store(model, store, indices, batch=batch, reuse_features=reuse))


@pytest.mark.parametrize("batch", [1, 3])
def test_reused_features_give_identical_labels(store, batch: int) -> None:
    model, _ = load_checkpoint(demo_checkpoint())
    fresh = _run(model, store, batch, reuse=False)
    reused = _run(model, store, batch, reuse=True)
    assert [p.t for p in reused] == list(range(len(store)))
    assert sum(int((p.mos == 2).sum()) for p in fresh) > 0  # the model does label something moving
    for a, b in zip(fresh, reused, strict=True):
        np.testing.assert_array_equal(a.mos, b.mos)
        np.testing.assert_allclose(a.moving_prob, b.moving_prob, rtol=0, atol=1e-5)


def test_three_scan_model_and_gaps_in_the_scan_list(store) -> None:
    torch.manual_seed(0)
    model = SGMOS(store.sensor, n_scans=3, width=8).eval()
    idx = [0, 1, 2, 4, 5, 6]  # a resumed run: scan 3 already done, its features still needed by 4 and 5
    fresh = _run(model, store, 2, reuse=False, indices=idx)
    reused = _run(model, store, 2, reuse=True, indices=idx)
    for a, b in zip(fresh, reused, strict=True):
        assert a.t == b.t
        np.testing.assert_array_equal(a.mos, b.mos)
        np.testing.assert_allclose(a.moving_prob, b.moving_prob, rtol=0, atol=1e-5)


def test_torch_forms_give_the_compiled_forms_labels_and_leave_the_model_setting(store, monkeypatch) -> None:
    from sgmos_tools.models import asa_compiled

    model, _ = load_checkpoint(demo_checkpoint())
    calls = []
    real = asa_compiled.asa_compiled
    monkeypatch.setattr(asa_compiled, "asa_compiled", lambda *a: calls.append(1) or real(*a))
    compiled = list(predict_store(model, store, [0, 1, 2], batch=1))
    assert len(calls) == 3 and model.compiled_asa is None
    torch_forms = list(predict_store(model, store, [0, 1, 2], batch=1, compiled_vote=False, compiled_asa=False))
    assert len(calls) == 3 and model.compiled_asa is None  # the torch form this call, the model's setting after
    for a, b in zip(compiled, torch_forms, strict=True):
        np.testing.assert_array_equal(a.mos, b.mos)
    model.compiled_asa = False  # a model set to the torch form keeps it through a default call
    list(predict_store(model, store, [0, 1], batch=1))
    assert len(calls) == 3 and model.compiled_asa is False
