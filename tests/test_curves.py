"""Spline decoding and fitting."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hybridplan.model.curves import Representation, fitting, resample_polyline


@pytest.mark.parametrize("kind", ["bspline", "ppspline"])
@pytest.mark.parametrize("n", [1, 2, 5, 8])
def test_paths_start_and_end_at_the_fixed_points_and_are_dense(kind, n):
    rep = Representation(kind, n, (0.5, 0.5), (30.5, 20.5), 32, 32, monotone=False)
    genes = np.random.default_rng(n).random((7, rep.n_var)) * 32
    seen = []
    for idx, paths in rep.dense_groups(genes):
        seen.extend(idx.tolist())
        assert np.allclose(paths[:, 0], (0.5, 0.5)) and np.allclose(paths[:, -1], (30.5, 20.5))
        assert np.sqrt((np.diff(paths, axis=1) ** 2).sum(axis=2)).max() <= 0.05
    assert sorted(seen) == list(range(7))
    single = rep.dense_path(genes[0])
    assert np.sqrt((np.diff(single, axis=0) ** 2).sum(axis=1)).max() <= 0.05
    assert np.allclose(single[0], (0.5, 0.5)) and np.allclose(single[-1], (30.5, 20.5))


def test_bspline_basis_is_a_partition_of_unity_and_ppspline_interpolates():
    b = Representation("bspline", 6, (0, 0), (1, 1), 1, 1).basis(257)
    assert np.allclose(b.sum(axis=1), 1.0) and (b >= -1e-12).all()
    pp = Representation("ppspline", 3, (0.0, 0.0), (4.0, 0.0), 5, 5, monotone=False)
    genes = np.array([[1.0, 2.0, 2.0, -1.0, 3.0, 1.0]])
    ctrl = pp.control_points(genes)[0]
    at_knots = pp.basis_at(np.arange(5) / 4.0) @ ctrl
    assert np.allclose(at_knots, ctrl)  # a PP-spline passes through its waypoints


def test_monotone_decoding_sorts_free_points_by_x():
    rep = Representation("bspline", 3, (0, 0), (10, 10), 10, 10, monotone=True)
    ctrl = rep.control_points(np.array([[7.0, 1.0, 2.0, 8.0, 5.0, 5.0]]))[0]
    assert ctrl[1:-1, 0].tolist() == [2.0, 5.0, 7.0]
    assert ctrl[1:-1, 1].tolist() == [8.0, 5.0, 1.0]
    free = Representation("bspline", 3, (0, 0), (10, 10), 10, 10, monotone=False)
    assert free.control_points(np.array([[7.0, 1.0, 2.0, 8.0, 5.0, 5.0]]))[0][1, 0] == 7.0


FIT_WORST, FIT_MEAN = 0.02, 0.005  # fractions of the curve's length (see the test)


@pytest.mark.parametrize("kind", ["bspline", "ppspline"])
@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 1000))
def test_fit_recovers_a_curve_of_the_same_representation(kind, seed):
    rep = Representation(kind, 5, (0.5, 0.5), (60.5, 40.5), 64, 64, monotone=True)
    # Control points near the start-goal line with noise: curves like the ones planners hand over.
    along = np.linspace(0.5, 60.5, 7)[1:-1]
    noise = np.random.default_rng(seed).normal(0.0, 6.0, (5, 2))
    genes = np.clip(np.column_stack([along, along * 40 / 60]) + noise, 0, 64).reshape(-1)
    path = rep.dense_path(genes)
    fitted = rep.fit(path)
    again = rep.dense_path(fitted)
    # Both ways: every point of the refitted curve lies near the original and every point of the original
    # near the refitted curve (a refit that skips a stretch of the curve fails the second).
    from scipy.spatial import cKDTree

    there, back = cKDTree(path).query(again)[0], cKDTree(again).query(path)[0]
    length = np.sqrt((np.diff(path, axis=0) ** 2).sum(axis=1)).sum()
    # The bound is just above the worst of every curve this test can draw, both ways (benchmarks/
    # fit_property.py, benchmarks/README.md "The fit"): 991 of 1001 B-splines and 999
    # of 1001 y(x) curves refit within 1% (max) and 0.25% (mean) of the length; the rest, the wildest
    # control polygons, settle in another local minimum of the distance, up to 1.7% off (40 rounds instead
    # of 12 do not move them). Refitting to the foot points alone, the fit before tangent-distance rounds,
    # misses this bound on one B-spline in five.
    assert max(there.max(), back.max()) < FIT_WORST * length
    assert max(there.mean(), back.mean()) < FIT_MEAN * length


@pytest.mark.parametrize("kind", ["ppspline", "bspline"])
def test_fitted_genes_lie_within_the_bounds_on_corner_to_corner_paths(kind):
    """The seeding stage hands fitted genes to least_squares, which refuses a start outside the bounds, even
    by a rounding error: on case_a's lattice front at 16 waypoints the y(x) fit's bounded solve once ended
    2.7e-15 below y = 0 (the `auto` pipeline stopped with a traceback). Its paths run from corner to
    corner of the map, where a fit's overshoot meets the bounds."""
    from dataclasses import replace

    from hybridplan.io.scenario_file import load_scenario
    from hybridplan.seeding.lattice_seeds import lattice_plans

    scen = replace(load_scenario("case_a"), kind=kind)
    rep = replace(scen, control_points=16).representation()
    for polyline in lattice_plans(scen).polylines:
        genes = rep.fit(polyline)
        assert (genes >= rep.lower).all() and (genes <= rep.upper).all()


