"""Fitting a curve to a polyline (the seeds' plans, refits): least-squares genes whose curve follows it.

These functions work through the curve interface (`Representation`: decoding, span coefficients, bases)
and name no curve kind: a linear kind is fitted by tangent-distance rounds (`fit_linear`), the y(x)
PP-spline, whose spans move with its waypoints' x, by a free-knot search (`fit_y_of_x`). Each kind's
`fit` method calls the one that suits it.
"""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np
from numba import njit
from scipy.interpolate import CubicSpline
from scipy.linalg import solve_triangular
from scipy.optimize import least_squares, lsq_linear
from scipy.spatial import cKDTree

if TYPE_CHECKING:  # the curves import this module; annotations only
    from hybridplan.model.curves.base import Representation

# fit(): the weight of a sample's distance along the curve against its distance across it in each round,
# and the Newton steps that find its foot point. Over the 1001 curves the property test draws, 12 rounds
# left the worst refit 4.4% of the length off with weight 1 (refitting to the foot points), 3.2% with
# 0.1 and 1.7% with 0.01 (benchmarks/README.md, "The fit").
FIT_TANGENT_WEIGHT = 0.01
FIT_ROUNDS = 12  # fit_linear's tangent-distance rounds, unless a caller asks for fewer
FIT_NEWTON_STEPS = 3
# The monotone PP-spline's fit tries a third, slower start when its first two leave the curve more than
# this fraction of its length from the samples, and it has at most GREEDY_START_MAX_FREE waypoints: over
# the property test's curves (5 waypoints) it took the worst from 6.4% to 1.5% (28 of 1001 above 1% to
# 2), at 2.8x the time where it runs. Its cost grows with the square of the waypoints, and on lattice
# paths at 8-24 waypoints it fitted no closer than the first two starts.
GREEDY_START_ABOVE = 0.01
GREEDY_START_MAX_FREE = 8


def _samples(rep: Representation, polyline: np.ndarray, samples: int | None) -> tuple[np.ndarray, int, np.ndarray]:
    """(the polyline as floats, the sample count, the samples): `polyline (K, 2)` resampled evenly by arc
    length, `samples` points; by default 150, or one a cell on a longer route, and at least four per
    control point, so that a long route's every turn is seen and every control point is determined."""
    polyline = np.asarray(polyline, dtype=np.float64)
    if samples is None:
        length = float(np.linalg.norm(np.diff(polyline, axis=0), axis=1).sum())
        samples = max(150, 4 * rep.n_points, int(np.ceil(length)))
    return polyline, samples, resample_polyline(polyline, samples)


def fit_linear(rep: Representation, polyline: np.ndarray, samples: int | None = None,
               rounds: int = FIT_ROUNDS) -> np.ndarray:
    """Least-squares genes (2n,) of a linear kind whose curve follows `polyline (K, 2)` from start to goal.

    The polyline is resampled (`_samples`); start and goal stay fixed. The first fit pairs each sample
    with the curve point at the same fraction of the parameter. The curve's parameter is not its arc
    length, so each of `rounds` rounds then projects every sample onto the fitted curve (its foot point:
    the nearest curve point near its current parameter, so as not to jump to another stretch of the
    curve, refined by Newton steps) and fits again, minimising each sample's distance from its foot point
    across the curve and, weighted by FIT_TANGENT_WEIGHT, along it (tangent-distance minimisation: a
    Gauss-Newton step on the distances from the samples to the curve, where refitting to the foot points
    alone converges slowly). The round with the smallest two-way geometric error wins. With monotone
    decoding the result is returned in x order, as decoding would use it.
    """
    polyline, samples, pts = _samples(rep, polyline, samples)
    # The error is measured against the polyline sampled 4x as densely as the fit's samples, so that
    # a curve point between two samples is not counted off by half their spacing.
    check = cKDTree(resample_polyline(polyline, 4 * samples))
    u = np.linspace(0.0, 1.0, samples)
    probe_u = np.linspace(0.0, 1.0, max(512, 2 * samples))
    probe_basis = rep.basis_at(probe_u)
    free = least_squares_fit(rep, rep.basis_at(u), pts)
    best, best_error = free, np.inf
    for round_ in range(rounds + 1):
        ctrl = np.vstack([rep.start, free, rep.goal])
        probe = probe_basis @ ctrl
        error = _two_way_error(pts, probe, check)
        if error < best_error:
            best, best_error = free, error
        if round_ == rounds:
            break
        u = np.maximum.accumulate(probe_u[_nearest_within(pts, probe, u, probe_u, 0.1)])
        u, tangents = foot_points(rep, ctrl, pts, u)
        free = least_squares_fit(rep, rep.basis_at(u), pts, tangents)
    return best.reshape(-1)


