"""Variants: every row of the paper's tables builds with the paper's exact parameter count; the MOS input is the
one each row names; `sgmos-tools variants` lists them all; checkpoints record the variant and old ones still load."""

from __future__ import annotations

import json

import pytest
import torch
from network_fixtures import one_torch_thread  # noqa: F401 (autouse)
from typer.testing import CliRunner

from sgmos_tools.cli.main import app
from sgmos_tools.errors import ConfigError
from sgmos_tools.models.asa import asa
from sgmos_tools.models.checkpoint import checkpoint_dict, load_checkpoint, save_checkpoint
from sgmos_tools.models.free_space import free_space_images
from sgmos_tools.models.rangenet import RangeNet
from sgmos_tools.models.residual import residual_images
from sgmos_tools.models.salsanext import SalsaNext, count_trainable
from sgmos_tools.models.sgmos import MOVABLE_SEMANTIC, SGMOS
from sgmos_tools.models.variants import VARIANTS, get_variant
from sgmos_tools.sensors import Sensor, get_sensor

# The table, copied from the paper (variant name -> MOS input channels, parameters of the whole network).
PAPER = {
    "rxyzi": (5, 6_711_011),
    "features-current": (20, 13_423_063),
    "rxyzi-features-current": (25, 13_423_223),
    "rxyzi-range-residual": (6, 6_711_043),
    "sgmos": (45, 13_423_863),
    "rxyzi-range-residual-features": (46, 13_423_895),
    "features": (40, 13_423_703),
    "rxyzi-feature-residuals": (25, 13_423_223),
    "rxyzi-features-concat": (45, 13_423_863),
    "scans-3": (65, 13_424_503),
    "scans-4": (85, 13_425_143),
    "scans-5": (105, 13_425_783),
    "scans-6": (125, 13_426_423),
    "scans-7": (145, 13_427_063),
    "scans-8": (165, 13_427_703),
    "mos-rxyzi-range-residual-semantics": (6, 13_422_615),
    "ss-rangenet-mos-rangenet": (45, 100_761_335),
    "ss-rangenet-mos-salsanext": (45, 57_089_655),
    "ss-salsanext-mos-rangenet": (45, 57_095_543),
    "salsanext-movable": (0, 6_711_572),
}
TINY = Sensor("tiny", 16, 64, 15.0, -15.0, means=(10.0, 1.0, 0.5, -1.0, 0.3), stds=(9.0, 8.0, 7.0, 1.0, 0.2))


def full_size(name: str, **kw) -> SGMOS:
    with torch.device("meta"):  # shapes only: a 100 M parameter network costs nothing
        return SGMOS(get_sensor("hdl64"), variant=get_variant(name, **kw), freeze_semantic=False)


@pytest.mark.parametrize("name", list(PAPER))
def test_paper_row_has_the_papers_parameter_count(name: str) -> None:
    channels, params = PAPER[name]
    model = full_size(name)
    assert count_trainable(model) == params
    assert model.variant.mos_channels() == channels
    if model.mos is not None:
        assert model.mos.in_channels == channels


def test_module_counts_from_the_paper() -> None:
    with torch.device("meta"):
        assert count_trainable(SalsaNext(5, 20)) == 6_711_572
        assert count_trainable(SalsaNext(45, 3)) == 6_712_291
        assert count_trainable(RangeNet(5, 20)) == 50_377_364
        assert count_trainable(RangeNet(45, 3)) == 50_383_971


@pytest.mark.parametrize("n", [1, 2, 8])
def test_lmnet_counts_follow_the_first_convolution(n: int) -> None:
    # SalsaNext's first 1x1 convolution: each extra input channel adds 32 (method.md section 4)
    assert count_trainable(full_size("lmnet", residuals=n)) == 6_711_011 + 32 * n
    assert full_size("lmnet", residuals=n).n_scans == n + 1


def test_rangenet_shapes_and_width_rule() -> None:
    net = RangeNet(7, 3, width=4).eval()
    assert net(torch.rand(2, 7, 10, 64)).shape == (2, 3, 10, 64)  # H is never down-sampled
    with pytest.raises(ValueError, match="multiple of 32"):
        net(torch.rand(1, 7, 16, 48))


