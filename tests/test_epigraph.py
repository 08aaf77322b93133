"""The clearance's epigraph NLPs (hybridplan/refine/epigraph.py), and what the pipeline does with them and with
the limit: the safe end at the limit, the reference point at the vehicle's radius. Every clearance and length
here is measured independently (shapely on a fine sampling of the curve; the scipy curve of helpers.py)."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest
import shapely
from helpers import movingai_scenario, scipy_curve, scipy_signed_curvature

import hybridplan.refine.epigraph as epigraph
from hybridplan.io.scenario_file import scenario_from_dict
from hybridplan.model.curves.fitting import FIT_ROUNDS
from hybridplan.pipeline import pipeline_options, run_pipeline, with_reference
from hybridplan.refine.epigraph import ClearanceNLP
from hybridplan.seeding.limit import limit_plans


def test_clearance_of_points_is_point_clearance():
    """The NLP's samples are measured by clearance.clearance_of_points: each point's exact clearance."""
    from hybridplan.model.clearance import clearance_of_points, point_clearance
    from hybridplan.model.grid import Grid

    rng = np.random.default_rng(3)
    for fraction in (0.02, 0.2, 0.5):
        grid = Grid(rng.random((30, 45)) < fraction)
        points = rng.random((500, 2)) * [45, 30]
        expected = [point_clearance(grid.occupancy, grid.centre_distance, x, y, 1e3) for x, y in points]
        assert np.array_equal(clearance_of_points(grid.occupancy, grid.centre_distance, points), expected)


def _rows() -> list[str]:
    """20 x 10 cells with a 3 x 3 block, [8, 11] x [3, 6]: a route from the left to the right goes round it."""
    rows = [["."] * 20 for _ in range(10)]
    for j in range(3, 6):
        for i in range(8, 11):
            rows[9 - j][i] = "@"
    return ["".join(r) for r in rows]


def _scenario(**objectives):
    data = {"map": {"rows": _rows()}, "task": {"start": [2.5, 5.0], "goal": [17.5, 5.0]},
            "objectives": {"safety": "clearance", **objectives},
            "representation": {"kind": "bspline", "control_points": 12, "monotone": False},
            "nsga2": {"pop_size": 30, "generations": 30}}
    return scenario_from_dict(data, "test", None)


def _measured(scenario, genes) -> tuple[float, float]:
    """(length, clearance) of the curve of `genes`, from the scipy curve alone: its chord length on 20,001
    points, and shapely's distance from that polyline to the block and to the map's edge."""
    rep = scenario.representation()
    curve = scipy_curve("bspline", False, rep.control_points(genes[None])[0])
    line = shapely.linestrings(curve)
    block = shapely.box(8, 3, 11, 6)
    edge = min(curve[:, 0].min(), 20 - curve[:, 0].max(), curve[:, 1].min(), 10 - curve[:, 1].max())
    return float(np.linalg.norm(np.diff(curve, axis=0), axis=1).sum()), min(float(shapely.distance(line, block)), edge)


def _close_above(scenario) -> np.ndarray:
    """Genes of a curve that passes the block's top 0.1 cell above it."""
    rep = scenario.representation()
    return rep.fit(np.array([[2.5, 5.0], [7.0, 6.1], [8.0, 6.1], [11.0, 6.1], [12.0, 6.1], [17.5, 5.0]]))


GAP = 0.003  # how near the straight curves below pass the corner (11, 6)
NEAREST = np.array([11.0, 6.0]) + GAP / math.sqrt(2.0)  # their nearest point to it
ALONG = np.array([1.0, -1.0]) / math.sqrt(2.0)  # their heading


def _past_the_corner(shift: float = 0.0) -> tuple[ClearanceNLP, np.ndarray]:
    """The NLP of a 20 x 10 map with one square, [10, 11] x [5, 6], and the control points of a straight curve
    past its corner (11, 6), 6 free points fitted to its ends: from 4 cells before NEAREST to 4.1 after, heading
    ALONG, slid `shift` along itself."""
    start, goal = NEAREST - (4.0 - shift) * ALONG, NEAREST + (4.1 + shift) * ALONG
    rows = ["." * 20 for _ in range(10)]
    rows[9 - 5] = "." * 10 + "@" + "." * 9
    scenario = scenario_from_dict({"map": {"rows": rows}, "task": {"start": list(start), "goal": list(goal)},
                                   "objectives": {"safety": "clearance"},
                                   "representation": {"kind": "bspline", "control_points": 6}}, "test", None)
    rep = scenario.representation()
    return ClearanceNLP(scenario.grid, rep), rep.control_points(rep.fit(np.array([start, goal]))[None])[0]