def fit_y_of_x(rep: Representation, polyline: np.ndarray, samples: int | None = None) -> np.ndarray:
    """Least-squares genes (2n,) of the y(x) PP-spline whose curve follows `polyline (K, 2)`: its samples
    (`_samples`) fitted by `_fit_y_of_x_samples`."""
    return _fit_y_of_x_samples(rep, _samples(rep, polyline, samples)[2])


def foot_points(rep: Representation, ctrl: np.ndarray, pts: np.ndarray, u: np.ndarray,
                 steps: int = FIT_NEWTON_STEPS) -> tuple[np.ndarray, np.ndarray]:
    """(parameters (S,), unit tangents (S, 2)) of the points of the curve with control points `ctrl`
    nearest the samples `pts (S, 2)`, by Newton steps on the squared distance from parameters `u`
    (kept in [0, 1] and non-decreasing along the samples, start and goal at the ends)."""
    coef = rep.coefficients(ctrl[None])[0]  # (spans, 4, 2) in each span's own t
    width = np.diff(rep.breaks)
    for step in range(steps + 1):
        s, t = rep._span_at(u)
        c, t = coef[s], t[:, None]
        h = width[s][:, None]
        du = (c[:, 1] + t * (2.0 * c[:, 2] + 3.0 * t * c[:, 3])) / h  # dC/du
        if step == steps:
            break
        e = c[:, 0] + t * (c[:, 1] + t * (c[:, 2] + t * c[:, 3])) - pts
        d2u = (2.0 * c[:, 2] + 6.0 * t * c[:, 3]) / h ** 2
        speed2 = (du * du).sum(axis=1)
        curvature_term = speed2 + (e * d2u).sum(axis=1)
        # Past the curve's centre of curvature the Newton step points uphill: take the Gauss-Newton one.
        hessian = np.where(curvature_term > 1e-12, curvature_term, np.maximum(speed2, 1e-12))
        u = np.maximum.accumulate(np.clip(u - (e * du).sum(axis=1) / hessian, 0.0, 1.0))
        u[0], u[-1] = 0.0, 1.0
    norm = np.linalg.norm(du, axis=1, keepdims=True)
    return u, np.where(norm > 1e-12, du / np.maximum(norm, 1e-300), np.array([1.0, 0.0]))


def _fit_y_of_x_samples(rep: Representation, pts: np.ndarray) -> np.ndarray:
    """fit() for the monotone PP-spline. For given waypoint x, the best y are a linear least-squares
    problem (y(x) at the samples is linear in the waypoints' y), so only the x are searched, by
    nonlinear least squares on the vertical distances with the y solved inside (variable
    projection). Free-knot fits have many local minima, so it starts from the x the polyline `pts
    (S, 2)` has at evenly spaced arc lengths (taken x-monotone) and from evenly spaced x; when
    neither fits within GREEDY_START_ABOVE of the length, also from waypoints inserted one at a time
    where the fit so far is worst. The best fit, two-way, wins."""
    d = rep._x_direction
    lo, hi = min(rep.start[0], rep.goal[0]), max(rep.start[0], rep.goal[0])
    xs = d * np.maximum.accumulate(d * np.clip(pts[:, 0], lo, hi))
    inner = np.linspace(0.0, 1.0, rep.n_points)[1:-1]
    starts = [np.interp(inner * (len(xs) - 1), np.arange(len(xs)), xs),
              rep.start[0] + inner * (rep.goal[0] - rep.start[0])]
    probe_u = np.linspace(0.0, 1.0, 512)
    best, best_error = None, np.inf
    for free_x in starts + [None]:  # None: the greedy start, when the others fit poorly
        if free_x is None:
            length = float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())
            if best_error <= GREEDY_START_ABOVE * length or rep.n_free > GREEDY_START_MAX_FREE:
                break
            free_x = _greedy_waypoint_x(rep, pts, xs)
        else:
            free_x = _search_waypoint_x(rep, pts, xs, free_x)
        free, _ = _y_of_x_waypoints(rep, pts, xs, free_x, True)
        probe = rep.evaluate(np.vstack([rep.start, free, rep.goal]), probe_u)
        error = _two_way_error(pts, probe)
        if error < best_error:
            best, best_error = free, error
    return rep.genes_of(best)


