"""A robot of real size (CONTRACT section 1): a disc of radius R that every stage keeps from every obstacle
cell (a closed unit square) and the map's edge, certified exactly on every written path, with safety in
metres (the clearance measure, nav2's inflation field).

The independent check is shapely's exact distance from the written polyline to the union of the obstacle
squares and to the map's boundary."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import shapely
from shapely.geometry import LineString, Point, box

from hybridplan.cli import main
from hybridplan.io.maps import load_map
from hybridplan.io.scenario_file import scenario_from_dict
from hybridplan.model.clearance import point_clearance, polyline_clearance, segment_clearance
from hybridplan.model.grid import FieldConstants, Grid
from hybridplan.model.objectives import ObjectiveModel
from hybridplan.seeding.lattice import build_lattice
from hybridplan.seeding.planners import plan_once


def _obstacles(occ: np.ndarray):
    return shapely.union_all([box(i, j, i + 1, j + 1) for j, i in zip(*np.nonzero(occ))])


def _exact_clearance(path: np.ndarray, occ: np.ndarray, obstacles=None) -> float:
    """Shapely's distance from the polyline to the obstacle squares and to the map's boundary."""
    h, w = occ.shape
    line = LineString(path) if len(path) > 1 else Point(path[0])
    obstacles = _obstacles(occ) if obstacles is None else obstacles
    if line.intersects(obstacles):
        return 0.0
    return min(line.distance(obstacles), line.distance(box(0, 0, w, h).exterior))


@pytest.fixture(scope="module")
def clutter():
    rng = np.random.default_rng(7)
    occ = rng.random((24, 32)) < 0.15
    return occ, Grid(occ), _obstacles(occ)


def test_point_segment_and_polyline_clearances_are_shapelys_exact_distances(clutter):
    occ, grid, obstacles = clutter
    rng = np.random.default_rng(3)
    for _ in range(400):
        p = rng.random(2) * [32, 24]
        q = np.clip(p + rng.normal(size=2) * 4, 0, [32, 24])
        r = np.clip(q + rng.normal(size=2) * 2, 0, [32, 24])
        assert point_clearance(occ, grid.centre_distance, p[0], p[1], 100.0) == pytest.approx(
            _exact_clearance(p[None], occ, obstacles), abs=1e-12)
        assert segment_clearance(occ, grid.centre_distance, p[0], p[1], q[0], q[1], 100.0) == pytest.approx(
            _exact_clearance(np.array([p, q]), occ, obstacles), abs=1e-12)
        path = np.array([p, q, r])
        assert polyline_clearance(occ, grid.centre_distance, path) == pytest.approx(
            _exact_clearance(path, occ, obstacles), abs=1e-12)
    # reach caps the answer: a query against a radius needs no more
    assert point_clearance(occ, grid.centre_distance, 16.0, 12.0, 1e-3) <= 1e-3


def test_intrusion_is_length_times_depth_along_a_wall():
    occ = np.zeros((10, 20), dtype=bool)
    occ[5, :] = True  # a wall along row 5: y in [5, 6]
    model = ObjectiveModel(Grid(occ), "potential", radius=1.0)
    # a straight path 0.6 below the wall, from x = 5 to 15: 10 cells long, 0.4 inside the radius all along
    inside = model.measure_paths(np.array([[[5.0, 4.4], [15.0, 4.4]]]))
    assert inside.intrusion[0] == pytest.approx(10 * 0.4, rel=1e-9) and not inside.feasible[0]
    deeper = model.measure_paths(np.array([[[5.0, 4.8], [15.0, 4.8]]]))  # 0.2 from the wall: 0.8 inside
    assert deeper.intrusion[0] == pytest.approx(10 * 0.8, rel=1e-9) and deeper.violation[0] > inside.violation[0]
    clear = model.measure_paths(np.array([[[5.0, 3.5], [15.0, 3.5]]]))
    assert clear.intrusion[0] == 0.0 and clear.feasible[0]
    # no radius: no intrusion is measured, and the paper's feasibility is unchanged
    assert ObjectiveModel(Grid(occ), "potential").measure_paths(np.array([[[5.0, 4.4], [15.0, 4.4]]])).intrusion is None


def test_every_lattice_move_keeps_the_radius_and_every_barred_one_does_not(clutter):
    occ, grid, obstacles = clutter
    for radius in (0.3, 1.0):
        plain = build_lattice(grid, grid.potential)
        disc = build_lattice(grid, grid.potential, radius=radius)
        kept = set(zip(*[a.tolist() for a in disc.moves()[:2]]))
        for src, dst in zip(*[a.tolist() for a in plain.moves()[:2]]):
            segment = plain.centre(np.array([src, dst]))
            keeps = _exact_clearance(segment, occ, obstacles) >= radius
            assert ((src, dst) in kept) == keeps


@pytest.mark.parametrize("planner", ["rrtconnect", "prm"])
def test_an_ompl_plan_keeps_the_radius(clutter, planner):
    occ = np.zeros((30, 40), dtype=bool)
    occ[8:22, 18:22] = True  # a block in the middle
    grid = Grid(occ)
    path = plan_once(grid, (2.5, 15.0), (37.5, 15.0), planner, seed=3, radius=2.5)
    assert path is not None
    assert _exact_clearance(path, occ) >= 2.5


def test_inflation_field_is_nav2s_formula_on_hand_worked_cells():
    """nav2's inflation layer: cost 253 within the inscribed radius, 252 exp(-k (d - inscribed)) out to the
    inflation radius, 0 beyond, with d = cell distance x resolution. Here 0.05 m a cell, one obstacle cell,
    inscribed 0.105 m, inflation 0.55 m, k = 10 per metre; the field is nav2's cost / 253 within the
    inscribed radius and / 252 beyond it."""
    occ = np.zeros((1, 20), dtype=bool)
    occ[0, 0] = True
    constants = FieldConstants(potential_model="inflation", inflation_radius=0.55 / 0.05,
                               cost_scaling_factor=10.0 * 0.05, inscribed_radius=0.105 / 0.05)
    field = Grid(occ, constants).potential[0]
    assert field[0] == 1.0  # the obstacle: obstacle_potential
    assert field[1] == field[2] == 1.0  # 0.05 m and 0.10 m: within the inscribed 0.105 m
    assert field[3] == pytest.approx(math.exp(-10 * (0.15 - 0.105)))  # 0.6376
    assert int(252 * field[3]) == 160  # nav2's cost there, worked by hand: int(252 x 0.6376)
    assert field[11] == pytest.approx(math.exp(-10 * (0.55 - 0.105)))  # the inflation radius itself: 0.0117
    assert int(252 * field[11]) == 2
    assert field[12] == 0.0 and field[19] == 0.0  # beyond 0.55 m


def _turtlebot_scenario(test_data, radius_m: float, **objectives) -> dict:
    return {"name": "tb", "map": {"file": str(test_data / "ros" / "turtlebot3" / "map.yaml")},
            "task": {"frame": "map", "start": [-2.0, 0.55], "goal": [2.0, -0.55]},
            "objectives": objectives, "vehicle": {"radius": radius_m},
            "nsga2": {"pop_size": 60, "generations": 120}}


@pytest.fixture(scope="module")
def turtlebot_front(tmp_path_factory, test_data):
    """The TurtleBot3 world across the pillar grid, a Burger's 0.105 m, nav2's inflation at 0.55 m."""
    folder = tmp_path_factory.mktemp("tb")
    scenario = folder / "tb.toml"
    data = _turtlebot_scenario(test_data, 0.105, potential_model="inflation", inflation_radius=0.55)
    lines = [f'name = "{data["name"]}"', "[map]", f'file = "{data["map"]["file"]}"', "[task]", 'frame = "map"',
             "start = [-2.0, 0.55]", "goal = [2.0, -0.55]", "[objectives]", 'potential_model = "inflation"',
             "inflation_radius = 0.55", "[vehicle]", "radius = 0.105", "[nsga2]", "pop_size = 60",
             "generations = 120"]
    scenario.write_text("\n".join(lines) + "\n")
    out = folder / "out"
    code = main(["pipeline", str(scenario), "--out", str(out), "--quiet", "--no-report"])
    return code, json.loads((out / "front.json").read_text()), out


def test_on_the_turtlebot_map_every_feasible_path_keeps_the_burgers_radius(turtlebot_front, test_data):
    code, data, _ = turtlebot_front
    assert code == 0
    occ = load_map(test_data / "ros" / "turtlebot3" / "map.yaml").occupancy
    assert np.array_equal(occ, np.flipud(np.array([[c == "@" for c in r] for r in data["scenario"]["rows"]])))
    obstacles = _obstacles(occ)
    feasible = [s for s in data["solutions"] if s["feasible"]]
    assert len(feasible) >= 20
    # the default turning bound: max(R, 0.5 cell) = R here, in cells and metres
    assert data["scenario"]["vehicle"] == {
        "radius": pytest.approx(0.105 / 0.05), "radius_m": pytest.approx(0.105),
        "min_turning_radius": pytest.approx(0.105 / 0.05), "min_turning_radius_m": pytest.approx(0.105),
        "max_curvature": pytest.approx(0.05 / 0.105), "max_curvature_m": pytest.approx(1.0 / 0.105),
        "turning_source": "the default: max(R, 0.5 cell)"}
    for s in feasible:
        exact = _exact_clearance(np.array(s["path"]), occ, obstacles)
        assert exact * 0.05 >= 0.105  # metres
        assert s["clearance"] == pytest.approx(exact, abs=1e-9) and s["clearance_m"] == pytest.approx(exact * 0.05)
    # the safest path takes the widest route between the pillars (it keeps 0.375 m from every wall)
    assert max(s["clearance_m"] for s in feasible) >= 0.3


def test_the_report_says_which_body_and_which_potential_model_were_used(turtlebot_front):
    from hybridplan.front import read_front
    from hybridplan.report.pipeline_report import summary_lines

    text = "\n".join(summary_lines(read_front(turtlebot_front[2] / "front.json")))
    assert "vehicle radius 2.1 cells (0.105 m)" in text
    assert "nav2's inflation model, inflation_radius 11 cells (0.55 m), cost_scaling_factor 0.5 per cell" in text


def test_bad_radius_values_exit_2_with_one_line(tmp_path, capsys, test_data):
    def error(argv):
        assert main(argv) == 2
        lines = capsys.readouterr().err.strip().splitlines()
        assert len(lines) == 1
        return lines[0]

    out = ["--out", str(tmp_path / "o"), "--quiet", "--no-report"]
    assert "--radius" in error(["pipeline", "case_b", "--radius", "-1", *out])
    assert "--radius" in error(["pipeline", "case_b", "--radius", "wide", *out])
    assert "no free point" in error(["pipeline", "case_b", "--radius", "40", *out])
    line = error(["pipeline", "case_b", "--radius", "1.5", *out])  # case_b's start is a corner cell's centre
    assert "task.start" in line and "keeps only 0.5 cells" in line and "--radius = 1.5 cells" in line
    tb = str(test_data / "ros" / "turtlebot3" / "map.yaml")
    # (1.1, 1.3) m is 0.05 m above a pillar
    line = error(["pipeline", tb, "--start=-1,-0.5", "--goal", "1.1,1.3", "--frame", "map", "--radius", "0.2", *out])
    assert "task.goal" in line and "(0.05 m)" in line and "(0.2 m)" in line  # a map with a resolution: metres
    scenario = tmp_path / "bad.toml"
    scenario.write_text('[map]\nrows = ["....", "...."]\n[task]\nstart = [0.5, 0.5]\ngoal = [3.5, 1.5]\n'
                        '[vehicle]\nradius = -0.5\n')
    line = error(["pipeline", str(scenario), *out])
    assert "vehicle.radius" in line and str(scenario) in line


def test_the_clearance_measure_is_the_smallest_exact_clearance_of_the_samples():
    occ = np.zeros((20, 30), dtype=bool)
    occ[6:14, 13:17] = True
    data = {"map": {"rows": ["".join("@" if c else "." for c in row) for row in occ[::-1]]},
            "task": {"start": [1.5, 10.0], "goal": [28.5, 10.0]}, "objectives": {"safety": "clearance"},
            "representation": {"control_points": 4}}
    scen = scenario_from_dict(data, "c.toml", None)
    model = scen.objective_model()
    assert model.senses == ("min", "max")
    rep = scen.representation()
    genes = np.array([[8.0, 2.0, 13.0, 2.5, 17.0, 2.5, 22.0, 2.0], [8.0, 16.0, 13.0, 15.0, 17.0, 15.0, 22.0, 17.0]])
    measured = model.measure_genes(rep, genes)
    for k in range(len(genes)):
        dense = rep.dense_path(genes[k])
        exact = _exact_clearance(dense, occ)
        # the samples' smallest clearance is at least the polyline's, and at most a sample's spacing more
        assert exact - 1e-9 <= measured.safety[k] <= exact + 0.05
        samples = min(_exact_clearance(p[None], occ) for p in dense)
        assert measured.safety[k] >= samples - 0.05
    # with three objectives the clearance is the same column wherever it stands
    three = scenario_from_dict({**data, "objectives": {"safety": ["potential", "clearance"]}}, "c3.toml", None)
    both = three.objective_model().measure_genes(rep, genes)
    assert three.objective_model().senses == ("min", "min", "max")
    assert np.array_equal(both.safeties[:, 1], measured.safety)