def test_the_shorter_steps_samples_hold_the_nearest_point_to_a_corner():
    """A straight curve passes the corner (11, 6) of a lone square [10, 11] x [5, 6] at 0.003 cell, heading
    (1, -1): its distance to the corner grows about as fast as the distance along it, so samples 0.05 cell
    apart miss its nearest point by up to 0.025 cell. The samples of a shorter step that holds less than half
    their spacing (`nearest`) add each local minimum's exact nearest point: their least clearance is 0.003, by
    hand, at the point 0.003 / sqrt 2 up and right of the corner."""
    nlp, ctrl = _past_the_corner()
    _, _, plain_points, plain = nlp.samples(ctrl)
    _, _, points, clearance = nlp.samples(ctrl, nearest=True)
    off = plain_points - ctrl[0]
    assert np.abs(off[:, 0] * ALONG[1] - off[:, 1] * ALONG[0]).max() < 1e-9  # the curve is the straight line
    assert plain.min() > 5.0 * GAP  # the premise: the samples alone miss the nearest point (they keep 0.019)
    assert clearance.min() == pytest.approx(GAP, abs=1e-7)
    assert points[np.argmin(clearance)] == pytest.approx(NEAREST, abs=1e-4)
    assert len(points) > len(plain) and np.isin(plain, clearance).all()  # the samples themselves stay


def test_the_nearest_point_is_found_in_the_span_before_a_minimum_at_a_spans_first_sample():
    """The curve of the test above slid along itself until its nearest point to the corner lies a quarter of a
    sample step before a span's end: the samples' least clearance is then the next span's first sample, and the
    curve comes nearest in the span before it. The nearest points are still found there: 0.003 cell, by hand."""
    nlp, ctrl = _past_the_corner()
    span, tau, points, _ = nlp.samples(ctrl)
    firsts = np.flatnonzero((tau == 0.0) & (span > 0))
    k = firsts[np.argmin(np.abs((points[firsts] - NEAREST) @ ALONG))]  # the span start nearest the corner
    step = float(np.linalg.norm(points[k] - points[k - 1]))
    # slid so that the span's start lies step / 4 past the nearest point (the fit of a straight line slides with
    # its ends)
    nlp, ctrl = _past_the_corner(step / 4.0 - float((points[k] - NEAREST) @ ALONG))
    span, tau, points, plain = nlp.samples(ctrl)
    lowest = int(np.argmin(plain))
    assert tau[lowest] == 0.0 and plain.min() > 3.0 * GAP  # the premise: a span's first sample, far from the corner
    near_span, _, near_points, clearance = nlp.samples(ctrl, nearest=True)
    assert clearance.min() == pytest.approx(GAP, abs=1e-7)
    assert near_points[np.argmin(clearance)] == pytest.approx(NEAREST, abs=1e-4)
    assert near_span[np.argmin(clearance)] == span[lowest] - 1