def test_variants_command_lists_every_row(tmp_path) -> None:
    res = CliRunner().invoke(app, ["variants", "--json"])
    assert res.exit_code == 0, res.output
    rows = {r["name"]: r for r in json.loads(res.output)}
    assert set(PAPER) | {"lmnet"} <= set(rows)
    for name, (channels, params) in PAPER.items():
        assert (rows[name]["mos_channels"], rows[name]["params"]) == (channels, params)
        assert name == name.lower() and " " not in name
    assert rows["sgmos"]["mos_params"] == 6_712_291  # the semantic module is frozen in --stage mos
    table = CliRunner().invoke(app, ["variants"], env={"COLUMNS": "200"})
    assert table.exit_code == 0 and "13,423,863" in table.output and "scans-8" in table.output


def test_free_composition_and_bad_ones() -> None:
    v = get_variant("r0+residual+fk-raw", residuals=2, scans=3)
    assert v.name == "custom" and v.mos_channels() == 5 + 2 + 40 and v.loaded_scans == 3
    with pytest.raises(ConfigError, match="unknown variant"):
        get_variant("nope")
    with pytest.raises(ConfigError, match="need a semantic module"):
        get_variant("r0+f0", semantic="none")
    with pytest.raises(ConfigError, match="unknown MOS input"):
        get_variant("r0+f9")
    s = get_variant("r0+sresidual+f0+fk", residuals=3)
    assert s.mos_channels() == 5 + 3 + 20 + 20 and s.loaded_scans == 4
    assert get_variant("r0+sresidual").residuals == 1
    with pytest.raises(ConfigError, match="go together"):
        get_variant("sgmos", residuals=2)


def test_signed_residual_input_is_the_signed_images() -> None:
    """``sresidual`` feeds the MOS module the signed residuals, not the unsigned ones the cache holds."""
    model = SGMOS(TINY, variant=get_variant("r0+sresidual", residuals=2), width=4).eval()
    r, T = _inputs(model.n_scans)
    with torch.no_grad():
        got = model.mos_input(r, T)
    signed = residual_images(r, T, 2, TINY, signed=True)
    torch.testing.assert_close(got, torch.cat([model.normalise(r[:, 0]), signed], dim=1))
    assert (signed < 0).any() and not torch.equal(signed, residual_images(r, T, 2, TINY))


def test_free_space_input_is_the_free_space_images() -> None:
    model = SGMOS(TINY, variant=get_variant("r0+free+f0", residuals=2), width=4).eval()
    assert model.variant.mos_channels() == 5 + 2 + 20
    r, T = _inputs(model.n_scans)
    with torch.no_grad():
        got = model.mos_input(r, T)
        f0 = model.semantic(model.normalise(r[:, 0]))
    free = free_space_images(r, T, 2, TINY)
    torch.testing.assert_close(got, torch.cat([model.normalise(r[:, 0]), free, f0], dim=1))
    assert (free > 0).any() and (free < 0).any()