def _y_of_x_waypoints(rep: Representation, pts: np.ndarray, xs: np.ndarray, free_x: np.ndarray,
                      bounded: bool) -> tuple[np.ndarray, np.ndarray]:
    """(free points (n, 2), vertical residuals at the samples `pts` with monotone x `xs`) of the best
    y(x) through waypoints at x `free_x`, the y within the map (`bounded`) or not."""
    d = rep._x_direction
    knots = rep.control_points(np.column_stack([free_x, np.zeros(rep.n_free)]).reshape(1, -1))[0, :, 0]
    a = CubicSpline(d * knots, np.eye(rep.n_points), bc_type="natural")(d * xs)
    rhs = pts[:, 1] - a[:, 0] * rep.start[1] - a[:, -1] * rep.goal[1]
    if bounded:  # (BVLS may end a rounding error outside its bounds; least_squares refuses such a start)
        y = np.clip(lsq_linear(a[:, 1:-1], rhs, bounds=(0.0, rep.height), method="bvls").x, 0.0, rep.height)
    else:
        y = np.linalg.lstsq(a[:, 1:-1], rhs, rcond=None)[0]
    return np.column_stack([knots[1:-1], y]), a[:, 1:-1] @ y - rhs


def _search_waypoint_x(rep: Representation, pts: np.ndarray, xs: np.ndarray, free_x: np.ndarray) -> np.ndarray:
    """The waypoint x, from `free_x`, whose y(x) fits the samples best (vertically).

    The search runs over the steps between consecutive waypoints, each at least the minimum gap, so
    that decoding never has to push waypoints apart (where it does, the residual stops changing and
    the search stalls with waypoints bunched at the gap)."""
    d = rep._x_direction
    lo, hi = min(rep.start[0], rep.goal[0]), max(rep.start[0], rep.goal[0])
    if lo == hi:  # a vertical task leaves no x to search
        return free_x
    gap = rep.min_knot_gap * (hi - lo) / (rep.n_points - 1)

    def from_steps(steps: np.ndarray) -> np.ndarray:
        return rep.start[0] + d * np.cumsum(steps)

    steps = np.maximum(np.diff(np.concatenate([[rep.start[0]], free_x])) * d, gap)
    steps = least_squares(lambda st: _y_of_x_waypoints(rep, pts, xs, from_steps(st), False)[1], steps,
                          bounds=(gap, hi - lo), max_nfev=20 * rep.n_free, xtol=1e-4, ftol=1e-6).x
    return from_steps(steps)


def _greedy_waypoint_x(rep: Representation, pts: np.ndarray, xs: np.ndarray) -> np.ndarray:
    """Waypoint x found one waypoint at a time: each goes where the vertical residual of the fit with
    the waypoints so far is largest (the first where the straight line from start to goal is
    furthest), then all of them are searched again."""
    d = rep._x_direction
    ends = d * np.array([rep.start[0], rep.goal[0]])
    residual = pts[:, 1] - np.interp(d * xs, ends, [rep.start[1], rep.goal[1]])
    free_x = np.zeros(0)
    for k in range(1, rep.n_free + 1):
        free_x = d * np.sort(d * np.append(free_x, xs[np.argmax(np.abs(residual))]))
        fewer = replace(rep, n_free=k, _bases={})
        free_x = _search_waypoint_x(fewer, pts, xs, free_x)
        residual = _y_of_x_waypoints(fewer, pts, xs, free_x, False)[1]
    return free_x