def test_a_shorter_step_straightens_a_fitted_curve_where_it_turns_back_on_itself(test_data):
    """maze-32-32-2's shortest front member as the pipeline made it with no turning bound
    (tests/data/made_here): its fit left it turning back on itself for a few hundredths of a cell, at its start
    and round a corner, where its velocity nearly vanishes. There the length's second-order model was linear
    along the curve, each program's move made it longer, and the step kept its start. A shorter step at 0.002
    cell makes it at least 0.1 cell shorter and keeps the level, both measured independently (the scipy
    curve's chords; shapely's distance to the obstacle squares and the edge)."""
    member = json.loads((test_data / "made_here" / "maze-32-32-2-shortest.json").read_text())
    ctrl = np.array(member["control_points"])
    folder = test_data / "movingai"
    data = {"map": {"file": "maze-32-32-2.map"}, "task": {"start": member["start"], "goal": member["goal"]},
            "objectives": {"safety": "clearance"},
            "representation": {"kind": "bspline", "control_points": len(ctrl) - 2, "monotone": False}}
    scenario = scenario_from_dict(data, "test", folder)
    rep = scenario.representation()
    jj, ii = np.nonzero(scenario.grid.occupancy)
    squares = shapely.union_all(shapely.box(ii, jj, ii + 1.0, jj + 1.0))
    h, w = scenario.grid.occupancy.shape

    def measured(points: np.ndarray) -> tuple[float, float]:
        edge = min(points[:, 0].min(), w - points[:, 0].max(), points[:, 1].min(), h - points[:, 1].max())
        length = float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())
        return length, min(float(shapely.distance(shapely.linestrings(points), squares)), edge)

    before = scipy_curve("bspline", False, ctrl, samples=200001)
    # the premise: it turns back somewhere, by more than 2 rad within 200 samples (0.08 cell), where the sharpest
    # corner of the Euclidean shortest path here turns 1.37 rad
    chords = np.diff(before, axis=0)
    chords /= np.linalg.norm(chords, axis=1)[:, None]
    assert (chords[200:] * chords[:-200]).sum(axis=1).min() < math.cos(2.0)
    result = ClearanceNLP(scenario.grid, rep).solve(rep.genes_of(ctrl[1:-1]), "shorter", 0.002, programs=8)
    after = scipy_curve("bspline", False, rep.control_points(result.genes[None])[0], samples=200001)
    (length0, _), (length, clearance) = measured(before), measured(after)
    assert length < length0 - 0.1
    assert clearance >= 0.002 - 2e-4


@pytest.mark.parametrize("plugin", ["osqp", "nlpsol"])  # nlpsol: each convex program solved by IPOPT
def test_safer_then_shorter(monkeypatch, plugin):
    monkeypatch.setattr(epigraph, "QP_PLUGIN", plugin)
    scenario = _scenario()
    genes = _close_above(scenario)
    length0, clearance0 = _measured(scenario, genes)
    assert clearance0 < 0.2
    nlp = ClearanceNLP(scenario.grid, scenario.representation())
    # safer, the length held at 2% more: the curve climbs away from the block
    safer = nlp.solve(genes, "safer", 1.02 * length0, programs=12)
    length1, clearance1 = _measured(scenario, safer.genes)
    assert length1 <= 1.02 * length0 * (1 + 1e-4)
    assert clearance1 > clearance0 + 0.3
    assert safer.level == pytest.approx(clearance1, abs=2e-3)  # the objectives' sampling against the fine one
    # shorter, keeping half that clearance: shorter than the safer curve, and keeping the level
    shorter = nlp.solve(safer.genes, "shorter", 0.5 * clearance1, programs=12)
    length2, clearance2 = _measured(scenario, shorter.genes)
    assert length2 < length1 - 0.05
    assert clearance2 >= 0.5 * clearance1 - 2e-3


def test_a_shorter_step_that_gets_nowhere_at_the_finer_samples_runs_again_at_the_objectives(monkeypatch):
    """The shorter step samples the curve SHORTER_SAMPLES times more finely; where nothing holds there (a QP
    that made no move: maze-64-w4's shortest at 191 free points), it runs again at the objectives' own
    samples, and its curve is shorter and keeps the level (measured independently). A step that moves at the
    finer samples is not run again."""
    scenario = _scenario()
    nlp = ClearanceNLP(scenario.grid, scenario.representation())
    safe = nlp.solve(_close_above(scenario), "safer", 1.05 * _measured(scenario, _close_above(scenario))[0],
                     programs=12).genes
    real = ClearanceNLP._solve
    calls = []

    def nowhere_at_finer_samples(self, genes0, mode, bound, deadline, most, samples):
        calls.append(samples)
        if samples > 1:  # as a program with no move leaves it: the start
            return epigraph.EpigraphResult(np.array(genes0), 0.0, 0.0, 1, "no move", 0.0)
        return real(self, genes0, mode, bound, deadline, most, samples)

    monkeypatch.setattr(ClearanceNLP, "_solve", nowhere_at_finer_samples)
    shorter = nlp.solve(safe, "shorter", 0.1, programs=12)
    assert calls == [epigraph.SHORTER_SAMPLES, 1] and shorter.programs >= 2
    length_safe, _ = _measured(scenario, safe)
    length, clearance = _measured(scenario, shorter.genes)
    assert length < length_safe - 0.05 and clearance >= 0.1 - 2e-3
    calls.clear()
    monkeypatch.setattr(ClearanceNLP, "_solve", lambda self, *a: calls.append(a[-1]) or real(self, *a))
    nlp.solve(safe, "shorter", 0.1, programs=12)
    assert calls == [epigraph.SHORTER_SAMPLES]