class FarIsCar(torch.nn.Module):
    """Stand-in semantic module: car (movable) where the normalised range is positive, road elsewhere."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        logits = torch.zeros(x.shape[0], 20, *x.shape[2:])
        logits[:, 1] = 10 * x[:, 0]
        logits[:, 9] = 0.5
        return torch.softmax(logits, dim=1)


def _mixed_semantics(model: SGMOS) -> None:
    model.semantic = FarIsCar()


def _inputs(n_scans: int, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    xyz = (torch.rand(2, n_scans, 3, 16, 64, generator=g) - 0.5) * 40
    r = torch.cat([xyz.norm(dim=2, keepdim=True), xyz, torch.rand(2, n_scans, 1, 16, 64, generator=g)], dim=2)
    r[:, :, 0][torch.rand(2, n_scans, 16, 64, generator=g) < 0.2] = -1
    T = torch.eye(4).repeat(2, max(n_scans - 1, 0), 1, 1)
    T[..., 0, 3] = 0.7
    return r, T


@pytest.mark.parametrize(
    "name",
    ["rxyzi", "features-current", "rxyzi-feature-residuals", "rxyzi-features-concat", "rxyzi-range-residual-features"],
)
def test_mos_input_is_what_the_row_names(name: str) -> None:
    torch.manual_seed(0)
    model = SGMOS(TINY, variant=get_variant(name), width=4).eval()
    r, T = _inputs(model.n_scans)
    with torch.no_grad():
        got = model.mos_input(r, T)
        # built here from the parts, in the row's order
        r0 = model.normalise(r[:, 0])
        n = min(2, model.n_scans) if model.semantic is not None else 0
        f = [model.semantic(model.normalise(r[:, k])) for k in range(n)]
        f10 = asa(f[1], r[:, 1, 1:4], r[:, 1, 0] > 0, T[:, 0], TINY) if n == 2 else None
        want = {
            "rxyzi": [r0],
            "features-current": [f[0]] if f else [],
            "rxyzi-feature-residuals": [r0, f[0] - f10] if n == 2 else [],
            "rxyzi-features-concat": [r0, f[0], f[1]] if n == 2 else [],
            "rxyzi-range-residual-features": [r0, residual_images(r, T, 1, TINY), f[0], f10] if n == 2 else [],
        }[name]
    torch.testing.assert_close(got, torch.cat(want, dim=1))


def test_semantics_at_the_end_keeps_moving_on_movable_classes_only() -> None:
    torch.manual_seed(1)
    model = SGMOS(TINY, variant=get_variant("mos-rxyzi-range-residual-semantics"), width=4).eval()
    _mixed_semantics(model)
    r, T = _inputs(model.n_scans)
    with torch.no_grad():
        probs = model(r, T)
        raw = torch.softmax(model.mos.forward_logits(model.mos_input(r, T)), dim=1)
        sem = model.semantic(model.normalise(r[:, 0])).argmax(1)
    movable = torch.isin(sem, torch.tensor(MOVABLE_SEMANTIC))
    assert movable.any() and (~movable).any()
    torch.testing.assert_close(probs[:, 2][movable], raw[:, 2][movable])
    assert torch.all(probs[:, 2][~movable] == 0)
    torch.testing.assert_close(probs[:, 1][~movable], (raw[:, 1] + raw[:, 2])[~movable])


def test_semantic_module_alone_calls_movable_classes_moving() -> None:
    torch.manual_seed(2)
    model = SGMOS(TINY, variant=get_variant("salsanext-movable"), width=4).eval()
    _mixed_semantics(model)
    r, T = _inputs(1)
    with torch.no_grad():
        pred = model(r, T).argmax(1)
        sem = model.semantic(model.normalise(r[:, 0])).argmax(1)
    assert torch.equal(pred == 2, torch.isin(sem, torch.tensor(MOVABLE_SEMANTIC)))
    assert model.mos is None and (pred == 1).any() and (pred == 2).any()


@pytest.mark.parametrize("name", ["lmnet", "ss-rangenet-mos-salsanext", "salsanext-movable", "scans-3"])
def test_checkpoint_records_the_variant(tmp_path, name: str) -> None:
    torch.manual_seed(3)
    model = SGMOS(TINY, variant=get_variant(name, residuals=2 if name == "lmnet" else None), width=4).eval()
    save_checkpoint(tmp_path / "c.pt", model, provenance={})
    loaded, meta = load_checkpoint(tmp_path / "c.pt")
    assert loaded.variant == model.variant and meta["config"]["variant"]["name"] == name
    r, T = _inputs(model.n_scans)
    with torch.no_grad():
        assert torch.equal(loaded(r, T), model(r, T))


def test_format_1_checkpoint_loads_as_sgmos(tmp_path) -> None:
    torch.manual_seed(4)
    model = SGMOS(TINY, 2, width=4).eval()
    old = checkpoint_dict(model, provenance={})
    old["version"] = 1
    del old["config"]["variant"]
    torch.save(old, tmp_path / "v1.pt")
    loaded, _ = load_checkpoint(tmp_path / "v1.pt")
    assert loaded.variant == VARIANTS["sgmos"]
    r, T = _inputs(2)
    with torch.no_grad():
        assert torch.equal(loaded(r, T), model(r, T))
