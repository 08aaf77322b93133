"""The refined lattice's paths for the paper's potential (seeding/fine_lattice.py): corners rounded as
worked by hand, plans that keep their margin and whose potential is the line integral of the map's field,
fits cheaper than the coarse lattice's cheapest path, members the pipeline's front covers, the largest gains
chosen as worked by hand, and a replan's fits feasible on the new map and covered by its front."""

from __future__ import annotations

import numpy as np
from helpers import movingai_scenario
from shapely.geometry import LineString, box
from shapely.ops import unary_union

import hybridplan
from hybridplan import pipeline
from hybridplan.io.scenario_file import scenario_from_dict
from hybridplan.model.metrics import hypervolume, weakly_dominated
from hybridplan.seeding.fine_lattice import (
    CORRIDOR,
    CORRIDOR_PLANS,
    MARGIN,
    MAX_REFINED_CELLS,
    FinePlans,
    MemberFitter,
    filleted,
    fine_lattice_members,
    fine_lattice_plans,
    gains_order,
    uses_fine_lattice,
)
from hybridplan.seeding.lattice_seeds import lattice_plans


def _arc_length(p: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())


def test_a_right_angle_is_rounded_by_a_quarter_circle_worked_by_hand():
    # (0,0) -> (4,0) -> (4,4), radius 1: the arc runs from (3,0) to (4,1) round the centre (3,1); the
    # path is 3 + pi/2 + 3 long, and the points between the two legs all lie on the circle
    out = filleted(np.array([[0.0, 0.0], [2.0, 0.0], [4.0, 0.0], [4.0, 4.0]]), 1.0, spacing=0.01)
    assert np.allclose(out[0], [0, 0]) and np.allclose(out[-1], [4, 4])
    inner = out[1:-1]
    assert np.allclose(np.linalg.norm(inner - [3.0, 1.0], axis=1), 1.0)
    assert np.allclose(inner[0], [3, 0]) and np.allclose(inner[-1], [4, 1])
    assert abs(_arc_length(out) - (6.0 + np.pi / 2)) < 1e-3


def test_two_corners_too_close_for_their_arcs_become_one():
    # two 45-degree turns 0.2 apart along a diagonal: arcs of radius 0.5 need 0.21 of it each side, so the
    # corners merge where the legs meet, (1, 0) -> (1, 1): one quarter circle of radius 0.5 round (0.5, 0.5)
    s = 0.2 / np.sqrt(2.0)
    path = np.array([[-3.0, 0.0], [1.0 - s, 0.0], [1.0, s], [1.0, 3.0]])
    out = filleted(path, 0.5, spacing=0.01)
    inner = out[1:-1]
    assert np.allclose(np.linalg.norm(inner - [0.5, 0.5], axis=1), 0.5)
    assert abs(_arc_length(out) - (3.5 + 2.5 + np.pi / 4)) < 1e-3


def _line_integral(path: np.ndarray, field: np.ndarray, step: float = 1e-3) -> float:
    """The cell-constant `field`'s integral along `path`, by midpoints `step` apart (independent of the
    lattice's exact move costs)."""
    total = 0.0
    for a, b in zip(path[:-1], path[1:]):
        length = float(np.linalg.norm(b - a))
        n = max(1, int(np.ceil(length / step)))
        mid = a + (b - a) * ((np.arange(n) + 0.5) / n)[:, None]
        cells = np.floor(mid).astype(int)
        total += float(field[cells[:, 1], cells[:, 0]].sum()) * length / n
    return total


def test_the_refined_plans_keep_the_margin_and_cost_the_fields_integral(test_data):
    scenario = movingai_scenario(test_data, "random-64-64-20", 95)
    assert uses_fine_lattice(scenario)
    plans = fine_lattice_plans(scenario)
    assert len(plans.polylines) >= 5
    occ = scenario.grid.occupancy
    squares = unary_union([box(i, j, i + 1, j + 1) for j, i in zip(*np.nonzero(occ))])
    for (length, potential), path in zip(plans.values, plans.polylines):
        assert np.allclose(path[0], scenario.start) and np.allclose(path[-1], scenario.goal)
        assert abs(_arc_length(path) - length) < 1e-9 * length
        assert abs(_line_integral(path, scenario.grid.potential) - potential) < 2e-3 * max(potential, 1.0)
        # a move keeps the margin (the start and goal segments join cell centres, as the coarse lattice's)
        assert LineString(path[1:-1]).distance(squares) >= MARGIN - 1e-9
    assert np.all(np.diff(plans.values[:, 0]) > 0) and np.all(np.diff(plans.values[:, 1]) < 0)


