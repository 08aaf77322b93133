"""The fast paths against the plain ones they replace: the vectorised binary tournament against pymoo's own,
JSON of dense paths against the json module, span evaluation against the basis, the span kernel against the
polyline walk of its own chords, front.html's payload against the json module, a front as written against
the one read back, and the fits' banded normal equations against their rows."""

from __future__ import annotations

import json

import numpy as np
import pytest
from helpers import turtlebot3_scenario
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from pymoo.algorithms.moo.nsga2 import binary_tournament as pymoo_binary_tournament
from pymoo.core.population import Population

from hybridplan.io.jsonpoints import points_json
from hybridplan.model.curves import Representation
from hybridplan.search.optimize import binary_tournament


class _Algorithm:
    tournament_type = "comp_by_dom_and_crowding"
    random_state = np.random.default_rng(0)


def test_binary_tournament_decides_as_pymoo_does():
    rng = np.random.default_rng(1)
    for _ in range(50):
        n = 60
        # Few distinct values, so that domination, equal violations and equal crowding all occur.
        pop = Population.new(F=rng.integers(0, 5, (n, 2)).astype(float),
                             CV=np.where(rng.random(n) < 0.3, rng.integers(1, 4, n), 0).astype(float)[:, None])
        pop.set("crowding", rng.integers(0, 4, n).astype(float))
        pop.set("rank", np.zeros(n, dtype=int))
        pairs = rng.integers(0, n, (100, 2))
        theirs = pymoo_binary_tournament(pop, pairs, _Algorithm()).ravel()
        ours = binary_tournament(pop, pairs, random_state=np.random.default_rng(2)).ravel()
        a, b = pairs[:, 0], pairs[:, 1]
        cv, f, crowding = pop.get("CV")[:, 0], pop.get("F"), pop.get("crowding")
        infeasible = (cv[a] > 0) | (cv[b] > 0)
        mutual = ~(np.all(f[a] <= f[b], axis=1) & np.any(f[a] < f[b], axis=1)) & \
            ~(np.all(f[b] <= f[a], axis=1) & np.any(f[b] < f[a], axis=1))
        # Where the rule leaves it to chance, either may win; everywhere else the winner is the same.
        chance = (a == b) | (infeasible & (cv[a] == cv[b])) | (~infeasible & mutual & (crowding[a] == crowding[b]))
        assert np.array_equal(theirs[~chance], ours[~chance])
        assert np.isin(ours, pairs).all() and ((ours == a) | (ours == b)).all()
        assert 0 < (~chance).sum() < len(pairs)  # both kinds occur


@settings(max_examples=200, deadline=None)
@given(arrays(np.float64, st.tuples(st.integers(0, 30), st.just(2)),
              elements=st.floats(-1e9, 1e9, allow_nan=False, allow_infinity=False)), st.integers(0, 6))
def test_points_json_is_the_json_of_the_rounded_points(points, digits):
    assert json.loads(points_json(points, digits)) == json.loads(json.dumps(np.round(points, digits).tolist()))


def test_span_evaluation_is_the_basis_evaluation():
    rng = np.random.default_rng(4)
    for kind in ("bspline", "ppspline"):
        for n in (1, 2, 5, 12):
            # the monotone PP-spline (y of x) is not a fixed basis: test_curves checks it against scipy
            rep = Representation(kind, n, (0.5, 0.5), (30.5, 20.5), 32, 32, monotone=kind == "bspline" and n % 2 == 1)
            ctrl = rep.control_points(rep.lower + rng.random((1, rep.n_var)) * (rep.upper - rep.lower))[0]
            u = np.concatenate([rng.random(300), rep.breaks, [0.0, 1.0]])
            assert np.allclose(rep.evaluate(ctrl, u), rep.basis_at(u) @ ctrl, atol=1e-10)


