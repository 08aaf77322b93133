"""The lattice seeding source and "auto" control points: seeds feasible and in their class, checked by
fine sampling; counts on maps whose answer is known; the seeding names through the pipeline."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
from helpers import independent_crossings

from hybridplan import cli
from hybridplan.io.scenario_file import load_scenario, scenario_from_dict
from hybridplan.model.metrics import non_dominated
from hybridplan.pipeline import SEEDERS, PipelineOptions, run_pipeline, seed_sources
from hybridplan.seeding import sizing
from hybridplan.seeding.homotopy import representative_points, signature
from hybridplan.seeding.lattice_seeds import lattice_plans
from hybridplan.seeding.sizing import size_representation
from hybridplan.seeding.stage import SeedOptions, seeded_population


def _scenario(rows, start, goal, **representation):
    data = {"map": {"rows": rows}, "task": {"start": list(start), "goal": list(goal)},
            "representation": {"kind": "bspline", "monotone": False, **representation},
            "nsga2": {"pop_size": 20, "generations": 10}}
    return scenario_from_dict(data, "t", None)


def _serpentine(passes: int) -> list[str]:
    """A 21-wide map whose walls leave a gap at alternate ends: a route from the bottom to the top
    crosses the middle column once per pass."""
    rows = []
    for k in range(passes):
        rows += ["." * 21] * 2
        if k < passes - 1:
            rows.append("@" * 18 + "..." if k % 2 == 0 else "..." + "@" * 18)
    return rows[::-1]  # top row first


@pytest.mark.parametrize("case", ["case_b", "case_c"])
def test_every_lattice_seed_is_feasible_and_in_its_plans_class(case):
    scen = load_scenario(case)
    plans = lattice_plans(scen)
    genes, sources, report, _ = seeded_population(scen, None, scen.pop_size, np.random.default_rng(1), 1,
                                                  SeedOptions(lattice_members=12), lattice=plans)
    lattice = report.lattice
    assert lattice["members_fitted"] == min(12, len(plans.polylines))
    seeds = [g for g, s in zip(genes, sources) if s == "seed:lattice"]
    assert len(seeds) == lattice["kept"] >= lattice["members_fitted"] // 2
    rep = scen.representation()
    centres = representative_points(scen.grid)
    classes = {signature(p, centres) for p in plans.polylines}
    for g in seeds:
        path = rep.dense_path(g, 0.01)
        assert independent_crossings(path, scen.grid.occupancy) == 0
        assert path.min() >= 0.0 and path[:, 0].max() <= scen.width and path[:, 1].max() <= scen.height
        assert signature(path, centres) in classes
    assert all(s in ("seed:lattice", "perturbed:lattice", "random") for s in sources)


def test_lattice_plans_are_exactly_scored_and_non_dominated():
    scen = load_scenario("case_b")
    plans = lattice_plans(scen)
    assert plans.method == "exact" and len(plans.polylines) > 10
    model = scen.objective_model()
    for path, value in zip(plans.polylines, plans.values):
        metrics = model.measure_paths(path[None])
        assert metrics.feasible[0] and np.allclose(model.natural(metrics)[0], value)
        assert np.all(np.diff(path[:, 0]) >= 0.0)  # case_b decodes x-monotone: so is its lattice
    assert len(non_dominated(plans.values)) == len(plans.values)
    assert np.all(np.diff(plans.values[:, 0]) > 0)
    chosen = plans.spread(5)
    assert chosen[0] == 0 and chosen[-1] == len(plans.polylines) - 1 and len(set(chosen)) == 5


def test_auto_on_an_empty_map_takes_the_first_count():
    # the front is one straight lattice path along a row, which a curve of any count follows exactly
    scen = _scenario(["." * 12] * 3, (0.5, 1.5), (11.5, 1.5), control_points="auto")
    sized = size_representation(scen, lattice_plans(scen))
    assert sized.control_points == sizing.AUTO_LADDER[0]
    assert sized.representation_choice["tried"][0]["deviation"] <= 0.05  # the two samplings, 0.05 apart


def test_auto_on_a_serpentine_needs_more_control_points_than_its_turns_allow():
    # Seven passes cross the middle column seven times. A B-spline crosses a line no more often than its
    # control polygon does (variation diminishing), and with n free points the polygon has n + 1
    # segments: at least 6 free control points are needed.
    scen = _scenario(_serpentine(7), (0.5, 0.5), (20.5, 19.5), control_points="auto")
    sized = size_representation(scen, lattice_plans(scen))
    assert sized.control_points >= 6
    choice = sized.representation_choice
    assert choice["chosen"] == sized.control_points and "smallest count" in choice["reason"]
    assert choice["tried"][-1]["deviation"] <= sizing.DEVIATION < choice["tried"][-2]["deviation"]


def test_auto_says_when_the_cap_binds(monkeypatch):
    monkeypatch.setattr(sizing, "AUTO_LADDER", (4,))
    scen = _scenario(_serpentine(7), (0.5, 0.5), (20.5, 19.5), control_points="auto")
    sized = size_representation(scen, lattice_plans(scen))
    assert sized.control_points == 4 and sized.representation_choice["reason"].startswith("the cap")


def test_auto_on_a_long_route_takes_the_cap_at_once_only_where_the_climb_ends_there(monkeypatch):
    """With the cap tried first (every route counted long), a cap that clearly fails is taken without the
    climb, and the climb (no route long) ends at the same count; a cap that follows the plans leaves the climb
    to find the smallest count, the very one it finds without the probe."""
    scen = _scenario(_serpentine(7), (0.5, 0.5), (20.5, 19.5), control_points="auto")
    plans = lattice_plans(scen)
    monkeypatch.setattr(sizing, "AUTO_LADDER", (4, 5))  # the serpentine needs 6 or more
    monkeypatch.setattr(sizing, "CAP_FIRST_ROUTE", 0.0)
    probed = size_representation(scen, plans).representation_choice
    monkeypatch.setattr(sizing, "CAP_FIRST_ROUTE", np.inf)
    climbed = size_representation(scen, plans).representation_choice
    assert probed["chosen"] == climbed["chosen"] == 5
    assert [t["control_points"] for t in probed["tried"]] == [5] and probed["tried"][0]["deviation"] > 0.6
    assert [t["control_points"] for t in climbed["tried"]] == [4, 5] and "tried first" in probed["reason"]

    monkeypatch.setattr(sizing, "AUTO_LADDER", (4, 8, 64))  # 8 strays 4.3 cells, 64 0.23
    monkeypatch.setattr(sizing, "CAP_FIRST_ROUTE", 0.0)
    probed = size_representation(scen, plans).representation_choice
    monkeypatch.setattr(sizing, "CAP_FIRST_ROUTE", np.inf)
    climbed = size_representation(scen, plans).representation_choice
    assert probed == {**climbed, "seconds": probed["seconds"]} and probed["chosen"] == 64


def test_auto_for_a_y_of_x_curve_stops_at_one_waypoint_per_cell_of_x():
    """case_a's y(x) curve cannot follow its lattice paths' vertical moves within DEVIATION at any count, so
    its ladder ends at the largest count no greater than the task's x extent (15 cells: 12), and says so."""
    scen = replace(load_scenario("case_a"), control_points="auto")
    assert scen.kind == "ppspline" and scen.monotone
    sized = size_representation(scen, lattice_plans(scen))
    extent = abs(scen.goal[0] - scen.start[0])
    below = [c for c in sizing.AUTO_LADDER if c <= extent]
    choice = sized.representation_choice
    assert sized.control_points == below[-1] == 12
    assert [t["control_points"] for t in choice["tried"]] == below
    assert all(t["deviation"] > sizing.DEVIATION for t in choice["tried"])
    assert choice["reason"].startswith("the cap for a y(x) curve")
    # a parametric curve on the same map keeps the whole ladder
    assert sizing._ladder(replace(scen, kind="bspline"))[0] == sizing.AUTO_LADDER


