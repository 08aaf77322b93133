"""What a new user meets (issue 27): defaults that solve a general map, a reference point that means
something on it, and "found nothing" as an outcome of its own. Every front is checked here independently
of the code that made it: crossings by fine sampling, the hypervolume by the box it is taken in."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from helpers import independent_crossings

import hybridplan
from hybridplan.cli import main
from hybridplan.errors import InputError
from hybridplan.io.scenario_file import map_task, scenario_from_dict
from hybridplan.model.metrics import natural_hypervolume, reference_beyond
from hybridplan.pipeline import pipeline_options, with_reference
from hybridplan.seeding.lattice_seeds import lattice_plans

MAZE_QUERY = 105  # a long query: its shortest path is longer than the old default reference's length


def _occupancy(data: dict) -> np.ndarray:
    return np.flipud(np.array([[c == "@" for c in row] for row in data["scenario"]["rows"]]))


def _check_front(data: dict, inside_the_box: bool = True) -> float:
    """Every path feasible by an independent check, every member inside the reference box (unless told
    otherwise: the rule takes the lattice front's worst values, and a spline shorter than every grid path
    may pass nearer to obstacles than the lattice's shortest); the front's hypervolume at that point
    (positive)."""
    occ = _occupancy(data)
    sols = data["solutions"]
    assert sols and all(s["feasible"] for s in sols)
    for s in sols:
        assert independent_crossings(np.array(s["path"]), occ) == 0
    names = list(data["objectives"])
    reference = [data["reference_point"][n] for n in names]
    assert data["scenario"]["hv_reference"]["point"] == reference
    values = np.array([[s["objectives"][n] for n in names] for s in sols])
    for k, sense in enumerate(data["objectives"].values()):
        inside = values[:, k] < reference[k] if sense == "min" else values[:, k] > reference[k]
        assert inside.all() or not inside_the_box, names[k]
        assert inside.any(), names[k]
    hv = natural_hypervolume(values, list(data["objectives"].values()), reference)
    assert hv > 0
    return hv


@pytest.fixture(scope="module")
def maze_run(tmp_path_factory, test_data):
    out = tmp_path_factory.mktemp("maze")
    folder = test_data / "movingai"
    code = main(["pipeline", str(folder / "maze-32-32-2.map"), "--scen", str(folder / "maze-32-32-2-even-10.scen"),
                 "--query", str(MAZE_QUERY), "--pop-size", "40", "--generations", "60", "--out", str(out),
                 "--quiet", "--no-report"])
    return code, json.loads((out / "front.json").read_text())


def test_a_maze_task_with_no_flags_runs_the_hybrid_and_every_path_is_feasible(maze_run):
    code, data = maze_run
    assert code == 0
    run = data["run"]
    assert (run["pipeline"], run["seed_with"], run["refine"]) == ("hybrid", "rrt", True)
    assert data["scenario"]["representation"]["monotone"] is False  # a map file does not say monotone
    assert run["seeding"]["lattice"]["front_size"] > 0
    _check_front(data)


def test_the_default_reference_is_beyond_the_lattice_front_and_covers_the_maze_front(maze_run, test_data):
    _, data = maze_run
    folder = test_data / "movingai"
    scenario = map_task(folder / "maze-32-32-2.map", scen=folder / "maze-32-32-2-even-10.scen", query=MAZE_QUERY)
    lattice = lattice_plans(scenario)
    worst = lattice.values.max(axis=0)
    expected = [1.1 * worst[0], 1.1 * worst[1]]
    assert [data["reference_point"][n] for n in ("length", "potential")] == pytest.approx(expected)
    assert "lattice front" in data["scenario"]["hv_reference"]["source"]
    # the map's old rule (2 x the straight line + half the perimeter) is shorter than this task's shortest path
    straight = math.dist(scenario.start, scenario.goal)
    old_length = 2 * straight + 0.5 * (scenario.width + scenario.height)
    shortest = min(s["objectives"]["length"] for s in data["solutions"])
    assert old_length < shortest < expected[0]
    _check_front(data)


def test_reference_beyond_is_ten_percent_past_the_worst_value_of_each_objective():
    values = np.array([[10.0, 2.0, 1.5], [12.0, 0.5, 2.0]])
    assert reference_beyond(values, ("min", "min", "max")) == pytest.approx((13.2, 2.2, 0.9 * 1.5))
    # a safety measure whose worst is 0 (paths clear of every obstacle) still gets a box of positive size
    assert reference_beyond(np.array([[10.0, 0.0]]), ("min", "min")) == pytest.approx((11.0, 1.0))


def test_a_stated_reference_point_is_kept():
    data = {"map": {"rows": ["....", "...."]}, "task": {"start": [0.5, 0.5], "goal": [3.5, 1.5]},
            "objectives": {"reference_point": [9.0, 3.0]}}
    scenario = with_reference(scenario_from_dict(data, "x.toml", None))
    assert scenario.hv_reference() == (9.0, 3.0) and scenario.reference_source == "the scenario file"


def test_a_scenario_that_does_not_say_monotone_is_not_monotone():
    data = {"map": {"rows": ["....", "...."]}, "task": {"start": [0.5, 0.5], "goal": [3.5, 1.5]}}
    assert scenario_from_dict(data, "x.toml", None).monotone is False


# The goal sits in a box that opens to the right only; the start is left of the box. Every route goes
# round the box past the goal's x and comes back left into it: no x-monotone path exists.
POCKET = [
    ".......",
    "..@@@@.",
    "..@....",
    "..@@@@.",
    ".......",
]


def test_a_monotone_task_with_no_monotone_path_is_refused_before_the_search(tmp_path, capsys):
    scenario = tmp_path / "pocket.toml"
    rows = "[" + ", ".join(f'"{r}"' for r in POCKET) + "]"
    scenario.write_text(f'[map]\nrows = {rows}\n[task]\nstart = [0.5, 2.5]\ngoal = [3.5, 2.5]\n'
                        '[representation]\nmonotone = true\ncontrol_points = 4\n')
    assert main(["pipeline", str(scenario), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "representation.monotone" in err[0] and str(scenario) in err[0]
    assert not (tmp_path / "out" / "front.json").exists()


def test_a_monotone_lattice_goes_towards_the_goal_on_either_side():
    rows = ["......", "..@@..", "......"]
    right = {"map": {"rows": rows}, "task": {"start": [0.5, 0.5], "goal": [5.5, 2.5]},
             "representation": {"monotone": True}}
    left = {"map": {"rows": rows}, "task": {"start": [5.5, 2.5], "goal": [0.5, 0.5]},
            "representation": {"monotone": True}}
    for data, sign in ((right, 1), (left, -1)):
        plans = lattice_plans(scenario_from_dict(data, "x.toml", None))
        assert plans.polylines
        for path in plans.polylines:
            assert (sign * np.diff(path[:, 0]) >= -1e-12).all()  # x never turns back


def test_no_feasible_path_writes_the_files_and_exits_3(tmp_path, capsys):
    out = tmp_path / "out"
    code = main(["pipeline", "case_e_clutter", "--pipeline", "paper", "--generations", "20", "--out", str(out),
                 "--quiet"])
    assert code == 3
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no feasible path" in err[0]
    data = json.loads((out / "front.json").read_text())
    assert data["solutions"] and not any(s["feasible"] for s in data["solutions"])
    least = min(s["crossings"] for s in data["solutions"])
    assert least > 0 and f"crosses {least} obstacle" in err[0]
    assert (out / "front.png").exists() and (out / "report.pdf").exists()
    from pypdf import PdfReader

    first_page = PdfReader(out / "report.pdf").pages[0].extract_text()
    assert "NO FEASIBLE PATH FOUND" in first_page


def test_a_room_map_and_an_array_with_default_options_give_feasible_fronts(test_data):
    folder = test_data / "movingai"
    room = map_task(folder / "room-32-32-4.map", scen=folder / "room-32-32-4-even-10.scen", query=9)
    occupancy = np.zeros((24, 40), dtype=bool)
    occupancy[4:24, 12:15] = True  # a wall from the top with a gap at the bottom,
    occupancy[0:20, 26:29] = True  # and one from the bottom with a gap at the top: an S-shaped route
    array = hybridplan.scenario_from_array(occupancy, start=(1.5, 20.5), goal=(38.5, 2.5))
    assert not array.monotone
    for scenario in (room, array):
        front = hybridplan.plan(scenario, pop_size=40, generations=40)
        assert front.run["pipeline"] == "hybrid"
        data = json.loads(json.dumps({"scenario": front.scenario, "objectives": front.objectives,
                                      "reference_point": dict(zip(front.names, front.reference_point)),
                                      "solutions": [{"objectives": dict(zip(front.names, s.objectives)),
                                                     "feasible": s.feasible, "path": s.path.tolist()}
                                                    for s in front.solutions]}))
        _check_front(data)


def test_a_ros_map_in_the_map_frame_with_no_flags_gives_a_feasible_front(tmp_path, test_data):
    out = tmp_path / "ros"
    code = main(["pipeline", str(test_data / "ros" / "turtlebot3" / "map.yaml"), "--start=-1,-0.5", "--goal",
                 "1.5,1.2", "--frame", "map", "--pop-size", "40", "--generations", "40", "--out", str(out),
                 "--quiet", "--no-report"])
    assert code == 0
    data = json.loads((out / "front.json").read_text())
    assert data["run"]["pipeline"] == "hybrid" and data["scenario"]["representation"]["monotone"] is False
    _check_front(data, inside_the_box=False)


def test_the_paper_pipeline_and_an_explicit_seeding_keep_their_own_settings():
    paper = pipeline_options("paper")
    assert (paper.seed_with, paper.refine, paper.operators["crossover"]) == ("random", False, "uniform")
    assert pipeline_options(seed_with="random").pipeline is None
    hybrid = pipeline_options()
    assert (hybrid.pipeline, hybrid.seed_with, hybrid.refine) == ("hybrid", "rrt", True)
    with pytest.raises(InputError, match="--pipeline fancy"):
        pipeline_options("fancy")