def test_seed_fit_jacobian_matches_finite_differences_of_the_residuals():
    from hybridplan.io.scenario_file import load_scenario
    from hybridplan.seeding.stage import DEVIATION_WEIGHT, HINGE_WEIGHT, _fit_jacobian

    scen = load_scenario("case_e")
    rep, grid = scen.representation(), scen.grid
    rng = np.random.default_rng(0)
    pts = np.cumsum(rng.random((80, 2)), axis=0) * 0.8  # any target polyline
    a_fit, a_check = rep.basis_at(np.linspace(0, 1, 80)), rep.basis_at(np.linspace(0, 1, 250))
    margin = 0.6

    def residuals(g):
        ctrl = rep.control_points(g[None])[0]
        return np.concatenate([DEVIATION_WEIGHT * (a_fit @ ctrl - pts).ravel(),
                               HINGE_WEIGHT * np.maximum(0.0, margin - grid.clearance_at(a_check @ ctrl))])

    for _ in range(5):
        g = rep.lower + rng.random(rep.n_var) * (rep.upper - rep.lower)  # x out of order: decoding sorts it
        h = 1e-6  # central differences in each gene
        numeric = np.column_stack([(residuals(g + h * e) - residuals(g - h * e)) / (2 * h) for e in np.eye(len(g))])
        assert np.abs(_fit_jacobian(rep, grid, g, a_fit, a_check, margin) - numeric).max() < 1e-5


@pytest.mark.parametrize("seed", range(4))
def test_the_bucketed_nearest_curve_point_is_the_one_a_full_scan_finds(seed):
    """fit_linear's foot-point start: per sample, the nearest curve point among those in its parameter window,
    the first of equals. Bucketed, it must give the very index a scan of the whole window gives: on a curve
    that loops back past itself, with repeated points (ties) and samples off the curve."""
    from hybridplan.model.curves.fitting import _nearest_in_ranges

    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, 700)
    probe = np.column_stack([40 * t + 6 * np.sin(25 * t), 10 * np.sin(9 * t) + 3 * np.cos(31 * t)])
    probe[rng.integers(0, 700, 60)] = probe[rng.integers(0, 700, 60)]  # points that repeat others
    probe = np.round(probe, 1)  # many equal distances
    pts = np.vstack([probe[rng.integers(0, 700, 200)] + rng.normal(0, [[0.5]], (200, 2)),
                     rng.uniform(-20, 60, (100, 2))])
    u = rng.uniform(0, 1, len(pts))
    lo = np.searchsorted(t, u - 0.1, side="left")
    hi = np.searchsorted(t, u + 0.1, side="right")
    expected = [lo[i] + int(np.argmin(((probe[lo[i]:hi[i]] - pts[i]) ** 2).sum(axis=1))) for i in range(len(pts))]
    np.testing.assert_array_equal(_nearest_in_ranges(pts, probe, lo, hi), expected)


@pytest.mark.parametrize("monotone", [False, True])
def test_the_sparse_seed_fit_jacobian_is_the_dense_one_entry_for_entry(monotone):
    """Long refits take LSMR steps on the Jacobian assembled sparse from the bases' non-zeros and the active
    hinges: the very matrix that converting the dense Jacobian gives (the same entries, order and values), so
    the refit's steps are the same ones."""
    from scipy.sparse import csr_matrix

    from hybridplan.io.scenario_file import load_scenario
    from hybridplan.seeding.stage import _entries, _fit_jacobian, _sparse_fit_jacobian

    scen = load_scenario("case_e")
    grid = scen.grid
    rep = Representation("bspline", 8, scen.start, scen.goal, grid.width, grid.height, monotone=monotone)
    a_fit, a_check = rep.basis_at(np.linspace(0, 1, 300)), rep.basis_at(np.linspace(0, 1, 900))
    fit_entries, check_entries = _entries(a_fit), _entries(a_check)
    rng = np.random.default_rng(3)
    active_rows = 0
    for _ in range(10):
        g = rep.lower + rng.random(rep.n_var) * (rep.upper - rep.lower)
        for margin in (0.3, 2.0, 6.0):
            dense = csr_matrix(_fit_jacobian(rep, grid, g, a_fit, a_check, margin))
            sparse = _sparse_fit_jacobian(rep, grid, g, a_fit, a_check, fit_entries, check_entries, margin)
            assert sparse.shape == dense.shape
            np.testing.assert_array_equal(sparse.indptr, dense.indptr)
            np.testing.assert_array_equal(sparse.indices, dense.indices)
            np.testing.assert_array_equal(sparse.data, dense.data)
            active_rows += np.count_nonzero(np.diff(dense.indptr)[2 * len(a_fit):])
    assert active_rows > 0  # some hinges were active: their rows were compared too