def test_seeding_names_choose_the_sources():
    assert seed_sources("rrt") == ("rrt", True)
    assert seed_sources("rrt-only") == ("rrt", False)
    assert seed_sources("lattice") == (None, True)
    assert seed_sources("random") == (None, False)
    assert tuple(cli.SEED_WITH) == SEEDERS  # the command line offers exactly the pipeline's names


def test_pipeline_records_the_lattice_stage_and_the_auto_choice(tmp_path):
    scen = replace(load_scenario("case_b"), control_points="auto")
    front = run_pipeline(scen, PipelineOptions(seed_with="lattice", refine=False, pop_size=40, generations=20))
    rep = front.scenario["representation"]
    assert rep["control_points"] == rep["auto"]["chosen"] in sizing.AUTO_LADDER
    assert front.run["seeding"]["lattice"]["front"] == "exact"
    assert {s.source for s in front.solutions} <= {"nsga2", "seed:lattice", "perturbed:lattice", "random"}
    assert len(front.solutions[0].control_points) == rep["control_points"] + 2
    only = run_pipeline(load_scenario("case_a"), PipelineOptions(seed_with="rrt-only", pop_size=20, generations=5))
    assert only.run["seeding"]["lattice"] is None
    # the CLI writes the choice into front.json
    out = tmp_path / "out"
    assert cli.main(["pipeline", "case_a", "--seed-with", "lattice", "--generations", "5", "--out", str(out),
                     "--no-report", "--quiet"]) == 0
    data = json.loads((out / "front.json").read_text())
    assert data["run"]["seeding"]["lattice"]["members_fitted"] > 0


def test_ablation_arms_take_the_seeding_names():
    from hybridplan.study.ablation import parse_arms

    arms = parse_arms("random,rrt-only,lattice,rrt,rrt-only+refine")
    assert [(a.seed_with, a.refine) for a in arms] == [("random", False), ("rrt-only", False), ("lattice", False),
                                                        ("rrt", False), ("rrt-only", True)]