def test_the_fitted_members_are_feasible_and_cheaper_than_the_coarse_lattices_cheapest(test_data):
    # random-64-64-20: the coarse lattice's cheapest path keeps potential 8.05; a curve can cross from
    # cell to cell where the refined lattice bends, and each fit follows its plan to within a percent or two
    # (which of the plan's equal-cost zigzags the lattice's search took moves it by a few tenths of one)
    scenario = movingai_scenario(test_data, "random-64-64-20", 95)
    plans = fine_lattice_plans(scenario)
    fitter = MemberFitter(scenario)  # one plan at a time, as fine_lattice_members fits them: each fit beside its plan
    plan_costs = np.array([cost for genes, cost in zip(map(fitter.fit, plans.polylines), plans.values[:, 1])
                           if genes is not None])
    members = fine_lattice_members(scenario, plans)
    assert len(members) == len(plan_costs) >= len(plans.polylines) // 2
    rep, model = scenario.representation(), scenario.objective_model()
    metrics = model.measure_genes(rep, members)
    assert metrics.feasible.all()
    values = model.natural(metrics)
    coarse = lattice_plans(scenario)
    assert values[:, 1].min() < coarse.values[:, 1].min()
    over_plan = values[:, 1] / plan_costs
    assert np.median(over_plan) <= 1.01 and over_plan.max() <= 1.02
    assert values[:, 1].min() <= 1.015 * plans.values[:, 1].min()


def _cluttered_map() -> tuple[np.ndarray, object]:
    """A cluttered 24 x 24 map (20% obstacles) with the paper's potential, corner to corner, and a small
    search: (its occupancy, its scenario)."""
    rng = np.random.default_rng(4)
    occ = rng.random((24, 24)) < 0.2
    occ[:2, :2] = occ[-2:, -2:] = False
    rows = ["".join("@" if o else "." for o in row) for row in occ[::-1]]
    data = {"map": {"rows": rows}, "task": {"start": [0.5, 0.5], "goal": [23.5, 23.5]},
            "objectives": {"safety": "potential"}, "nsga2": {"pop_size": 24, "generations": 15}}
    return occ, scenario_from_dict(data, "t", None)


def test_the_pipelines_front_covers_the_refined_lattices_members(monkeypatch):
    # the cluttered map: the fits the front does not dominate join the descent's front, which keeps each
    # weakly dominated, as it keeps the front it came from (in the search's sampling; the front is scored at
    # the exact one, hence the slack)
    _, scenario = _cluttered_map()
    made = []  # the members the run fitted, in the front's representation (the real function, recorded)

    def recorded(fine, plans):
        members = fine_lattice_members(fine, plans)
        made.append((fine, members))
        return members

    monkeypatch.setattr(pipeline, "fine_lattice_members", recorded)
    front = pipeline.run_pipeline(scenario, pipeline.pipeline_options(seed=1, quiet=True))
    report = front.run["refinement"]["fine_lattice"]
    assert 1 <= report["members"] <= report["fitted"] <= report["paths"]
    (fine, members), = made  # every fit: those the front dominated did not join it, the others did
    assert len(members) == report["fitted"]
    assert all(len(s.control_points) - 2 == report["control_points"] == fine.control_points for s in front.solutions)
    model = fine.objective_model()
    values = model.natural(model.measure_genes(fine.representation(), members))
    final = np.array([s.objectives for s in front.solutions if s.feasible])
    assert weakly_dominated(values * (1.0 + 2e-3), final).all()


def test_corridor_plans_stay_near_their_coarse_plan_and_fill_the_concave_stretch(test_data):
    # random-64-64-20: the supported points skip the concave stretch of lengths 76.5-79.5; the coarse
    # plans refined within CORRIDOR cells of themselves keep to their route and add paths there
    scenario = movingai_scenario(test_data, "random-64-64-20", 95)
    coarse = lattice_plans(scenario)
    supported = fine_lattice_plans(scenario)
    both = fine_lattice_plans(scenario, coarse)
    assert len(both.polylines) > len(supported.polylines)
    chosen = [coarse.polylines[k] for k in coarse.spread(CORRIDOR_PLANS)]
    added = [p for p in both.polylines
             if not any(p.shape == q.shape and np.allclose(p, q) for q in supported.polylines)]
    for path in added:  # each within the corridor of one of the coarse plans
        assert min(LineString(path).hausdorff_distance(LineString(q)) for q in chosen) <= CORRIDOR + 0.5
    # the concave stretch: a corridor path cheaper than any supported one of at most its length
    inside = [(length, p) for length, p in both.values if 76.5 <= length <= 79.5]
    assert any(p < supported.values[supported.values[:, 0] <= length, 1].min() for length, p in inside)