def least_squares_fit(rep: Representation, a: np.ndarray, pts: np.ndarray,
                      tangents: np.ndarray | None = None) -> np.ndarray:
    """Free points (n, 2) minimising the distances between the curve points `a @ [start; free; goal]`
    and the samples `pts (S, 2)` within the map's bounds: the plain squared distances, or with unit
    `tangents (S, 2)` the squared distance across the tangent plus FIT_TANGENT_WEIGHT times the
    squared distance along it.

    With monotone decoding, x is solved as the start's x plus increments towards the goal's x, so
    the points come out in x order between them and decoding keeps exactly the fitted curve.
    """
    n = rep.n_free
    offset = pts - np.outer(a[:, 0], rep.start) - np.outer(a[:, -1], rep.goal)  # what the free points fit
    inner = a[:, 1:-1]
    if rep.monotone:  # x = start x + d (cumulative sum of non-negative steps), d the direction to the goal
        d = rep._x_direction
        cumulative = np.tril(np.ones((n, n)))
        span = max(abs(rep.goal[0] - rep.start[0]), 1e-12)
        x_of = inner @ (d * cumulative)
        offset = offset - np.column_stack([inner.sum(axis=1) * rep.start[0], np.zeros(len(a))])
        x_upper = span
    else:
        x_of, x_upper = inner, rep.width
    if tangents is None:
        directions = [(np.array([1.0, 0.0]), 1.0), (np.array([0.0, 1.0]), 1.0)]
    else:
        normals = np.column_stack([-tangents[:, 1], tangents[:, 0]])
        directions = [(normals, 1.0), (tangents, np.sqrt(FIT_TANGENT_WEIGHT))]
    upper = np.concatenate([np.full(n, x_upper), np.full(n, rep.height)])
    # A B-spline's sample depends on four consecutive control points (the kind's span band): its normal
    # equations are banded, built from the basis' non-zeros (at 5,800 samples and 192 free points a'a by BLAS
    # took 16 ms a round, 3.8 s of a 4096 x 4096 map's fits). Monotone decoding's x (cumulative steps) makes
    # the rows dense; a natural spline's spans depend on every waypoint (no band).
    band = None if rep.monotone else rep._span_band
    reduced = None if band is None else _banded_reduced(inner, band[0].shape[1], directions, offset)
    if reduced is None:
        reduced = _reduced(*_design_rows(x_of, inner, directions, offset))
    r, c = reduced
    # The unbounded minimum, from the triangular R at once; most fits stay inside the map, and then it is
    # the bounded one. BVLS starts from it too, by an SVD of R (9 ms at 96 free points: 5 s of a 256 x 256
    # map's seeding, against 0.1 ms for this).
    try:
        z = solve_triangular(r, c)
    except np.linalg.LinAlgError:  # R singular (a'a was): BVLS's SVD copes
        z = np.full(2 * n, np.nan)
    if not (np.isfinite(z).all() and (z >= 0.0).all() and (z <= upper).all()):
        z = lsq_linear(r, c, bounds=(np.zeros(2 * n), upper), method="bvls").x
    z = np.clip(z, 0.0, upper)  # (BVLS may end a rounding error outside its bounds)
    x = rep.start[0] + d * np.minimum(cumulative @ z[:n], span) if rep.monotone else z[:n]
    return np.column_stack([x, z[n:]])


