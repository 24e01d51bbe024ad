"""ASA's compiled CPU form: judged by the brute-force reference of test_asa.py on real scans, equal to the torch
form (features, mask, gradient) in both projection modes, on collisions, garbage pixels and empty scans."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from asa_fixtures import batch_inputs, kitti_images, reference_targets
from network_fixtures import one_torch_thread  # noqa: F401 (autouse)

from sgmos_tools import get_sensor, project
from sgmos_tools.geometry import relative_pose
from sgmos_tools.io.kitti import read_bin
from sgmos_tools.models.asa import asa
from sgmos_tools.models.asa_compiled import asa_sources
from sgmos_tools.sensors import Sensor

SMALL = get_sensor("hdl64-512")


@pytest.fixture(scope="module")
def kitti_pair(kitti_seq):
    """Range images of frames 0-2 at 64 x 512 and the ground-truth poses."""
    return kitti_images(kitti_seq, SMALL)


def _inverse(targets: np.ndarray) -> np.ndarray:
    """source_of[target] from target[source] (targets unique), -1 where no source lands."""
    out = np.full(targets.shape, -1, dtype=np.int64)
    hit = targets >= 0
    out[targets[hit]] = np.nonzero(hit)[0]
    return out


def _both(feats, xyz, valid, T, sensor):
    a = asa(feats, xyz, valid, T, sensor, return_mask=True, compiled=False)
    b = asa(feats, xyz, valid, T, sensor, return_mask=True, compiled=True)
    return a, b


def test_sources_match_the_reference_on_real_scans_batched(kitti_pair):
    images, poses = kitti_pair
    Ts = [relative_pose(poses[0], poses[1]), relative_pose(poses[1], poses[2])]
    xyz, valid, T = batch_inputs([images[1], images[2]], Ts)
    got = asa_sources(xyz, valid, T, SMALL)
    for b, Tb in enumerate(Ts):
        want = _inverse(reference_targets(xyz[b].numpy(), valid[b].numpy(), Tb, SMALL))
        np.testing.assert_array_equal(got[b], want)
        assert (got[b] >= 0).sum() > 0.6 * valid[b].sum().item()


def test_equal_to_the_torch_form_on_real_scans_with_a_large_motion(kitti_pair):
    images, poses = kitti_pair
    T = relative_pose(poses[0], poses[2]).copy()
    T[:3, 3] += [3.0, -1.5, 0.2]  # farther than any scan-to-scan step: many collisions
    xyz, valid, Tt = batch_inputs([images[2]], [T])
    feats = torch.rand(1, 20, SMALL.H, SMALL.W, generator=torch.Generator().manual_seed(1))
    (fa, ma), (fb, mb) = _both(feats, xyz, valid, Tt, SMALL)
    assert torch.equal(ma, mb) and torch.equal(fa, fb) and ma.sum() > 1000


@pytest.mark.parametrize("name", ["vlp16-beams", "os1-128-beams"])
def test_equal_to_the_torch_form_in_the_beam_projection(name, kitti_seq):
    s = get_sensor(name)
    pts = read_bin(kitti_seq / "velodyne" / "000000.bin")
    img = project(pts, s).image
    c, sn = np.cos(np.radians(3.0)), np.sin(np.radians(3.0))
    T = np.array([[c, -sn, 0, 1.2], [sn, c, 0, 0.3], [0, 0, 1, 0.05], [0, 0, 0, 1]])
    xyz, valid, Tt = batch_inputs([img], [T])
    feats = torch.rand(1, 5, s.H, s.W, generator=torch.Generator().manual_seed(2))
    (fa, ma), (fb, mb) = _both(feats, xyz, valid, Tt, s)
    assert torch.equal(ma, mb) and torch.equal(fa, fb) and ma.sum() > 0.5 * valid.sum()


def test_collisions_and_garbage_pixels_as_the_torch_form():
    s = Sensor("t", 16, 64, 15.0, -15.0)
    xyz = torch.zeros(1, 3, 16, 64)
    valid = torch.zeros(1, 16, 64, dtype=torch.bool)
    for (r, c), d in {(2, 3): 10.0, (5, 9): 5.0, (7, 1): 5.0}.items():  # a tie at 5 m behind a 10 m source
        xyz[0, :, r, c] = torch.tensor([d, 0.0, 0.0])
        valid[0, r, c] = True
    xyz[0, :, 0, 0] = torch.tensor([3.0, 0.0, 0.0])  # an empty pixel holding garbage
    xyz[0, :, 1, 1] = torch.tensor([float("nan"), 0.0, 0.0])  # a valid pixel with NaN coordinates
    xyz[0, :, 1, 2] = torch.tensor([float("inf"), 1.0, 0.0])
    valid[0, 1, 1:3] = True
    feats = torch.arange(16 * 64, dtype=torch.float32).reshape(1, 1, 16, 64) + 1
    (fa, ma), (fb, mb) = _both(feats, xyz, valid, torch.eye(4)[None], s)
    assert torch.equal(ma, mb) and torch.equal(fa, fb)
    assert mb.sum() == 1 and fb[:, 0][mb].item() == feats[0, 0, 5, 9]  # nearest, then the lowest flat index


def test_an_empty_previous_scan_moves_nothing():
    xyz = torch.zeros(2, 3, SMALL.H, SMALL.W)
    valid = torch.zeros(2, SMALL.H, SMALL.W, dtype=torch.bool)
    out, got = asa(torch.rand(2, 4, SMALL.H, SMALL.W), xyz, valid, torch.eye(4).expand(2, 4, 4), SMALL,
                   return_mask=True, compiled=True)  # fmt: skip
    assert not got.any() and not out.any()


def test_gradient_flows_as_through_the_torch_form(kitti_pair):
    images, poses = kitti_pair
    xyz, valid, T = batch_inputs([images[1]], [relative_pose(poses[0], poses[1])])
    base = torch.rand(1, 3, SMALL.H, SMALL.W, generator=torch.Generator().manual_seed(3))
    w = torch.rand(1, 3, SMALL.H, SMALL.W, generator=torch.Generator().manual_seed(4))
    grads = []
    for compiled in (False, True):
        f = base.clone().requires_grad_(True)
        (asa(f, xyz, valid, T, SMALL, compiled=compiled) * w).sum().backward()
        grads.append(f.grad)
    assert torch.equal(grads[0], grads[1]) and grads[1].count_nonzero() > 0


def test_cpu_float_tensors_take_the_compiled_form_by_default(kitti_pair, monkeypatch):
    from sgmos_tools.models import asa_compiled

    calls = []
    real = asa_compiled.asa_compiled
    monkeypatch.setattr(asa_compiled, "asa_compiled", lambda *a: calls.append(1) or real(*a))
    images, poses = kitti_pair
    xyz, valid, T = batch_inputs([images[1]], [relative_pose(poses[0], poses[1])])
    feats = torch.rand(1, 2, SMALL.H, SMALL.W)
    asa(feats, xyz, valid, T, SMALL)
    asa(feats.double(), xyz, valid, T, SMALL)
    assert len(calls) == 2
    asa(feats, xyz, valid, T, SMALL, compiled=False)
    asa(feats.half(), xyz.half(), valid, T, SMALL)  # a float16 input (AMP on a GPU) stays on the torch form
    assert len(calls) == 2


@pytest.mark.parametrize("compiled", [False, True])
def test_both_forms_refuse_a_wrong_grid_or_transform(compiled):
    feats = torch.rand(1, 2, 16, 64)
    xyz, valid = torch.zeros(1, 3, 16, 64), torch.zeros(1, 16, 64, dtype=torch.bool)
    with pytest.raises(ValueError, match="the sensor"):
        asa(feats, xyz, valid, torch.eye(4)[None], SMALL, compiled=compiled)  # a 16 x 64 image, a 64 x 512 sensor
    s = Sensor("t", 16, 64, 15.0, -15.0)
    with pytest.raises(ValueError, match="T_prev_to_cur"):
        asa(feats, xyz, valid, torch.eye(4), s, compiled=compiled)