def test_with_a_turning_bound_the_steps_keep_it():
    """The shorter step pulls the curve tight round the block's corners; with a bound of radius 1 cell its
    programs hold the curvature, and its result turns within it (scipy's derivatives), where the unbounded
    step's does not."""

    def largest_curvature(genes: np.ndarray) -> float:
        ctrl = scenario.representation().control_points(genes[None])[0]
        return float(np.abs(scipy_signed_curvature(ctrl, 100_001)).max())

    scenario = _scenario()
    genes = _close_above(scenario)
    safe = ClearanceNLP(scenario.grid, scenario.representation()).solve(genes, "safer", 1.05 * _measured(
        scenario, genes)[0], programs=12).genes
    free = ClearanceNLP(scenario.grid, scenario.representation()).solve(safe, "shorter", 0.1, programs=12)
    bounded = ClearanceNLP(scenario.grid, scenario.representation(), max_curvature=1.0).solve(
        safe, "shorter", 0.1, programs=12)
    assert largest_curvature(free.genes) > 1.0  # the bound binds
    assert largest_curvature(bounded.genes) <= 1.0 / 1.02 + 1e-9
    length_safe, _ = _measured(scenario, safe)
    length_bounded, clearance_bounded = _measured(scenario, bounded.genes)
    assert length_bounded < length_safe - 0.05 and clearance_bounded >= 0.1 - 2e-3


def test_the_turning_bound_is_held_where_the_curve_turns_near_it(monkeypatch):
    """A program holds the curvature's first-order model at the bend points within TURN_REACH of one that turns
    at least TURN_HELD x the bound, by scipy's curvature there, and each of those rows is the one every bend point
    would get: the curvature (scipy's) and its gradient (a difference of scipy's) there."""
    scenario = _scenario()
    rep = scenario.representation()
    ctrl = rep.control_points(_close_above(scenario)[None])[0]
    count = epigraph.BEND_POINTS * (len(rep.breaks) - 1) + 1  # the bend points, evenly spaced in the parameter
    n = len(ctrl)
    kappa = scipy_signed_curvature(ctrl, count)
    bound = 1.2 * np.abs(kappa).max()  # the curve turns within it, and its straighter stretches far within
    nlp = ClearanceNLP(scenario.grid, rep, max_curvature=bound)
    turning = np.flatnonzero(np.abs(kappa) >= epigraph.TURN_HELD * bound)
    expected = np.zeros(count, dtype=bool)
    for k in turning:
        expected[max(0, k - epigraph.TURN_REACH):k + epigraph.TURN_REACH + 1] = True
    assert 0 < expected.sum() < count  # some bend points held, not all

    def dense(turn_rows: tuple) -> np.ndarray:
        rows, cols, values, lower, _ = turn_rows
        matrix = np.zeros((len(lower), 2 * rep.n_free))
        np.add.at(matrix, (rows, cols), values)
        return matrix

    held = nlp._turn_rows(ctrl, 0, aim=0.9)
    monkeypatch.setattr(epigraph, "TURN_HELD", 0.0)
    every = nlp._turn_rows(ctrl, 0, aim=0.9)
    assert len(every[3]) == count
    assert np.allclose(0.9 * bound - every[4], kappa, atol=1e-6)  # upper = aim x bound - curvature
    move = np.random.default_rng(5).normal(size=(n - 2, 2)) * 1e-6  # the gradient, by a difference
    moved = ctrl.copy()
    moved[1:-1] += move
    change = scipy_signed_curvature(moved, count) - kappa
    assert np.allclose(dense(every) @ np.concatenate([move[:, 0], move[:, 1]]), change, rtol=1e-3, atol=1e-9)
    assert np.allclose(dense(held), dense(every)[expected])
    assert np.allclose(held[3], every[3][expected]) and np.allclose(held[4], every[4][expected])