def _design_rows(x_of: np.ndarray, inner: np.ndarray, directions: list, offset: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
    """(matrix (2S, 2n), rhs (2S,)) of the fit's least-squares rows: for each direction (unit vectors v (S, 2)
    or one (2,), and a weight), weight * (v . (curve point - sample)) a sample."""
    # The rows written in place, direction by direction (the same values as stacking the products: at 5,800
    # samples and 96 free points the temporaries cost 38 ms a round, this 12)
    per_direction, n = inner.shape
    matrix = np.empty((len(directions) * per_direction, 2 * n))
    rhs = np.empty(len(directions) * per_direction)
    for k, (v, weight) in enumerate(directions):
        v = np.broadcast_to(v, (per_direction, 2))
        rows = slice(k * per_direction, (k + 1) * per_direction)
        np.multiply(v[:, :1], x_of, out=matrix[rows, :n])
        np.multiply(v[:, 1:], inner, out=matrix[rows, n:])
        matrix[rows] *= weight
        rhs[rows] = weight * (v * offset).sum(axis=1)
    return matrix, rhs


def _banded_reduced(inner: np.ndarray, width: int, directions: list, offset: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray] | None:
    """`_reduced` of `_design_rows(inner, inner, directions, offset)` from the normal equations alone, where
    every row of the basis `inner (S, n)` has its non-zeros within `width` consecutive columns: (R, c) with
    R'R = a'a and R'c = a'b, the same up to rounding. None where a row is wider or a'a is singular (the
    caller then takes the rows' QR)."""
    s, n = inner.shape
    if s == 0 or n == 0:
        return None
    nonzero = inner != 0.0
    first = nonzero.argmax(axis=1)
    last = np.where(nonzero.any(axis=1), n - 1 - nonzero[:, ::-1].argmax(axis=1), first)
    if (last - first).max() >= width:
        return None
    # a'a = sum over the rows of row' row; a sample's rows (one a direction) share its basis row, so they
    # sum into three weights of it: sum weight^2 v_x^2, v_x v_y and v_y^2
    weights = np.zeros((s, 3))
    targets = np.zeros((s, 2))
    for v, weight in directions:
        v = np.broadcast_to(v, (s, 2))
        w2 = weight * weight
        weights += w2 * np.column_stack([v[:, 0] * v[:, 0], v[:, 0] * v[:, 1], v[:, 1] * v[:, 1]])
        targets += (w2 * (v * offset).sum(axis=1))[:, None] * v
    gram = _banded_gram(inner, first, width, weights)
    try:
        r = np.linalg.cholesky(gram).T
    except np.linalg.LinAlgError:
        return None
    return r, np.linalg.solve(r.T, np.concatenate([inner.T @ targets[:, 0], inner.T @ targets[:, 1]]))


@njit(cache=True, nogil=True)
def _banded_gram(inner, first, width, weights):
    """(2n, 2n) a'a of the fit's rows from each sample's basis row `inner[i]` (non-zero within `width` columns
    from `first[i]`) and its weights (xx, xy, yy)."""
    s, n = inner.shape
    gram = np.zeros((2 * n, 2 * n))
    for i in range(s):
        wxx, wxy, wyy = weights[i, 0], weights[i, 1], weights[i, 2]
        end = min(first[i] + width, n)
        for p in range(first[i], end):
            if inner[i, p] == 0.0:
                continue
            for q in range(first[i], end):
                b = inner[i, p] * inner[i, q]
                gram[p, q] += wxx * b
                gram[p, n + q] += wxy * b
                gram[n + p, q] += wxy * b
                gram[n + p, n + q] += wyy * b
    return gram


def _reduced(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(R, c) with |a z - b|^2 = |R z - c|^2 + a constant and R square (R'R = a'a, by Cholesky; QR if
    a'a is singular to working precision). The bounded solver's every step is a least-squares solve: on R's
    2n rows instead of a's 2S a fit at 32 free points took 40% less time."""
    try:
        r = np.linalg.cholesky(a.T @ a).T
        return r, np.linalg.solve(r.T, a.T @ b)
    except np.linalg.LinAlgError:
        q, r = np.linalg.qr(a)
        return r, q.T @ b


def _two_way_error(pts: np.ndarray, probe: np.ndarray, path: cKDTree | None = None) -> float:
    """The largest distance of a sample `pts (S, 2)` from the curve points `probe (P, 2)`, or of a curve
    point from the path: `path`, a nearest-point tree of it sampled more densely than `pts`, or else the
    samples themselves (trees: a long route's thousands of samples stay cheap)."""
    path = cKDTree(pts) if path is None else path
    return float(max(cKDTree(probe).query(pts)[0].max(), path.query(probe)[0].max()))


def _nearest_within(pts: np.ndarray, probe: np.ndarray, u: np.ndarray, probe_u: np.ndarray,
                    window: float) -> np.ndarray:
    """(S,) per sample, the nearest curve point among those whose parameter (`probe_u`, increasing) is
    within `window` of the sample's `u`."""
    lo = np.searchsorted(probe_u, u - window, side="left")
    hi = np.searchsorted(probe_u, u + window, side="right")
    return _nearest_in_ranges(pts, probe, lo, hi)


@njit(cache=True, nogil=True)
def _nearest_in_ranges(pts, probe, lo, hi):
    """(S,) per sample i, the index j in [lo[i], hi[i]) of the curve point `probe[j]` nearest `pts[i]`, the
    first of equals. Scanning every j cost a fifth of the probe points a sample: on a 5,800-cell route, 18 ms
    a round of every fit. The probe points are sorted into square buckets instead; the point at the middle of
    a sample's range bounds its distance, and only the buckets within that bound are scanned (the
    same index: every point as near lies in them, and the order of equals is kept)."""
    count = probe.shape[0]
    x0, y0 = probe[:, 0].min(), probe[:, 1].min()
    span_x, span_y = probe[:, 0].max() - x0, probe[:, 1].max() - y0
    # about four points a bucket where the curve passes, and never more buckets than 12 a point
    size = max(np.sqrt(span_x * span_y / (4.0 * count)), max(span_x, span_y) / (4.0 * count), 1e-9)
    columns, rows = int(span_x / size) + 1, int(span_y / size) + 1
    bucket = np.empty(count, np.int64)
    for j in range(count):
        bucket[j] = int((probe[j, 1] - y0) / size) * columns + int((probe[j, 0] - x0) / size)
    order = np.argsort(bucket, kind="mergesort")  # stable: within a bucket, points by index
    starts = np.zeros(columns * rows + 1, np.int64)
    for j in range(count):
        starts[bucket[j] + 1] += 1
    for b in range(columns * rows):
        starts[b + 1] += starts[b]
    nearest = np.zeros(pts.shape[0], np.int64)
    for i in range(pts.shape[0]):
        if lo[i] >= hi[i]:
            continue
        px, py = pts[i, 0], pts[i, 1]
        m = (lo[i] + hi[i]) // 2
        dx = px - probe[m, 0]
        dy = py - probe[m, 1]
        best = dx * dx + dy * dy
        nearest[i] = m
        reach = np.sqrt(best) * (1.0 + 1e-12) + 1e-12  # a little beyond the bound, against rounding
        c0 = min(max(int(np.floor((px - reach - x0) / size)), 0), columns - 1)
        c1 = min(max(int(np.floor((px + reach - x0) / size)), 0), columns - 1)
        r0 = min(max(int(np.floor((py - reach - y0) / size)), 0), rows - 1)
        r1 = min(max(int(np.floor((py + reach - y0) / size)), 0), rows - 1)
        for r in range(r0, r1 + 1):
            for c in range(c0, c1 + 1):
                b = r * columns + c
                for k in range(starts[b], starts[b + 1]):
                    j = order[k]
                    if j < lo[i] or j >= hi[i]:
                        continue
                    dx = px - probe[j, 0]
                    dy = py - probe[j, 1]
                    d2 = dx * dx + dy * dy
                    if d2 < best or (d2 == best and j < nearest[i]):
                        best = d2
                        nearest[i] = j
    return nearest


def resample_polyline(polyline: np.ndarray, count: int) -> np.ndarray:
    """`count` points spaced evenly by arc length along `polyline (K, 2)`, both ends kept."""
    seg = np.linalg.norm(np.diff(polyline, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] == 0.0:
        return np.repeat(polyline[:1], count, axis=0)
    target = np.linspace(0.0, s[-1], count)
    return np.column_stack([np.interp(target, s, polyline[:, d]) for d in range(2)])