@pytest.mark.parametrize("kind,monotone", [("bspline", True), ("bspline", False), ("ppspline", False)])
def test_foot_points_are_the_nearest_curve_points_found_by_dense_search(kind, monotone):
    """The fit's foot points: Newton steps from a coarse guess land on the curve point nearest each sample,
    as a search over 200 001 curve points finds it along the sample's stretch (never further, nor closer
    by more than that search's step), and the tangent there is perpendicular to the offset."""
    rep = Representation(kind, 6, (0.5, 0.5), (40.5, 30.5), 48, 48, monotone=monotone)
    rng = np.random.default_rng(7)
    genes = rep.lower + rng.random(rep.n_var) * (rep.upper - rep.lower)
    ctrl = rep.control_points(genes[None])[0]
    fine_u = np.linspace(0.0, 1.0, 200_001)
    fine = rep.evaluate(ctrl, fine_u)
    u_true = np.sort(rng.uniform(0.05, 0.95, 40))
    on = rep.evaluate(ctrl, u_true)
    normal = np.column_stack([-np.gradient(on[:, 1]), np.gradient(on[:, 0])])
    pts = on + 0.05 * normal / np.linalg.norm(normal, axis=1, keepdims=True)  # just off the curve
    guess = np.clip(u_true + rng.normal(0.0, 0.003, len(u_true)), 0.0, 1.0)
    # (10 Newton steps: the fit takes 3 per round, from the last round's foot points)
    u, tangents = fitting.foot_points(rep, ctrl, np.vstack([ctrl[0], pts, ctrl[-1]]),
                                   np.concatenate([[0.0], guess, [1.0]]), steps=10)
    u, tangents = u[1:-1], tangents[1:-1]
    near = np.sqrt(((pts - rep.evaluate(ctrl, u)) ** 2).sum(axis=1))
    # Nearest along the stretch each sample came from (a random curve may pass close to itself elsewhere,
    # and the fit's foot points are local by design).
    best = np.array([np.sqrt(((fine[(fine_u > t - 0.02) & (fine_u < t + 0.02)] - p) ** 2).sum(axis=1)).min()
                     for t, p in zip(u_true, pts)])
    step = np.linalg.norm(np.diff(fine, axis=0), axis=1).max()  # the dense search is this coarse
    assert (near <= best + 1e-9).all() and (near >= best - step).all()
    offset = rep.evaluate(ctrl, u) - pts
    assert np.abs((offset * tangents).sum(axis=1)).max() < 1e-9
    np.testing.assert_allclose(np.linalg.norm(tangents, axis=1), 1.0)