def test_ipopt_and_osqp_take_the_same_step(monkeypatch):
    """The convex programs have one solution: IPOPT (through CasADi's nlpsol plugin) and OSQP agree on it."""
    scenario = _scenario()
    genes = _close_above(scenario)
    length0, _ = _measured(scenario, genes)
    levels = []
    for plugin in ("osqp", "nlpsol"):
        monkeypatch.setattr(epigraph, "QP_PLUGIN", plugin)
        nlp = ClearanceNLP(scenario.grid, scenario.representation())
        levels.append(nlp.solve(genes, "safer", 1.01 * length0, programs=3).level)
    assert levels[0] == pytest.approx(levels[1], rel=0.02)


def test_rows_held_as_the_solution_breaks_them_give_the_whole_programs_solution():
    """solve_held_rows on a program known by hand: the point nearest p = (3, 0) inside a 72-gon round the
    origin (rows -n_i . x >= -1, n_i at every 5 degrees) is (1, 0), where the row at 0 degrees binds with
    multiplier 2 |p - x| = 4 (the objective |x - p|^2). From x0 = 0 every row has slack 1, so none is held at
    first: the first solution is p, which breaks the rows within 70 degrees of p's heading; they join, and the
    solution of those is the whole program's, which breaks no other row."""
    import casadi
    import scipy.sparse

    angles = np.radians(np.arange(0, 360, 5))
    normals = np.column_stack([np.cos(angles), np.sin(angles)])
    # the 72 obstacle rows, then a row that is always held (x_1 <= 5: slack)
    a = scipy.sparse.csr_matrix(np.vstack([-normals, [[0.0, 1.0]]]))
    lba, uba = np.append(np.full(72, -1.0), -np.inf), np.append(np.full(72, np.inf), 5.0)
    h = casadi.DM(scipy.sparse.identity(2).toarray() * 2.0)
    g = -2.0 * np.array([3.0, 0.0])
    x, status, lam = epigraph.solve_held_rows(h, g, a, lba, uba, np.full(2, -10.0), np.full(2, 10.0), np.zeros(2),
                                              72, 0.1)
    assert x == pytest.approx([1.0, 0.0], abs=1e-3)
    assert (a[:72] @ x - lba[:72]).min() >= -1e-3  # every row kept, held or not
    assert abs(lam[0]) == pytest.approx(4.0, rel=1e-2)
    assert np.abs(lam[1:]).max() < 1e-2  # the other rows do not bind (those never held: 0)
    everything, _, _ = epigraph.solve_held_rows(h, g, a, lba, uba, np.full(2, -10.0), np.full(2, 10.0), np.zeros(2),
                                                72, np.inf)
    assert x == pytest.approx(everything, abs=2e-3)  # OSQP's tolerance: each within 1e-3 of (1, 0)


def test_a_shorter_step_with_rows_held_as_they_bind_is_the_step_with_every_row(monkeypatch):
    """The shorter step solves its programs holding first only the rows near its level (HELD_FIRST, or none off
    it): its curve is as long and as safe (measured independently) as with programs holding every row, to the
    solver's tolerance over six programs, and keeps the level."""
    scenario = _scenario()
    genes = _close_above(scenario)
    nlp = ClearanceNLP(scenario.grid, scenario.representation())
    safer = nlp.solve(genes, "safer", 1.02 * _measured(scenario, genes)[0], programs=6).genes
    results = []
    for first in (epigraph.HELD_FIRST, 0.0, 1e9):
        monkeypatch.setattr(epigraph, "HELD_FIRST", first)
        results.append(_measured(scenario, nlp.solve(safer, "shorter", 0.05, programs=6).genes))
    assert results[2][0] < _measured(scenario, safer)[0] - 0.05  # the premise: the step moves
    for length, clearance in results:
        assert length == pytest.approx(results[2][0], rel=1e-3)
        assert clearance >= 0.05 - 2e-3 and clearance == pytest.approx(results[2][1], abs=2e-3)


def test_the_clearance_reference_is_the_vehicles_radius_and_reaches_past_the_limit():
    for radius in (0.0, 0.3):
        scenario = _scenario()
        if radius:
            from hybridplan.io.scenario import with_radius

            scenario = with_radius(scenario, radius)
        referenced = with_reference(scenario)
        limit = limit_plans(scenario.grid, scenario.start, scenario.goal, scenario.radius)
        assert referenced.reference_point[1] == radius
        assert referenced.reference_point[0] >= 1.1 * limit.lengths.max() - 1e-9
    # the potential's is still 10% beyond the lattice front's worst
    potential = with_reference(_scenario(safety="potential"))
    assert potential.reference_point[1] > 0.0