@pytest.mark.parametrize("case", ["case_a", "case_e", "case_b_three"])
def test_span_kernel_scores_exactly_the_chords_it_samples(case):
    """The span kernel (open runs per cell, points by forward differences) against the plain polyline
    walk of the same chords: each span sampled at t = q / n with n from the kernel's own speed bound,
    the points by Horner's rule. Same values to rounding, every measure the case scores."""
    from hybridplan.io.scenario_file import load_scenario

    scen = load_scenario(case)
    rep, model = scen.representation(), scen.objective_model()
    rng = np.random.default_rng(8)
    genes = rep.lower + rng.random((12, rep.n_var)) * (rep.upper - rep.lower)
    spacing = 0.25
    fast = model.measure_genes(rep, genes, spacing)
    for k, g in enumerate(genes):
        coef = rep.coefficients(rep.control_points(g[None]))[0]  # (S, 4, 2)
        points = [coef[0, 0]]
        for a0, a1, a2, a3 in coef:
            speed = max(np.hypot(*a1), np.hypot(*(a1 + a2)), np.hypot(*(a1 + 2 * a2 + 3 * a3)))
            t = np.arange(1, max(1, int(np.ceil(speed / spacing))) + 1)[:, None] / max(1, int(np.ceil(speed / spacing)))
            points.extend(a0 + t * (a1 + t * (a2 + t * a3)))
        plain = model.measure_paths(np.array(points)[None])
        assert fast.length[k] == pytest.approx(plain.length[0], rel=1e-9)
        assert np.allclose(fast.safeties[k], plain.safeties[0], rtol=1e-9, atol=1e-9)
        assert fast.crossings[k] == plain.crossings[0]
        assert fast.overshoot[k] == pytest.approx(plain.overshoot[0], rel=1e-9, abs=1e-9)


def test_the_kept_stamps_leave_no_mark_between_calls():
    """The scoring kernels keep their cell marks from call to call (cell_walk.Stamps) instead of filling
    two map-size arrays each time: a batch scored after other batches, after the int32 stamps start again
    from clean marks, and in another thread, gets the very values it got first."""
    import threading

    from hybridplan.io.scenario_file import load_scenario
    from hybridplan.model.cell_walk import _LAST_STAMP, STAMPS

    scen = load_scenario("case_c")  # hindrance: both the visit and the neighbourhood marks
    rep, model = scen.representation(), scen.objective_model()
    rng = np.random.default_rng(3)
    batch = rep.lower + rng.random((30, rep.n_var)) * (rep.upper - rep.lower)

    def values():
        m = model.measure_genes(rep, batch, 0.25)
        paths = model.measure_paths(rep.curve(rep.control_points(batch[:5]), 200))
        return [m.length, m.safeties, m.crossings, m.overshoot, paths.length, paths.safeties, paths.crossings]

    first = values()
    for _ in range(3):  # other batches mark other cells with other stamps
        model.measure_genes(rep, rep.lower + rng.random((50, rep.n_var)) * (rep.upper - rep.lower), 0.25)
    again = values()
    STAMPS.next_stamp = _LAST_STAMP - 10  # the next call starts again from clean marks
    after_reset = values()
    assert STAMPS.next_stamp < 1000
    elsewhere = []
    thread = threading.Thread(target=lambda: elsewhere.append(values()))
    thread.start()
    thread.join()
    for other in (again, after_reset, elsewhere[0]):
        assert all(np.array_equal(a, b) for a, b in zip(first, other))


