"""SalsaNext is the published network: parameter counts of method.md, layer names, unit order, dropout placement."""

from __future__ import annotations

import pytest
import torch
from network_fixtures import one_torch_thread  # noqa: F401 (autouse)
from torch import nn

from sgmos_tools import get_sensor
from sgmos_tools.models.salsanext import ResBlock, ResContextBlock, SalsaNext, UpBlock, count_trainable
from sgmos_tools.models.sgmos import SGMOS


@pytest.mark.parametrize(("cin", "classes", "expected"), [(5, 3, 6_711_011), (6, 3, 6_711_043)])
def test_published_parameter_counts(cin, classes, expected):
    assert count_trainable(SalsaNext(cin, classes)) == expected


def test_sgmos_parameter_count():
    model = SGMOS(get_sensor("hdl64"), n_scans=2, freeze_semantic=False)
    assert model.mos.in_channels == 45
    assert count_trainable(model) == 13_423_863
    # frozen semantic module (the default): only the MOS module trains
    frozen = SGMOS(get_sensor("hdl64"))
    assert count_trainable(frozen) == count_trainable(frozen.mos) == 6_711_011 + 40 * 32


def test_channel_and_class_increments():
    base = count_trainable(SalsaNext(5, 3))
    assert count_trainable(SalsaNext(7, 3)) - base == 2 * 32
    assert count_trainable(SalsaNext(5, 20)) - base == 17 * 33


def test_published_state_dict_names():
    sd = SalsaNext(5, 20).state_dict()
    # 3 context blocks x 16 + 5 res blocks x 30 + 4 up blocks x 28 + logits 2 (weights, biases, BN buffers)
    assert len(sd) == 312
    shapes = {
        "downCntx.conv1.weight": (32, 5, 1, 1),
        "downCntx3.bn2.running_var": (32,),
        "resBlock1.conv4.weight": (64, 64, 2, 2),
        "resBlock3.conv5.weight": (256, 768, 1, 1),
        "resBlock5.bn4.num_batches_tracked": (),
        "upBlock1.conv1.weight": (128, 320, 3, 3),
        "upBlock4.conv4.weight": (32, 96, 1, 1),
        "logits.weight": (20, 32, 1, 1),
        "logits.bias": (20,),
    }
    for key, shape in shapes.items():
        assert tuple(sd[key].shape) == shape, key
    assert all(m.bias is not None for m in SalsaNext(5, 3).modules() if isinstance(m, nn.Conv2d))


def _call_order(module: nn.Module, *inputs: torch.Tensor) -> list[str]:
    order: list[str] = []
    hooks = [
        m.register_forward_hook(lambda mod, i, o, n=name: order.append(n))
        for name, m in module.named_modules()
        if name and not list(m.children())
    ]
    module(*inputs)
    for h in hooks:
        h.remove()
    return order


def test_units_are_conv_lrelu_bn():
    order = _call_order(ResContextBlock(5, 8).eval(), torch.randn(1, 5, 16, 16))
    assert order == ["conv1", "act1", "conv2", "act2", "bn1", "conv3", "act3", "bn2"]
    order = _call_order(ResBlock(8, 8).train(), torch.randn(2, 8, 16, 16))
    assert order == [
        *("conv1", "act1", "conv2", "act2", "bn1", "conv3", "act3", "bn2"),
        *("conv4", "act4", "bn3", "conv5", "act5", "bn4", "dropout", "pool"),
    ]
    assert "dropout" not in _call_order(ResBlock(8, 8, drop_out=False), torch.randn(2, 8, 16, 16))
    up = _call_order(UpBlock(16, 8).train(), torch.randn(2, 16, 8, 8), torch.randn(2, 16, 16, 16))
    assert up[:2] == ["dropout1", "dropout2"] and up[-1] == "dropout3"


def test_dropout_only_where_published():
    net = SalsaNext(5, 3, width=8).train()
    order = _call_order(net, torch.randn(2, 5, 32, 32))
    dropped = {n.split(".")[0] for n in order if "dropout" in n}
    assert dropped == {"resBlock2", "resBlock3", "resBlock4", "resBlock5", "upBlock1", "upBlock2", "upBlock3"}
    acts = [m for m in net.modules() if isinstance(m, nn.LeakyReLU)]
    assert acts and all(a.negative_slope == 0.01 for a in acts)


def test_softmax_output_shape_and_eval_determinism():
    net = SalsaNext(6, 3, width=4).eval()
    x = torch.randn(2, 6, 32, 64)
    with torch.no_grad():
        y = net(x)
        assert y.shape == (2, 3, 32, 64)
        torch.testing.assert_close(y.sum(1), torch.ones(2, 32, 64))
        assert torch.equal(y, net(x))
        torch.testing.assert_close(torch.softmax(net.forward_logits(x), 1), y)


