"""Obstacles of any shape: parsing, rasterising (any overlap makes an obstacle cell), certified fronts."""

from __future__ import annotations

import json

import numpy as np
import pytest
import shapely

from hybridplan.cli import main
from hybridplan.errors import InputError
from hybridplan.io.scenario_file import load_scenario, scenario_from_dict
from hybridplan.io.shapes import parse_obstacles, rasterise
from hybridplan.pipeline import PipelineOptions, run_pipeline


def test_a_cell_is_an_obstacle_when_a_shape_covers_any_part_of_it():
    sliver = parse_obstacles([{"type": "rectangle", "min": [0.5, 0.5], "max": [1.5, 0.6]}], "t")
    assert rasterise(sliver, 3, 2).tolist() == [[True, True, False], [False, False, False]]
    exact = parse_obstacles([{"type": "rectangle", "min": [1.0, 0.0], "max": [2.0, 1.0]}], "t")
    assert rasterise(exact, 3, 2).tolist() == [[False, True, False], [False, False, False]]  # edges touch only
    ring = parse_obstacles([{"type": "polygon", "points": [[0, 0], [3, 0], [3, 3], [0, 3]],
                             "holes": [[[1, 1], [2, 1], [2, 2], [1, 2]]]}], "t")
    occ = rasterise(ring, 3, 3)
    assert not occ[1, 1] and occ.sum() == 8  # the hole's cell stays free
    disc = parse_obstacles([{"type": "circle", "center": [2.0, 2.0], "radius": 0.5}], "t")
    assert rasterise(disc, 4, 4).sum() == 4  # the four cells meeting at the centre


@pytest.mark.parametrize("item, fragment", [
    ({"type": "hexagon"}, "obstacles[1].type"),
    ({"type": "circle", "center": [1, 1]}, "radius"),
    ({"type": "rectangle", "min": [2, 2], "max": [1, 3]}, "min < max"),
    ({"type": "polygon", "points": [[0, 0], [1, 1]]}, "at least 3"),
    ({"type": "polygon", "points": [[0, 0], [2, 2], [2, 0], [0, 2]]}, "not a valid shape"),
    ({"type": "circle", "center": [1, 1], "radius": 1, "colour": "red"}, "obstacles[1].colour"),
])
def test_bad_shapes_are_input_errors(item, fragment):
    data = {"map": {"width": 4, "height": 4}, "task": {"start": [0.5, 0.5], "goal": [3.5, 3.5]},
            "obstacles": [item]}
    with pytest.raises(InputError) as err:
        scenario_from_dict(data, "s.toml", None)
    assert fragment in str(err.value) and "s.toml" in str(err.value)


def test_shapes_go_on_top_of_a_map_too():
    data = {"map": {"rows": ["@...", "....", "...."]}, "task": {"start": [0.5, 0.5], "goal": [3.5, 0.5]},
            "obstacles": [{"type": "circle", "center": [2.5, 2.5], "radius": 0.3}]}
    s = scenario_from_dict(data, "s.toml", None)
    assert s.grid.occupancy[2, 0] and s.grid.occupancy[2, 2] and s.grid.obstacle_count == 2


def test_the_warehouse_front_is_certified_against_the_true_shapes(tmp_path):
    out = tmp_path / "w"
    assert main(["pipeline", "warehouse", "--seed-with", "rrt", "--generations", "40", "--out", str(out),
                 "--no-report", "--quiet"]) == 0
    data = json.loads((out / "front.json").read_text())
    shapes = load_scenario("warehouse").shapes
    feasible = [s for s in data["solutions"] if s["feasible"]]
    assert feasible
    for sol in feasible:
        line = shapely.LineString(sol["path"])
        assert sol["certified"] is True and not line.intersects(shapes)
        # front.json rounds coordinates to 1e-6, so the recomputed clearance agrees to about that.
        assert sol["shape_clearance"] == pytest.approx(line.distance(shapes), abs=1e-9) and sol["shape_clearance"] > 0
    # A front on cells alone carries no certificate.
    plain = run_pipeline(load_scenario("case_a"), PipelineOptions(seed=1, pop_size=12, generations=3))
    assert all(s.certified is None and s.shape_clearance is None for s in plain.solutions)
    assert np.isfinite([s["max_curvature"] for s in feasible]).all()


def _warehouse_data() -> dict:
    import tomllib

    from hybridplan.io.builtins import builtin_folder

    return tomllib.loads((builtin_folder("scenarios") / "warehouse.toml").read_text())


def test_a_finer_resolution_hugs_the_shapes_more_closely():
    coarse = load_scenario("warehouse")
    data = _warehouse_data()
    data["map"]["resolution"] = 0.5  # the file's units are now world units, two cells each
    data["vehicle"] = {"max_curvature": 0.25}
    fine = scenario_from_dict(data, "fine.toml", None)
    assert (fine.width, fine.height) == (96, 64) and fine.resolution == 0.5
    assert fine.start == (3.0, 3.0) and fine.goal == (93.0, 61.0)
    assert fine.max_curvature == pytest.approx(0.125)  # 1/world unit -> 1/cell: half as curved per cell
    assert fine.shapes.area == pytest.approx(4 * coarse.shapes.area)  # the shapes, scaled to cells
    assert np.array_equal(fine.grid.occupancy, rasterise(fine.shapes, 96, 64))
    # Every cell grid covers the shapes; the finer one, measured in world units, covers less beyond them.
    shapes_area = coarse.shapes.area
    coarse_area, fine_area = coarse.grid.obstacle_count * 1.0, fine.grid.obstacle_count * 0.25
    assert shapes_area < fine_area < coarse_area
    # Each coarse cell is four fine cells: a fine obstacle cell lies inside a coarse obstacle cell.
    jj, ii = np.nonzero(fine.grid.occupancy)
    assert coarse.grid.occupancy[jj // 2, ii // 2].all()


def test_resolution_errors_name_the_key():
    for data, fragment in (
        ({"map": {"rows": ["...."], "resolution": 0.5}, "task": {"start": [0.5, 0.5], "goal": [1.5, 0.5]}},
         "map.resolution"),
        ({"map": {"width": 4, "height": 4, "resolution": -1}, "task": {"start": [0.5, 0.5], "goal": [1.5, 0.5]}},
         "map.resolution"),
        ({"map": {"width": 4, "height": 4, "resolution": 0.5}, "task": {"start": [0.5, 0.5], "goal": [4.5, 0.5]}},
         "task.goal"),  # 4.5 world units is outside a 4-unit map, though 4.5 cells would not be
    ):
        with pytest.raises(InputError, match=fragment):
            scenario_from_dict(data, "r.toml", None)


def test_a_fine_grid_front_is_certified_too():
    data = _warehouse_data()
    data["map"]["resolution"] = 0.5
    data["nsga2"] = {"pop_size": 40, "generations": 20}
    scen = scenario_from_dict(data, "fine.toml", None)
    front = run_pipeline(scen, PipelineOptions(seed_with="rrt", seed=3))
    feasible = [s for s in front.solutions if s.feasible]
    assert feasible and all(s.certified for s in feasible)
    for s in feasible:
        assert s.shape_clearance == pytest.approx(shapely.LineString(s.path).distance(scen.shapes), abs=1e-9)