@pytest.fixture(scope="module")
def default_front():
    """The default pipeline's front of _scenario (seed 1), for the tests of its two ends."""
    return run_pipeline(_scenario(), pipeline_options(seed=1))


def test_the_pipelines_safe_end_reaches_the_limit(default_front):
    """The default pipeline on the clearance, a small budget: its safest path keeps at least 0.97 of the most
    any path keeps (the limit's widest level, run.seeding.limit), exactly as written; the reference is at R."""
    front = default_front
    lo, hi = front.run["seeding"]["limit"]["widest"]
    # half the gap between the block and the map's top edge (the ends keep 2.5 from the left and right edges),
    # bracketed by the bisection's eight halvings of [0, 2.5]
    widest = 2.0
    assert lo <= widest <= hi and hi - lo <= 2.5 / 2 ** 8
    feasible = [s for s in front.solutions if s.feasible]
    block = shapely.box(8, 3, 11, 6)
    written = [min(float(shapely.distance(shapely.linestrings(s.path), block)), float(s.path[:, 1].min()),
                   10 - float(s.path[:, 1].max())) for s in feasible]
    assert max(written) >= 0.97 * widest
    assert min(written) >= 0.0
    assert front.reference_point[1] == 0.0
    assert any(s.source in ("limit", "seed:limit", "perturbed:limit", "refined") for s in feasible)


def _shortest_over_the_block(level: float = 0.0) -> float:
    """By hand: the shortest path from _scenario's start to its goal that keeps `level` from the block. It goes
    over the top: from each end along the tangent to the circle of radius `level` round the top corner on that
    side (the corners (8, 6) and (11, 6) lie 5.5 and 6.5 cells across from the ends, 1 up), round the circle
    until it runs level, and along the top (3 cells)."""
    total = 3.0
    for across in (5.5, 6.5):
        to_corner, rise = math.hypot(across, 1.0), math.atan2(1.0, across)
        total += math.sqrt(to_corner ** 2 - level ** 2) + level * (rise + math.asin(level / to_corner))
    return total


def test_the_pipelines_short_end_reaches_the_euclidean_shortest(default_front):
    """The front's shortest path, measured as written by shapely, is within 0.05% of the Euclidean shortest path
    round the block (by hand), and no shorter than the shortest path that keeps the clearance it keeps. The
    polish holds it at SHORTEST_LEVEL above R: held at the clearance its fit kept (0.13 cell), it ended 0.3%
    above the Euclidean shortest."""
    feasible = [s for s in default_front.solutions if s.feasible]
    line = shapely.linestrings(min(feasible, key=lambda s: s.objectives[0]).path)
    block = shapely.box(8, 3, 11, 6)
    length, clearance = float(line.length), float(shapely.distance(line, block))
    assert clearance > 0.0  # clear of the block, as written
    assert _shortest_over_the_block(clearance) - 1e-9 <= length <= 1.0005 * _shortest_over_the_block()
    shorter = [s for s in default_front.run["refinement"]["nlp"]["steps"] if s["mode"] == "shorter"]
    assert any(s["bound"] == pytest.approx(epigraph.SHORTEST_LEVEL) and s["accepted"] for s in shorter)