def test_bad_shapes_refused():
    net = SalsaNext(5, 3, width=4)
    with pytest.raises(ValueError, match="multiples of 16"):
        net(torch.randn(1, 5, 20, 64))
    with pytest.raises(ValueError, match=r"\(B, 5, H, W\)"):
        net(torch.randn(1, 4, 32, 64))
    with pytest.raises(ValueError, match="even"):
        SalsaNext(5, 3, width=3)


def test_sgmos_input_layout_and_more_scans():
    from sgmos_tools.models.asa import asa
    from sgmos_tools.sensors import Sensor

    sensor = Sensor("t", 16, 128, 15.0, -15.0)
    torch.manual_seed(0)
    model = SGMOS(sensor, n_scans=3, width=4).eval()
    assert model.mos.in_channels == 5 + 20 * 3
    g = torch.Generator().manual_seed(1)
    ranges = torch.rand(2, 3, 5, 16, 128, generator=g) * 20 + 1
    ranges[:, :, 0][torch.rand(2, 3, 16, 128, generator=g) < 0.3] = -1.0
    T = torch.eye(4, dtype=torch.float64).repeat(2, 2, 1, 1)
    T[:, :, 0, 3] = torch.tensor([[0.5, 1.0], [0.7, 1.4]])
    with torch.no_grad():
        x = model.mos_input(ranges, T)
        assert x.shape == (2, 65, 16, 128)
        r0 = ranges[:, 0]
        want0 = (r0 - torch.tensor(sensor.means).view(1, 5, 1, 1)) / torch.tensor(sensor.stds).view(1, 5, 1, 1)
        empty = r0[:, 0] <= 0
        torch.testing.assert_close(x[:, :5], want0 * (~empty[:, None]))
        assert (x[:, :5].permute(1, 0, 2, 3)[:, empty] == 0).all()
        torch.testing.assert_close(x[:, 5:25], model.semantic(model.normalise(r0)))
        for k in (1, 2):
            rk = ranges[:, k]
            fk = model.semantic(model.normalise(rk))
            moved = asa(fk, rk[:, 1:4], rk[:, 0] > 0, T[:, k - 1], sensor)
            torch.testing.assert_close(x[:, 5 + 20 * k : 25 + 20 * k], moved)
        probs = model(ranges, T)
        assert probs.shape == (2, 3, 16, 128)
        torch.testing.assert_close(probs.sum(1), torch.ones(2, 16, 128))
    with pytest.raises(ValueError, match="rel_poses"):
        model(ranges, T[:, :1])
    with pytest.raises(ValueError, match="ranges"):
        model(ranges[:, :2], T)


def test_cpu_channels_last_layout_gives_the_channels_first_result(monkeypatch):
    """On the CPU the network runs channels-last (faster convolutions); the scores are those of the channels-first
    layout up to float rounding, returned channels-first, and gradients flow the same."""
    from sgmos_tools.models import salsanext

    torch.manual_seed(0)
    net = SalsaNext(5, 4, width=4).eval()
    x = torch.randn(1, 5, 32, 128)
    assert salsanext.cpu_layout(x).is_contiguous(memory_format=torch.channels_last)
    with torch.no_grad():
        fast = net.forward_logits(x)
        monkeypatch.setattr(salsanext, "cpu_layout", lambda t: t)
        plain = net.forward_logits(x)
    assert fast.is_contiguous() and fast.shape == plain.shape
    torch.testing.assert_close(fast, plain, rtol=1e-5, atol=1e-5)
    assert (fast.argmax(1) == plain.argmax(1)).float().mean() > 0.999
    monkeypatch.undo()
    w = x.clone().requires_grad_(True)
    net.forward_logits(w).square().sum().backward()
    g_fast = w.grad
    monkeypatch.setattr(salsanext, "cpu_layout", lambda t: t)
    w = x.clone().requires_grad_(True)
    net.forward_logits(w).square().sum().backward()
    torch.testing.assert_close(g_fast, w.grad, rtol=1e-4, atol=1e-4)


def test_in_place_activations_give_the_same_scores_and_gradients():
    torch.manual_seed(1)
    net = SalsaNext(5, 3, width=4).train()
    x = torch.randn(2, 5, 32, 64)
    acts = [m for m in net.modules() if isinstance(m, nn.LeakyReLU)]
    assert acts and all(a.inplace and a.negative_slope == 0.01 for a in acts)
    out = []
    for inplace in (True, False):
        for a in acts:
            a.inplace = inplace
        torch.manual_seed(2)  # the same dropout masks
        net.zero_grad()
        y = net.forward_logits(x)
        y.square().mean().backward()
        out.append((y.detach(), [p.grad.clone() for p in net.parameters()]))
    assert torch.equal(out[0][0], out[1][0])
    assert all(torch.equal(a, b) for a, b in zip(out[0][1], out[1][1], strict=True))
