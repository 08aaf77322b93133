"""The OMPL seeding stage: homotopy signatures, real planners on real maps, seeded populations."""

from __future__ import annotations

import itertools
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import independent_crossings, movingai_scenario

from hybridplan.io.maps import load_map, load_scen, rows_to_occupancy
from hybridplan.io.scenario_file import load_scenario
from hybridplan.model.grid import Grid
from hybridplan.pipeline import PipelineOptions, random_population, run_pipeline
from hybridplan.seeding.homotopy import representative_points, signature, winding_numbers
from hybridplan.seeding.planners import PLANNERS, plan_once
from hybridplan.seeding.stage import SeedOptions, seeded_population

# One 3 x 3 obstacle in the middle of a 9 x 9 map, a second one at the top right.
BLOCK = Grid(rows_to_occupancy([
    "......@@.", "......@@.", ".........", "...@@@...", "...@@@...", "...@@@...", ".........", ".........",
    ".........",
], "block"))


def test_paths_past_an_obstacle_on_different_sides_differ_and_same_side_agree():
    centres = representative_points(BLOCK)
    assert len(centres) == 2
    labels, _ = BLOCK.obstacle_components
    assert [labels[int(y), int(x)] for x, y in centres.points] == [1, 2]  # each inside its own component
    # the middle block's centre cell
    assert tuple(centres.points[0]) == (4.5, 4.5) or tuple(centres.points[1]) == (4.5, 4.5)
    start, goal = (0.5, 4.5), (8.5, 4.5)
    above = np.array([start, (4.5, 7.0), goal])
    above_other = np.array([start, (2.0, 6.5), (6.0, 7.2), goal])
    below = np.array([start, (4.5, 2.0), goal])
    assert signature(above, centres) == signature(above_other, centres)
    assert signature(above, centres) != signature(below, centres)
    # A path that loops once around the middle obstacle differs from one that does not.
    loop = np.array([start, (4.5, 7.0), (7.0, 4.5), (4.5, 2.0), (2.0, 4.5), (4.5, 7.0), goal])
    assert signature(loop, centres) != signature(above, centres)
    assert signature(loop, centres) != signature(below, centres)


@pytest.mark.parametrize("planner", PLANNERS)
@pytest.mark.parametrize("case", ["case_a", "case_b", "case_c", "case_d", "case_e"])
def test_each_planner_finds_a_collision_free_path_on_every_paper_case(planner, case):
    s = load_scenario(case)
    path = plan_once(s.grid, s.start, s.goal, planner, seed=3)
    assert path is not None
    assert np.allclose(path[0], s.start) and np.allclose(path[-1], s.goal)
    assert independent_crossings(path, s.grid.occupancy) == 0
    assert path.min() >= 0 and path[:, 0].max() <= s.width and path[:, 1].max() <= s.height


@pytest.mark.slow
@pytest.mark.parametrize("planner", PLANNERS)
@pytest.mark.parametrize("name", ["maze-32-32-2", "room-32-32-4", "random-64-64-20"])
def test_each_planner_solves_moving_ai_queries(test_data, planner, name):
    grid = Grid(load_map(test_data / "movingai" / f"{name}.map").occupancy)
    queries = [q for q in load_scen(next((test_data / "movingai").glob(f"{name}-*.scen")))
               if grid.connected(q.start, q.goal)][:2]
    assert queries
    for q in queries:
        path = plan_once(grid, q.start, q.goal, planner, seed=11)
        assert path is not None, (name, q)
        assert independent_crossings(path, grid.occupancy) == 0
        # Against the benchmark's own optimum (8-connected between cell centres, no corner cutting). Below:
        # a grid path may not pass an obstacle's corner diagonally (two straight moves for one diagonal, a
        # factor sqrt 2) and the octile metric overestimates a straight line by up to 8.2%, so no path is
        # shorter than 1 / (1.082 sqrt 2) = 0.65 of it (room-32-32-4's first query: 0.74); a shortcut
        # through a wall is (0.24 on maze-32-32-2's). Above: one RRT plan may take a longer homotopy class
        # (1.74 on random-64-64-20), so the bound is loose.
        length = np.sqrt((np.diff(path, axis=0) ** 2).sum(axis=1)).sum()
        assert 0.65 * q.optimal_length <= length <= 2.0 * q.optimal_length, (name, q, length)


