"""build-map + evaluate-map on a simulated sequence (ray-cast town with traffic, exact ground truth)."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from map_fixtures import make_sim_store

from sgmos_tools.pipelines.build_map import build_map
from sgmos_tools.pipelines.evaluate_map import evaluate_map


@pytest.fixture(scope="module")
def sim_store(tmp_path_factory: pytest.TempPathFactory):
    return make_sim_store(tmp_path_factory.mktemp("mapsim") / "store", 20)


@pytest.mark.parametrize("voxel", [0.0, 0.02])
def test_ground_truth_map_is_clean(sim_store, tmp_path: Path, voxel: float) -> None:
    out = tmp_path / "map.pcd"
    build_map(sim_store, out, labels="ground-truth", voxel=voxel)
    e = evaluate_map(out, sim_store)
    assert e["dynamic_points"] > 1000  # the sequence has traffic
    assert e["SA"] == 100.0  # exact
    assert e["ghost_map_points"] == 0 and e["DA_nn"] == 100.0  # no moving point is left in the map
    # the benchmark's radius rule also counts moving points within 5 cm of static ones (tyres on the road,
    # a pedestrian who stood still in other scans) as kept, so it stays a little under 100 %: measured 99.406
    # (voxel 0) and 99.411 (voxel 0.02) on this deterministic sequence; the band allows other float rounding
    assert e["DA"] == pytest.approx(99.41, abs=0.1)


def test_predicted_labels_report_scores_and_dilate_helps(sim_store, tmp_path: Path) -> None:
    from sgmos_tools.pipelines.segment_geometric import segment_geometric

    segment_geometric(sim_store)  # the model-free detector writes the store's predictions
    plain, dilated = tmp_path / "a.pcd", tmp_path / "b.pcd"
    build_map(sim_store, plain, voxel=0.0)
    build_map(sim_store, dilated, voxel=0.0, dilate=0.3)
    a, b = evaluate_map(plain, sim_store), evaluate_map(dilated, sim_store)
    # measured (deterministic sequence and detector): DA 88.91 / 93.59, SA 99.949 / 99.942 without / with dilate
    # (80.61 / 92.31 with max_incidence 80, before issue 22's close-approach fix; 77.64 / 91.56 before the 3-D
    # region growing, detector version 7; 79.89 / 93.15 before issue 10's lateral-margin rule, which trades a
    # little recall for fewer pole FPs)
    assert a["DA"] == pytest.approx(88.9, abs=1.0) and b["DA"] == pytest.approx(93.6, abs=1.0)
    for e in (a, b):
        assert e["SA"] == pytest.approx(99.95, abs=0.05)
        assert e["AA"] == pytest.approx(math.sqrt(e["SA"] * e["DA"]))
        assert e["ghost_map_points"] > 0 and e["labels"] == "predictions"
    assert b["DA"] > a["DA"] and b["ghost_map_points"] < a["ghost_map_points"]