def test_the_limits_widest_seeds_are_fitted_finer_where_the_refined_count_cuts_them(test_data):
    """On a 64 x 64 random map the widest limit path threads one-cell gaps and turns at the bound between
    them; with 63 free points its fit keeps under LIMIT_FIT_KEEPS of its level. _limit_representation
    subdivides until it keeps that (or the subdivisions run out), the matrix it gives takes a curve to the
    same curve, and the limit members made there are feasible as the search holds them and safer than those
    of the coarser representation alone."""
    import time

    from hybridplan.pipeline import (
        LIMIT_FIT_KEEPS,
        LIMIT_SUBDIVISIONS,
        _limit_members,
        _limit_representation,
        scenario_limit,
    )

    coarse = movingai_scenario(test_data, "random-64-64-20", 63, "clearance")  # benchmarks/limit.py's query
    limit = scenario_limit(coarse)
    rep, model = coarse.representation(), coarse.objective_model(search=True)
    level = limit.levels[-1]
    kept = model.measure_genes(rep, rep.fit(limit.polylines[-1], rounds=4)[None]).safety[0]
    assert kept < LIMIT_FIT_KEEPS * level  # the premise: the coarse fit cuts the widest path

    finer, matrix, keeps, widest_fit = _limit_representation(coarse, limit)
    subdivisions = round(np.log2((finer.control_points - 1) / 62))  # each takes n free points to 2n - 1
    assert finer.control_points == 62 * 2 ** subdivisions + 1 and 1 <= subdivisions <= LIMIT_SUBDIVISIONS
    assert keeps >= LIMIT_FIT_KEEPS or subdivisions == LIMIT_SUBDIVISIONS
    fine_rep = finer.representation()
    fit = fine_rep.fit(limit.polylines[-1], rounds=4)
    assert np.array_equal(fit, widest_fit)  # the fit it measured, in the finer representation
    assert finer.objective_model(search=True).measure_genes(fine_rep, fit[None]).safety[0] == pytest.approx(
        keeps * level, abs=1e-4)
    ctrl = rep.control_points(rep.fit(limit.polylines[3], rounds=4)[None])[0]
    assert np.allclose(fine_rep.curve((matrix @ ctrl)[None], 400), rep.curve(ctrl[None], 400), atol=1e-9)

    deadline = time.perf_counter() + 120.0
    fine_members = _limit_members(coarse, limit, deadline, finer, matrix, widest_fit)
    assert np.array_equal(fine_members, _limit_members(coarse, limit, deadline, finer, matrix))  # fitted anew
    coarse_members = _limit_members(coarse, limit, deadline)
    assert fine_members.shape[1] == 2 * finer.control_points and coarse_members.shape[1] == 2 * 63
    fine_metrics = finer.objective_model(search=True).measure_genes(fine_rep, fine_members)
    assert fine_metrics.feasible.all()
    coarse_best = model.measure_genes(rep, coarse_members).safety.max()
    assert fine_metrics.safety.max() > coarse_best + 0.01
    # the NLP steps run on threads: the same members on every call
    assert np.array_equal(_limit_members(coarse, limit, deadline), coarse_members)


def test_the_limits_members_made_ahead_are_the_ones_the_refinement_makes(monkeypatch):
    """The limit's members made in a process beside the planners and NSGA-II (pipeline.LimitAhead), with the
    seeds' fits it shares with the seeding, are those the seeding and the refinement make with no process
    beside (HYBRIDPLAN_THREADS=1): the same front, to the bit, also where they are made at another count than
    the front's. Where the process ends without its results, they are made here: the same front."""
    import hybridplan.pipeline as pipeline
    from hybridplan.report.pipeline_report import _limit_lines

    def front(threads: str, control_points: int = 12):
        monkeypatch.setenv("HYBRIDPLAN_THREADS", threads)
        return run_pipeline(replace(_scenario(), control_points=control_points), pipeline_options(seed=1, quiet=True))

    def solutions(made) -> list:
        return [(s.objectives, s.control_points.tolist()) for s in made.solutions]

    def members_ahead(made) -> bool:
        return made.run["refinement"]["limit_members"]["ahead"]

    alone, beside = front("1"), front("2")
    assert not members_ahead(alone) and members_ahead(beside)
    assert alone.run["seeding"]["limit"]["fitted_beside"] == 0
    assert 0 <= beside.run["seeding"]["limit"]["fitted_beside"] <= len(beside.run["seeding"]["limit"]["levels"])
    assert solutions(beside) == solutions(alone)
    beside_members = beside.run["refinement"]["limit_members"]
    assert beside_members["seconds"] < beside_members["seconds_computing"]  # made while the search ran
    said = f"beside the search, in {beside_members['seconds_computing']:.2f} s"
    assert said in _limit_lines(beside.run)[-1] and "beside" not in _limit_lines(alone.run)[-1]
    three = {**beside.run, "seeding": {**beside.run["seeding"], "limit": {**beside.run["seeding"]["limit"],
                                                                         "fitted_beside": 3}}}
    assert "kept as seeds, 3 fitted beside the planners;" in _limit_lines(three)[0]
    assert "fitted beside" not in _limit_lines(alone.run)[0]

    # Members made at a coarser count than the front's (the search's own, 4, where the front's is 13) join it
    # subdivided, the same curves: the same front with and without the process beside
    with monkeypatch.context() as changed:
        changed.setattr(pipeline, "ahead_scenario", lambda scenario, limit: scenario)
        coarse_alone, coarse_beside = front("1", control_points=4), front("2", control_points=4)
    assert members_ahead(coarse_beside) and solutions(coarse_beside) == solutions(coarse_alone)
    assert coarse_alone.run["refinement"]["control_points"] == {"search": 4, "front": 13}

    def fails(*args):
        raise RuntimeError("the limit's process fails")

    monkeypatch.setattr(pipeline, "_limit_work_to_pipe", fails)
    failed = front("2")
    assert not members_ahead(failed) and failed.run["seeding"]["limit"]["fitted_beside"] == 0
    assert solutions(failed) == solutions(alone)