@pytest.mark.parametrize("planner", PLANNERS)
def test_same_seed_same_plan(planner):
    s = load_scenario("case_b")
    a = plan_once(s.grid, s.start, s.goal, planner, seed=5)
    b = plan_once(s.grid, s.start, s.goal, planner, seed=5)
    assert np.array_equal(a, b)


def test_seeded_case_e_clutter_population_is_more_feasible_than_random():
    s = load_scenario("case_e_clutter")
    rep, model = s.representation(), s.objective_model()
    opts = SeedOptions(classes=6, tries=12)
    genes, sources, report, classes = seeded_population(s, "rrt", 200, np.random.default_rng(2), 2, opts)
    seeded = model.measure_genes(rep, genes).feasible.sum()
    random = model.measure_genes(rep, random_population(s, 200, np.random.default_rng(2)).genes).feasible.sum()
    assert random == 0  # the walls defeat random paths
    assert seeded > random
    assert report.classes_found >= 2 and report.seeds_feasible >= 1
    assert sources.count("seed:rrt") == report.seeds
    assert len(genes) == 200 and sources.count("random") == 100
    # Classes are named by the length of their plans: H1 is the class of the shortest plan. The plans are
    # made again (the same derived seeds) and measured here by hand.
    plans = [plan_once(s.grid, s.start, s.goal, "rrt", 2 * 1009 + k) for k in range(report.tries)]
    plans = [p for p in plans if p is not None]
    shortest = min(plans, key=lambda p: np.linalg.norm(np.diff(p, axis=0), axis=1).sum())
    assert classes.labels[signature(shortest, representative_points(s.grid))] == "H1"


def test_seeded_pipeline_reports_classes_and_sources_and_repeats():
    s = load_scenario("case_b")
    opts = PipelineOptions(seed_with="rrtconnect", seed=4, pop_size=30, generations=5,
                           seeding=SeedOptions(classes=4, tries=8))
    a = run_pipeline(s, opts)
    b = run_pipeline(s, opts)
    assert np.array_equal(a.values, b.values)
    assert a.run["seeding"]["planner"] == "rrtconnect" and a.run["seeding"]["classes_found"] >= 2
    assert all(sol.homotopy and sol.homotopy.startswith("H") for sol in a.solutions)
    assert set(a.run["homotopy_classes_on_front"]) == {sol.homotopy for sol in a.solutions}
    assert {sol.source.split(":")[0] for sol in a.solutions} <= {"seed", "perturbed", "nsga2", "random"}