def test_the_largest_gains_are_chosen_one_by_one_as_worked_by_hand():
    # front (0, 2), (2, 0) at reference (3, 3): (1, 1) adds the square [1, 2] x [1, 2], 1; (0.5, 1.5) adds
    # 1.5 x 0.5 = 0.75 alone, and 0.5 x 0.5 = 0.25 once (1, 1) is in; (2.5, 2.5) is dominated and adds nothing
    plans = FinePlans(np.array([[0.5, 1.5], [1.0, 1.0], [2.5, 2.5]]), tuple(np.full((2, 2), k) for k in range(3)),
                      0, 0.0)
    front, reference = np.array([[0.0, 2.0], [2.0, 0.0]]), np.array([3.0, 3.0])
    assert gains_order(plans, front, reference, 1) == [1]
    every = gains_order(plans, front, reference, 3)
    assert every == [1, 0]  # (1, 1) first, then (0.5, 1.5); the dominated one never
    chosen = plans.subset(every)
    assert np.array_equal(chosen.polylines[0], plans.polylines[1])
    gained = hypervolume(np.vstack([front, chosen.values]), reference) - hypervolume(front, reference)
    assert abs(gained - 1.25) < 1e-12


def _blocked_cluttered_map():
    """The cluttered map's front (seed 1) and the map with a 3 x 3 block on the middle of its shortest path."""
    occ, scenario = _cluttered_map()
    base = pipeline.run_pipeline(scenario, pipeline.pipeline_options(seed=1, quiet=True))
    middle = base.solutions[0].path[len(base.solutions[0].path) // 2]
    changed = occ.copy()
    i, j = int(middle[0]), int(middle[1])
    changed[j - 1:j + 2, i - 1:i + 2] = True
    return base, changed


def test_a_replan_fits_the_refined_lattices_paths_round_the_new_routes(monkeypatch):
    # the cluttered map, a 3 x 3 block on the middle of the front's shortest path: the replan fits at most
    # REPLAN_FINE_LATTICE_PLANS of the refined lattice's corridor paths, its fits are feasible on the new
    # map as written, and the replanned front keeps each weakly dominated (all made here, where they are
    # recorded: no process beside)
    from hybridplan import replan_ahead, replanning

    base, changed = _blocked_cluttered_map()
    made = []

    def recorded(fitter, polyline):
        genes = real_fit(fitter, polyline)
        made.append((fitter, genes))
        return genes

    real_fit = MemberFitter.fit
    monkeypatch.setattr(replan_ahead, "can_fork_beside", lambda: False)
    monkeypatch.setattr(MemberFitter, "fit", recorded)
    front = hybridplan.replan(base, changed, seed=1, quiet=True)
    report = front.run["replan"]["budget"]["fine_lattice"]
    members = np.array([genes for _, genes in made if genes is not None])
    assert 1 <= report["feasible"] == len(members) <= report["fitted"] == len(made)
    assert report["fitted"] <= min(report["paths"], replanning.REPLAN_FINE_LATTICE_PLANS)
    assert report["fitted_beside"] == 0
    fine = made[0][0].scenario  # the new map, at the front's count
    model = fine.objective_model()
    metrics = model.measure_genes(fine.representation(), members)
    assert metrics.feasible.all()
    for genes in members:  # as written, on the new map
        assert model.certify(fine.representation().polyline(genes))
    final = np.array([s.objectives for s in front.solutions if s.feasible])
    assert weakly_dominated(model.natural(metrics) * (1.0 + 2e-3), final).all()


def test_a_replans_refined_lattice_paths_made_beside_its_search_give_the_front_made_here(monkeypatch):
    # the same change replanned with the fine work in the process beside (replan_ahead.WorkAhead) and all of it
    # here: the same front to the bit
    from hybridplan import replan_ahead

    base, changed = _blocked_cluttered_map()
    beside = hybridplan.replan(base, changed, seed=1, quiet=True)
    assert beside.run["replan"]["budget"]["fine_lattice"]["searches"] > 0  # the premise: corridor work, a process
    monkeypatch.setattr(replan_ahead, "can_fork_beside", lambda: False)
    here = hybridplan.replan(base, changed, seed=1, quiet=True)
    assert here.run["replan"]["budget"]["fine_lattice"]["fitted_beside"] == 0
    assert len(beside.solutions) == len(here.solutions)
    for a, b in zip(beside.solutions, here.solutions):
        assert np.array_equal(a.control_points, b.control_points) and a.objectives == b.objectives


def test_a_map_past_the_refined_lattices_size_is_not_refined():
    # 181 x 181 cells refined 3 x 3 are 294849, more than MAX_REFINED_CELLS (262144): no lattice is built
    size = int(np.ceil(np.sqrt(MAX_REFINED_CELLS / 9))) + 10
    rows = ["." * size] * size
    data = {"map": {"rows": rows}, "task": {"start": [0.5, 0.5], "goal": [size - 0.5, size - 0.5]},
            "objectives": {"safety": "potential"}}
    assert fine_lattice_plans(scenario_from_dict(data, "t", None)) is None