@pytest.mark.parametrize("task", ["case_a", "turtlebot3"])  # paths in cells; in map-frame metres
def test_the_page_payload_is_the_json_of_the_page_data_with_rounded_paths(task, tmp_path, test_data):
    from hybridplan.api import plan
    from hybridplan.report.explorer import RoundedPoints, _payload, explorer_data

    scenario = turtlebot3_scenario(tmp_path, test_data) if task == "turtlebot3" else task
    front = plan(str(scenario), seed_with="random", refine=False, pop_size=12, generations=3)
    data = explorer_data(front)
    data["title"] = 'a "title" with </script> in it'

    def plain(value):  # the page data as the json module alone would write it
        if isinstance(value, RoundedPoints):
            return np.round(value.points, value.digits).tolist()
        if isinstance(value, dict):
            return {k: plain(v) for k, v in value.items()}
        return [plain(v) for v in value] if isinstance(value, list) else value

    text = _payload(data)
    assert "</" not in text
    assert json.loads(text) == json.loads(json.dumps(plain(data)))
    paths = [s["path"] for s in json.loads(text)["solutions"]]
    assert len(paths) == len(front.solutions) and all(len(p) == len(s.path) for p, s in zip(paths, front.solutions))


@pytest.mark.parametrize("task", ["warehouse", "case_b_three", "turtlebot3"])  # shapes; three objectives; metres
def test_a_front_as_written_is_the_front_read_back_from_its_file(task, tmp_path, test_data):
    from hybridplan.api import plan
    from hybridplan.front import as_written, read_front, write_front

    scenario = turtlebot3_scenario(tmp_path, test_data) if task == "turtlebot3" else task
    front = plan(str(scenario), seed_with="random", refine=True, pop_size=12, generations=3)
    write_front(front, tmp_path)
    ours, theirs = as_written(front), read_front(tmp_path / "front.json")
    assert (ours.scenario, ours.objectives, ours.run, ours.history) == (theirs.scenario, theirs.objectives,
                                                                        theirs.run, theirs.history)
    assert np.array_equal(ours.reference_point, theirs.reference_point, equal_nan=True)
    assert len(ours.solutions) == len(theirs.solutions) > 0
    for a, b in zip(ours.solutions, theirs.solutions):
        for name in a.__dataclass_fields__:
            x, y = getattr(a, name), getattr(b, name)
            assert np.array_equal(x, y) if isinstance(x, np.ndarray) else x == y, name


@pytest.mark.parametrize("n_free, samples, tangents", [(8, 150, False), (48, 900, True), (192, 6000, True)])
def test_the_banded_normal_equations_are_those_of_the_fit_rows(n_free, samples, tangents):
    from hybridplan.model.curves import fitting

    rng = np.random.default_rng(n_free)
    rep = Representation("bspline", n_free, (0.5, 0.5), (4000.5, 3000.5), 4096, 4096, monotone=False)
    u = np.concatenate([[0.0], np.sort(rng.random(samples - 2)), [1.0]])
    inner = rep.basis_at(u)[:, 1:-1]
    offset = rng.random((samples, 2)) * 4000.0
    if tangents:
        t = rng.normal(size=(samples, 2))
        t /= np.linalg.norm(t, axis=1, keepdims=True)
        directions = [(np.column_stack([-t[:, 1], t[:, 0]]), 1.0), (t, 0.1)]
    else:
        directions = [(np.array([1.0, 0.0]), 1.0), (np.array([0.0, 1.0]), 1.0)]
    matrix, rhs = fitting._design_rows(inner, inner, directions, offset)
    width = rep._span_band[0].shape[1]  # 4: a cubic B-spline's point depends on four control points
    assert width == 4
    r, c = fitting._banded_reduced(inner, width, directions, offset)
    assert np.allclose(r.T @ r, matrix.T @ matrix, rtol=0.0, atol=1e-12 * np.abs(matrix.T @ matrix).max())
    assert np.allclose(r.T @ c, matrix.T @ rhs, rtol=0.0, atol=1e-12 * np.abs(matrix.T @ rhs).max())
    assert np.allclose(np.linalg.solve(r, c), np.linalg.lstsq(matrix, rhs, rcond=None)[0], rtol=1e-9, atol=1e-9)
    # a basis whose rows are not banded (the PP-spline's cardinal splines reach every waypoint) is left to QR
    pp = Representation("ppspline", 8, (0.5, 0.5), (40.5, 30.5), 64, 64, monotone=False)
    assert pp._span_band is None
    assert fitting._banded_reduced(pp.basis_at(u)[:, 1:-1], width, directions, offset) is None