def test_cli_seeded_refined_run_prints_no_ompl_leaks_and_no_ipopt_logs(tmp_path):
    command = Path(sys.executable).parent / "hybridplan"  # the installed console script
    proc = subprocess.run(
        [str(command), "pipeline", "case_a", "--seed-with", "prm", "--generations", "3", "--refine",
         "--seed-classes", "2", "--out", str(tmp_path / "out"), "--no-report", "--quiet"],
        capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "leak" not in proc.stderr.lower() and proc.stderr.strip() == ""
    assert "Ipopt" not in proc.stdout and "EXIT:" not in proc.stdout and proc.stdout.strip() == ""  # no solver logs
    assert (tmp_path / "out" / "front.json").exists()


def _angle_winding(path: np.ndarray, point: np.ndarray) -> int:
    """The winding number of `path` closed by the straight line back to its start around `point`, summed
    from the angles of points 0.01 apart along it: an independent count."""
    loop = np.vstack([path, path[:1]])
    pts = [a + t * (b - a) for a, b in zip(loop[:-1], loop[1:])
           for t in np.linspace(0.0, 1.0, max(2, int(np.linalg.norm(b - a) / 0.01)), endpoint=False)]
    rel = np.array(pts + [loop[-1]]) - point
    step = np.diff(np.arctan2(rel[:, 1], rel[:, 0]))
    return int(np.rint(((step + np.pi) % (2 * np.pi) - np.pi).sum() / (2 * np.pi)))


@pytest.mark.parametrize("seed", range(6))
def test_counted_winding_numbers_equal_the_summed_angles(seed):
    """The signature counts ray crossings per column; every winding number must equal the one summed
    from angles, for wild random polylines (loops, backtracking) around the components of a random map."""
    rng = np.random.default_rng(seed)
    grid = Grid(rng.random((20, 24)) < 0.12)
    centres = representative_points(grid)
    path = np.vstack([[0.3, 0.2], rng.random((12, 2)) * [24, 20], [23.7, 19.6]])
    expected = [_angle_winding(path, p) for p in centres.points]
    assert list(winding_numbers(path, centres)) == expected
    assert any(expected)  # the random loop does wind round something


class _SlowClock:
    """time.perf_counter of a machine far slower than this one: every reading is `step` seconds later."""

    def __init__(self, step: float):
        self.now, self.step = 0.0, step

    def __call__(self) -> float:
        self.now += self.step
        return self.now


def test_planning_stops_on_counts_so_a_slow_machine_gives_the_same_plans(monkeypatch):
    """On a machine where every planner iteration takes 0.02 s (a plan of 300 iterations, 6 s), the same seed
    gives the same plans and stops at the same count: the iteration budget, not the clock, decides. (With
    the 5 s per-plan cap that stopped plans before, the slow machine's longer plans failed.) A tight budget
    is kept: every plan is cut at what remains of it."""
    import time

    import hybridplan.seeding.stage as stage
    from hybridplan.progress import Progress

    s = load_scenario("case_b")
    centres = representative_points(s.grid)
    options = SeedOptions(classes=8, tries=12, iterations=4000, seconds=1e9)

    def plans():
        classes, planning = stage.find_classes(s, "rrt", options, 4, centres, Progress("seeding", 12, quiet=True))
        return [(c.signature, c.polyline.tolist()) for c in classes], planning

    fast = plans()
    monkeypatch.setattr(time, "perf_counter", _SlowClock(0.02))  # the planners' and the stage's clock
    slow = plans()
    assert slow == fast
    classes, planning = fast
    assert planning.stopped_by in ("iterations", "classes", "tries") and planning.tries >= 2 and classes
    # each plan stops one call past its share, so the total is within one call a plan of the budget
    assert planning.iterations <= options.iterations + planning.tries
    tight = SeedOptions(classes=8, tries=12, iterations=300, seconds=1e9)
    _, cut = stage.find_classes(s, "rrt", tight, 4, centres, Progress("seeding", 12, quiet=True))
    assert cut.stopped_by == "iterations" and 300 <= cut.iterations <= 300 + cut.tries


def test_the_time_guard_stops_planning_and_says_so(monkeypatch):
    """A machine so slow that an iteration takes a second: the 30 s guard ends planning, and says so."""
    import time

    import hybridplan.seeding.stage as stage
    from hybridplan.progress import Progress

    s = load_scenario("case_b")
    monkeypatch.setattr(time, "perf_counter", _SlowClock(1.0))
    _, planning = stage.find_classes(s, "rrt", SeedOptions(seconds=30.0), 4, representative_points(s.grid),
                                     Progress("seeding", 24, quiet=True))
    assert planning.stopped_by == "time guard" and planning.iterations < 60


def test_large_refits_by_sparse_steps_make_the_same_plans_feasible(monkeypatch):
    """The obstacle-aware refit takes LSMR steps on a sparse Jacobian above SPARSE_REFIT_ABOVE (large maps):
    forced on case_e's lattice members, it keeps as many feasible and in their class as the SVD's steps, and
    every one it keeps is clear of obstacles by an independent check of the curve."""
    import hybridplan.seeding.stage as stage
    from hybridplan.seeding.lattice_seeds import lattice_plans

    scen = load_scenario("case_e")
    plans, rep = lattice_plans(scen), scen.representation()
    _, dense = stage.fit_lattice(scen, plans, 24)
    monkeypatch.setattr(stage, "SPARSE_REFIT_ABOVE", 0.0)
    _, sparse = stage.fit_lattice(scen, plans, 24)
    assert sum(s.retries > 0 for s in sparse) >= 5  # the refit ran
    kept = [s for s in sparse if s.feasible and s.same_class]
    assert len(kept) == sum(s.feasible and s.same_class for s in dense)
    for s in kept:
        assert independent_crossings(rep.dense_path(s.genes, 0.01), scen.grid.occupancy) == 0


def test_banded_refits_make_the_same_plans_feasible(monkeypatch):
    """RefitSteps("banded") (a replan's refits: Gauss-Newton steps solved on the band of J'J) on case_e's
    lattice members: its refits run (counted), and they keep as many fits feasible and in their class as
    scipy's trf, each clear of obstacles by an independent check of the curve; so does the stopping rule in
    cells that the replan's fits at the front's count use, and so do both with J'J formed from the sparse
    Jacobian (above SPARSE_BANDED_ABOVE: long routes at many control points)."""
    import hybridplan.seeding.stage as stage
    from hybridplan.seeding.lattice_seeds import lattice_plans

    scen = load_scenario("case_e")
    plans, rep = lattice_plans(scen), scen.representation()
    _, trf = stage.fit_lattice(scen, plans, 24)
    calls = []
    solve = stage.least_squares_in_box
    monkeypatch.setattr(stage, "least_squares_in_box", lambda *a, **k: calls.append(1) or solve(*a, **k))
    solvers = (stage.RefitSteps("banded"), stage.RefitSteps("banded", step_cells=0.03))
    for steps, sparse_above in itertools.product(solvers, (np.inf, 0.0)):
        monkeypatch.setattr(stage, "SPARSE_BANDED_ABOVE", sparse_above)
        calls.clear()
        _, banded = stage.fit_lattice(scen, plans, 24, refit_steps=steps)
        assert len(calls) >= 5  # the refits took the banded steps
        kept = [s for s in banded if s.feasible and s.same_class]
        assert len(kept) == sum(s.feasible and s.same_class for s in trf)
        for s in kept:
            assert independent_crossings(rep.dense_path(s.genes, 0.01), scen.grid.occupancy) == 0


def test_a_replans_tightened_lattice_fits_hold_the_bound_stay_in_class_and_leave_the_fits_as_they_were(test_data):
    """SeedOptions.tighten (a replan's fits): a fit that ends clear of obstacles but turning tighter than the
    default half-cell bound is fitted once more to its own curve, aimed inside the bound, and that refit joins
    the population beside it. On a 64 x 64 map of scattered cells most lattice fits are such fits."""
    from hybridplan.seeding.lattice_seeds import lattice_plans
    from hybridplan.seeding.stage import fit_lattice

    scen = movingai_scenario(test_data, "random-64-64-20", 48)
    rep, model = scen.representation(), scen.objective_model()
    plans = lattice_plans(scen)
    chosen, plain = fit_lattice(scen, plans, 24, rounds=4)
    _, tight = fit_lattice(scen, plans, 24, rounds=4, tighten=True)
    centres = representative_points(scen.grid)
    assert sum(s.turns_too_tight for s in plain) >= 8  # the premise: many fits turn too tight
    assert sum(s.tightened is not None for s in tight) >= 5
    bound = model.max_curvature
    for plan, before, after in zip(chosen, plain, tight):
        assert np.array_equal(before.genes, after.genes) and before.feasible == after.feasible  # the fit stays
        if after.tightened is None:
            continue
        assert before.turns_too_tight and before.same_class  # only such fits are tightened
        # checked independently: the exact curvature, the written path's cells, its class
        assert rep.max_curvature(after.tightened[None])[0] <= bound
        path = rep.polyline(after.tightened)
        assert independent_crossings(path, scen.grid.occupancy) == 0 and model.certify(path)
        assert signature(path, centres) == plan.signature
        # it follows the fit it tightened: its length within 3% of that fit's
        lengths = model.measure_genes(rep, np.array([after.genes, after.tightened])).length
        assert abs(lengths[1] / lengths[0] - 1.0) < 0.03