@pytest.mark.parametrize("monotone", [True, False])
def test_a_fit_round_minimises_the_tangent_weighted_distance(monotone):
    """One round of the fit solves: free points minimising, over the samples, the squared distance across
    the given tangent plus FIT_TANGENT_WEIGHT times the squared distance along it, within bounds. Checked
    against scipy's general least squares on the decoded curve (no matrices of the fit's own)."""
    from scipy.optimize import least_squares

    from hybridplan.model.curves import FIT_TANGENT_WEIGHT

    rep = Representation("bspline", 5, (0.5, 0.5), (30.5, 20.5), 32, 32, monotone=monotone)
    rng = np.random.default_rng(3)
    u = np.sort(rng.random(60))
    pts = np.column_stack([0.5 + 30 * u, 0.5 + 20 * u + 6 * np.sin(5 * u)]) + rng.normal(0, 0.3, (60, 2))
    angle = rng.uniform(0, 2 * np.pi, 60)
    tangents = np.column_stack([np.cos(angle), np.sin(angle)])
    free = fitting.least_squares_fit(rep, rep.basis_at(u), pts, tangents)

    def residuals(genes):
        offset = rep.evaluate(rep.control_points(genes[None])[0], u) - pts
        along = (offset * tangents).sum(axis=1)
        across = offset[:, 1] * tangents[:, 0] - offset[:, 0] * tangents[:, 1]
        return np.concatenate([across, np.sqrt(FIT_TANGENT_WEIGHT) * along])

    start = (rep.lower + rep.upper) / 2
    direct = least_squares(residuals, start, bounds=(rep.lower, rep.upper), xtol=1e-12, ftol=1e-12).x
    assert (residuals(free.reshape(-1)) ** 2).sum() <= (residuals(direct) ** 2).sum() + 1e-6
    np.testing.assert_allclose(rep.control_points(free.reshape(1, -1)), rep.control_points(direct[None]),
                               atol=1e-3)


@settings(max_examples=60, deadline=None)
@given(n=st.integers(1, 12), seed=st.integers(0, 10_000), rightwards=st.booleans(),
       ties=st.booleans(), out_of_range=st.booleans())
def test_a_monotone_ppspline_is_y_of_x_through_its_waypoints(n, seed, rightwards, ties, out_of_range):
    """x-monotone by construction, for any genes: equal x, x at or beyond the ends, either direction. And
    it is the natural cubic spline y(x) through the decoded waypoints, as scipy computes it."""
    from scipy.interpolate import CubicSpline

    start, goal = ((0.5, 3.5), (29.5, 20.5)) if rightwards else ((29.5, 3.5), (0.5, 20.5))
    rep = Representation("ppspline", n, start, goal, 30, 24, monotone=True)
    rng = np.random.default_rng(seed)
    genes = rng.uniform(-5.0, 35.0, (4, rep.n_var)) if out_of_range else \
        rep.lower + rng.random((4, rep.n_var)) * (rep.upper - rep.lower)
    if ties:
        genes[:, 2::2] = genes[:, 0:1]  # every free x equal
    ctrl = rep.control_points(genes)
    direction = 1.0 if rightwards else -1.0
    gaps = direction * np.diff(ctrl[:, :, 0], axis=1)
    assert (gaps > 0).all()
    for b in range(len(genes)):
        path = rep.dense_path(genes[b], 0.02)
        assert (direction * np.diff(path[:, 0]) >= -1e-12).all()
        assert np.allclose(path[0], start) and np.allclose(path[-1], goal)
        knots = direction * ctrl[b, :, 0]
        scipy_y = CubicSpline(knots, ctrl[b, :, 1], bc_type="natural")(direction * path[:, 0])
        np.testing.assert_allclose(path[:, 1], scipy_y, atol=1e-9 * max(1.0, np.abs(scipy_y).max()))
    # decoded waypoints read back as genes give the same waypoints (nothing moves twice)
    again = rep.control_points(ctrl[:, 1:-1].reshape(len(genes), -1))
    np.testing.assert_array_equal(again, ctrl)


def test_monotone_ppspline_waypoints_that_keep_their_gaps_are_not_moved():
    rep = Representation("ppspline", 3, (0.5, 0.5), (15.5, 15.5), 16, 16, monotone=True)
    ctrl = rep.control_points(np.array([[9.0, 2.0, 3.0, 7.0, 12.0, 1.0]]))[0]
    assert ctrl[1:-1].tolist() == [[3.0, 7.0], [9.0, 2.0], [12.0, 1.0]]