def _limit_fit_task():
    """A scenario, its limit and the limit's fits made here (stage.fit_limit, FIT_ROUNDS rounds)."""
    from hybridplan.pipeline import scenario_limit
    from hybridplan.seeding.stage import fit_limit

    scenario = _scenario()
    limit = scenario_limit(scenario)
    return scenario, limit, fit_limit(scenario, limit, FIT_ROUNDS)


def _same_fits(made, expected) -> bool:
    return len(made) == len(expected) and all(
        np.array_equal(a.genes, b.genes) and (a.feasible, a.same_class, a.signature) == (b.feasible, b.same_class,
                                                                                      b.signature)
        for a, b in zip(made, expected))


def test_the_limits_fits_made_beside_are_the_ones_made_here():
    """LimitAhead's process, left to claim every plan (no members to make first), fits each limit path as
    stage.fit_limit does here, to the bit, and says it made them all."""
    import time

    from hybridplan.pipeline import LimitAhead

    scenario, limit, (plans, expected) = _limit_fit_task()
    ahead = LimitAhead.start(scenario, limit, FIT_ROUNDS, None)
    try:
        deadline = time.perf_counter() + 60
        while ahead.next_fit.value < len(plans) and time.perf_counter() < deadline:  # until it claimed them all
            time.sleep(0.01)
        made_plans, fits, beside = ahead.take_fits()
    finally:
        ahead.close()
    assert beside == len(plans) > 0
    assert [p.signature for p in made_plans] == [p.signature for p in plans]
    assert _same_fits(fits, expected)


def test_the_limits_fits_claimed_by_a_process_that_ends_are_made_here(monkeypatch):
    """A plan the process claimed but never sent (it ended: failed, killed) is fitted by the seeding itself:
    the same fits, none said to be made beside."""
    import hybridplan.pipeline as pipeline
    from hybridplan.pipeline import LimitAhead, _claim

    def claims_one_and_ends(fitter, next_fit, *args):
        _claim(next_fit)

    monkeypatch.setattr(pipeline, "_limit_work_to_pipe", claims_one_and_ends)
    scenario, limit, (_, expected) = _limit_fit_task()
    ahead = LimitAhead.start(scenario, limit, FIT_ROUNDS, None)
    try:
        ahead.process.join()
        assert ahead.next_fit.value == 1
        _, fits, beside = ahead.take_fits()
    finally:
        ahead.close()
    assert beside == 0 and _same_fits(fits, expected)


def test_subdivided_to_keeps_the_curves_and_refuses_a_count_it_cannot_reach():
    """pipeline._subdivided_to: control points of 4 free points taken to 13 (two subdivisions) give the same
    curves, point for point; 12 is not a count 4 subdivides into."""
    from hybridplan.pipeline import _subdivided_to

    scenario = replace(_scenario(), control_points=4)
    rng = np.random.default_rng(5)
    rep = scenario.representation()
    ctrl = rep.control_points(rep.lower + rng.random((3, rep.n_var)) * (rep.upper - rep.lower))
    finer = _subdivided_to(scenario, ctrl, 13)
    assert finer.shape == (3, 15, 2)
    u = np.linspace(0.0, 1.0, 301)
    assert np.allclose(replace(scenario, control_points=13).representation().points(finer, u), rep.points(ctrl, u),
                       atol=1e-12)
    with pytest.raises(ValueError, match="do not subdivide into 12"):
        _subdivided_to(scenario, ctrl, 12)