@pytest.mark.parametrize("order", [1, 2])
def test_the_y_basis_of_a_monotone_ppspline_matches_finite_differences(order):
    rep = Representation("ppspline", 4, (0.5, 0.5), (15.5, 15.5), 16, 16, monotone=True)
    ctrl = rep.control_points(rep.lower + np.random.default_rng(3).random((1, rep.n_var)) * (rep.upper - rep.lower))
    u = np.linspace(0.013, 0.987, 61)  # inside spans: the parameter speed jumps at the waypoints
    x_d, a = rep.y_basis(ctrl[0, :, 0], u, order)
    h = 1e-6 if order == 1 else 1e-4
    if order == 1:
        expected = (rep.points(ctrl, u + h)[0] - rep.points(ctrl, u - h)[0]) / (2 * h)
    else:
        expected = (rep.points(ctrl, u + h)[0] - 2 * rep.points(ctrl, u)[0] + rep.points(ctrl, u - h)[0]) / h**2
    scale = np.abs(expected).max()
    np.testing.assert_allclose(a @ ctrl[0, :, 1], expected[:, 1], atol=1e-5 * scale)
    np.testing.assert_allclose(x_d, expected[:, 0], atol=1e-5 * scale)


@settings(max_examples=40, deadline=None)
@given(n=st.integers(1, 12), seed=st.integers(0, 10_000))
def test_a_monotone_bspline_is_x_monotone(n, seed):
    rep = Representation("bspline", n, (0.5, 3.5), (29.5, 20.5), 30, 24, monotone=True)
    genes = rep.lower + np.random.default_rng(seed).random((3, rep.n_var)) * (rep.upper - rep.lower)
    for b in range(3):
        assert (np.diff(rep.dense_path(genes[b], 0.02)[:, 0]) >= -1e-12).all()


def test_resample_polyline_is_even_in_arc_length():
    pts = resample_polyline(np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 1.0]]), 5)
    assert np.allclose(pts, [[0, 0], [1, 0], [2, 0], [3, 0], [3, 1]])


@pytest.mark.parametrize("kind", ["bspline", "ppspline"])
@pytest.mark.parametrize("order", [1, 2])
def test_derivative_basis_matches_central_differences(kind, order):
    rep = Representation(kind, 5, (0.5, 0.5), (9.5, 3.5), 10.0, 8.0, monotone=False)
    ctrl = rep.control_points(np.random.default_rng(4).uniform(0.0, 8.0, rep.n_var))[0]
    # 50 even parameters: none within 0.005 of a span's break (multiples of 1/4 and 1/6 here), so no
    # difference straddles the jump of a higher derivative
    m, h = 50, 1e-4
    u = np.linspace(0.0, 1.0, m)[1:-1]
    analytic = (rep.derivative_basis(m, order) @ ctrl)[1:-1]

    def at(v):
        return rep.basis_at(v) @ ctrl

    if order == 1:
        numeric = (at(u + h) - at(u - h)) / (2.0 * h)
    else:
        numeric = (at(u + h) - 2.0 * at(u) + at(u - h)) / (h * h)
    np.testing.assert_allclose(analytic, numeric, rtol=1e-4, atol=1e-3 * order)


@settings(max_examples=25, deadline=None)
@given(n=st.integers(1, 16), seed=st.integers(0, 10_000), kind=st.sampled_from(["bspline", "ppspline"]),
       monotone=st.booleans())
def test_the_written_path_stays_within_its_tolerance_of_the_curve_both_ways(n, seed, kind, monotone):
    """CONTRACT section 5: within 0.001 cell of the curve, here the curve scipy builds from the control
    points, sampled 50001 times; with fewer points than the 0.05-cell sampling wherever the curve is
    smooth enough to allow it."""
    from helpers import distance_to_polyline, scipy_curve

    rep = Representation(kind, n, (0.5, 0.5), (40.5, 25.5), 48, 32, monotone=monotone)
    rng = np.random.default_rng(seed)
    genes = rep.lower + rng.random(rep.n_var) * (rep.upper - rep.lower)
    path = rep.polyline(genes)
    ctrl = rep.control_points(genes)[0]
    curve = scipy_curve(kind, monotone, ctrl, samples=50_001)
    assert distance_to_polyline(curve, path).max() <= 0.0009 + 1e-9
    if kind == "ppspline" and monotone:  # y(x): each point's y is the spline's at its x, exactly
        from scipy.interpolate import CubicSpline

        direction = 1.0 if ctrl[-1, 0] >= ctrl[0, 0] else -1.0
        y_of_x = CubicSpline(direction * ctrl[:, 0], ctrl[:, 1], bc_type="natural")
        np.testing.assert_allclose(path[:, 1], y_of_x(direction * path[:, 0]), atol=1e-9)
    else:  # on the curve, to the fine sample's own chords (a steep y(x) makes those too long to tell)
        assert distance_to_polyline(path, curve).max() <= 1e-5
    assert np.array_equal(path[0], ctrl[0]) and np.array_equal(path[-1], ctrl[-1])
