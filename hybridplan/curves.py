"""Spline paths: genes (B, 2n) -> control points (B, n+2, 2) -> dense paths (B, M, 2), and fit().

- `bspline`: clamped uniform B-spline of order 4 (cubic) over start, n free control points, goal. With
  monotone decoding the control points are sorted by x between the start's and the goal's x, and the
  curve is x-monotone (a B-spline's x(u) is monotone when its control points' x are).
- `ppspline`: C2 natural cubic spline through start, n free waypoints, goal, parametric in a uniform
  parameter. With monotone decoding it is instead y as a C2 natural cubic spline in x, through the
  waypoints sorted by x (the paper's monotone representation): x-monotone by construction.
Genes are laid out [x1, y1, x2, y2, ...].

Every curve is piecewise cubic, one span between consecutive breaks of its parameter u in [0, 1], and
`coefficients` gives each span's power-basis coefficients. All but the monotone PP-spline are linear
in their control points for a fixed parameter grid (`linear`), so a path is `basis (M, N) @
control_points (N, 2)`, with one basis matrix per M computed once and cached.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field, replace
from functools import cache, cached_property

import numpy as np
from numba import njit
from scipy.interpolate import BSpline, CubicSpline
from scipy.linalg import solve_triangular
from scipy.optimize import least_squares, lsq_linear
from scipy.spatial import cKDTree

KINDS = ("bspline", "ppspline")
SAMPLE_SPACING = 0.05  # CONTRACT section 2: paths are sampled at most this far apart
# CONTRACT section 5: a written path stays within 0.001 cell of its curve. Chords keep within this much; the
# rest of the 0.001 is for writing coordinates to 4 decimals (at most 0.00005 x sqrt(2) off).
PATH_TOLERANCE = 0.0009
_MIN_SAMPLES = 64
_MAX_SAMPLES = 1 << 22
# A monotone PP-spline's waypoints are kept at least this fraction of (goal x - start x) / spans apart in
# x, so that every span of y(x) has a width (genes at a bound, or equal, would give none). With 1e-3,
# near-equal x let y(x) swing thousands of cells off the map (paths 1e7 cells long, a memory and time sink
# to sample); with 0.1 the longest of 2000 random 12-waypoint curves on a 30 x 24 map, all waypoints at
# one x, was 3000 cells.
_MIN_KNOT_GAP = 0.1
# fit(): the weight of a sample's distance along the curve against its distance across it in each round,
# and the Newton steps that find its foot point. Over the 1001 curves the property test draws, 12 rounds
# left the worst refit 4.4% of the length off with weight 1 (refitting to the foot points), 3.2% with
# 0.1 and 1.7% with 0.01 (benchmarks/README.md, "The fit").
FIT_TANGENT_WEIGHT = 0.01
FIT_NEWTON_STEPS = 3
# The monotone PP-spline's fit tries a third, slower start when its first two leave the curve more than
# this fraction of its length from the samples, and it has at most GREEDY_START_MAX_FREE waypoints: over
# the property test's curves (5 waypoints) it took the worst from 6.4% to 1.5% (28 of 1001 above 1% to
# 2), at 2.8x the time where it runs. Its cost grows with the square of the waypoints, and on lattice
# paths at 8-24 waypoints it fitted no closer than the first two starts.
GREEDY_START_ABOVE = 0.01
GREEDY_START_MAX_FREE = 8


def _uniform_clamped_knots(n_points: int, degree: int) -> np.ndarray:
    inner = np.linspace(0.0, 1.0, n_points - degree + 1)
    return np.concatenate([np.zeros(degree), inner, np.ones(degree)])


# A front's solutions, the fits' candidates and the replan's kept members each build a Representation of
# their own; the span matrices depend on the kind and the number of points alone, and computing them (one
# scipy design matrix per span) cost 7 s of front.html's exports for 200 paths. So they are computed once.
@cache
def _span_matrices(kind: str, n_points: int) -> np.ndarray:
    """`Representation.spans` of a linear representation of `kind` with `n_points` control points."""
    rep = Representation(kind, n_points - 2, (0.0, 0.0), (1.0, 0.0), 1.0, 1.0, monotone=False)
    breaks = rep.breaks
    t = np.array([0.0, 1.0 / 3.0, 2.0 / 3.0, 1.0])
    power_inverse = np.linalg.inv(np.vander(t, 4, increasing=True))
    mats = [power_inverse @ rep.basis_at(lo + t * (hi - lo)) for lo, hi in zip(breaks[:-1], breaks[1:])]
    spans = np.ascontiguousarray(np.array(mats))
    spans.setflags(write=False)
    return spans


@cache
def _span_band(kind: str, n_points: int) -> tuple[np.ndarray, np.ndarray] | None:
    """`Representation._span_band` of a linear representation of `kind` with `n_points` control points."""
    spans = _span_matrices(kind, n_points)
    used = np.abs(spans).max(axis=1) > 0.0  # (S, N)
    width = int(used.sum(axis=1).max())
    if width >= n_points:
        return None
    first = np.clip(np.argmax(used, axis=1), 0, n_points - width)
    columns = first[:, None] + np.arange(width)[None]
    band = np.take_along_axis(spans, columns[:, None, :], axis=2)
    columns.setflags(write=False)
    band.setflags(write=False)
    return columns, band


@dataclass(frozen=True, eq=False)
class Representation:
    """How genes become a curve from `start` to `goal` inside a `width` x `height` map."""

    kind: str
    n_free: int
    start: tuple[float, float]
    goal: tuple[float, float]
    width: float
    height: float
    monotone: bool = True
    _bases: dict = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"unknown representation {self.kind!r}")
        if self.n_free < 1:
            raise ValueError("n_free must be at least 1")

    @property
    def n_points(self) -> int:
        return self.n_free + 2

    @property
    def n_var(self) -> int:
        return 2 * self.n_free

    @property
    def linear(self) -> bool:
        """Whether the curve is `basis @ control points` for a fixed basis (all but the monotone PP-spline,
        whose spans are where its waypoints' x are)."""
        return not self.y_of_x

    @property
    def y_of_x(self) -> bool:
        """The monotone PP-spline: y as a natural cubic spline in x through x-sorted waypoints."""
        return self.kind == "ppspline" and self.monotone

    @property
    def _x_direction(self) -> float:
        """+1 if the goal lies right of the start (a y(x) curve runs in increasing x), else -1."""
        return 1.0 if self.goal[0] >= self.start[0] else -1.0

    @property
    def lower(self) -> np.ndarray:
        if self.monotone:  # an x-monotone curve stays between the start's and the goal's x
            return np.tile([min(self.start[0], self.goal[0]), 0.0], self.n_free)
        return np.zeros(self.n_var)

    @property
    def upper(self) -> np.ndarray:
        if self.monotone:
            return np.tile([max(self.start[0], self.goal[0]), self.height], self.n_free)
        return np.tile([self.width, self.height], self.n_free)

    def control_points(self, genes: np.ndarray) -> np.ndarray:
        """genes (B, 2n) -> control points (B, n+2, 2), start and goal fixed.

        With monotone decoding the free points are sorted by x in the direction from start to goal and
        taken into the x range between them (their genes' bounds), so that x never turns back. A monotone
        PP-spline's waypoints are also pushed apart where they are closer than `_MIN_KNOT_GAP` allows (waypoints
        that already keep that gap are left exactly as they are, so decoding control points as genes
        gives the same curve)."""
        genes = np.atleast_2d(np.asarray(genes, dtype=np.float64))
        free = genes.reshape(len(genes), self.n_free, 2)
        if self.monotone:
            free = np.take_along_axis(free, self.decoded_order(genes)[:, :, None], axis=1)
            lo, hi = sorted((self.start[0], self.goal[0]))
            free = np.concatenate([np.clip(free[:, :, :1], lo, hi), free[:, :, 1:]], axis=2)
        b = len(genes)
        start = np.broadcast_to(np.asarray(self.start, dtype=np.float64), (b, 1, 2))
        goal = np.broadcast_to(np.asarray(self.goal, dtype=np.float64), (b, 1, 2))
        ctrl = np.concatenate([start, free, goal], axis=1)
        if self.y_of_x:
            ctrl[:, :, 0] = self._spread_knots(ctrl[:, :, 0])
        return ctrl

    def decoded_order(self, genes: np.ndarray) -> np.ndarray:
        """(B, n): the free points of `genes (B, 2n)` in the order monotone decoding puts them, by x in
        the direction from start to goal (stable)."""
        free_x = np.atleast_2d(np.asarray(genes, dtype=np.float64)).reshape(-1, self.n_free, 2)[:, :, 0]
        return np.argsort(free_x * self._x_direction, axis=1, kind="stable")

    def _spread_knots(self, x: np.ndarray) -> np.ndarray:
        """(B, N) sorted waypoint x -> strictly monotone x from start to goal, consecutive ones at least
        the minimum gap apart: a forward pass moves each that is too close to the previous one to a gap
        after it, and a backward pass each too close to the next one (the goal first) to a gap before it.
        A waypoint is moved only if it is closer than the gap by more than a millionth of it, so x that
        already keep the gaps, and x decoded once, come out unchanged."""
        d = self._x_direction
        s = d * x  # increasing from start to goal
        n = x.shape[1]
        gap = _MIN_KNOT_GAP * abs(self.goal[0] - self.start[0]) / (n - 1)
        slack = 1e-6 * gap
        for k in range(1, n - 1):
            s[:, k] = np.where(s[:, k] < s[:, k - 1] + gap - slack, s[:, k - 1] + gap, s[:, k])
        for k in range(n - 2, 0, -1):
            s[:, k] = np.where(s[:, k] > s[:, k + 1] - gap + slack, s[:, k + 1] - gap, s[:, k])
        return d * s

    def coefficients(self, ctrl: np.ndarray) -> np.ndarray:
        """(B, S, 4, 2) power-basis coefficients of every span of the curves with control points
        `ctrl (B, N, 2)`: on span s, C(t) = sum_r coef[b, s, r] t^r for t in [0, 1]."""
        ctrl = np.asarray(ctrl, dtype=np.float64)
        if self.linear:
            band = self._span_band
            if band is None:
                return np.matmul(self.spans[None], ctrl[:, None])  # (1, S, 4, N) @ (B, 1, N, 2)
            return _banded_coefficients(band[0], band[1], ctrl)
        x, y = ctrl[:, :, 0], ctrl[:, :, 1]
        h = np.diff(x, axis=1)  # (B, S), signed: the spans' widths in x
        m = _natural_second_derivatives(self._x_direction * x, y)  # d^2 y / dx^2 at the waypoints
        h2 = h * h
        coef = np.zeros((len(ctrl), h.shape[1], 4, 2))
        coef[:, :, 0, 0] = x[:, :-1]
        coef[:, :, 1, 0] = h  # x(t) = x_k + t h_k: linear in t
        coef[:, :, 0, 1] = y[:, :-1]
        coef[:, :, 1, 1] = np.diff(y, axis=1) - h2 * (2.0 * m[:, :-1] + m[:, 1:]) / 6.0
        coef[:, :, 2, 1] = h2 * m[:, :-1] / 2.0
        coef[:, :, 3, 1] = h2 * (m[:, 1:] - m[:, :-1]) / 6.0
        return coef

    def _span_at(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(span index, parameter t in [0, 1] within it) of each of the parameters `u (M,)`."""
        u = np.clip(np.asarray(u, dtype=np.float64), 0.0, 1.0)
        breaks = self.breaks
        s = np.clip(np.searchsorted(breaks, u, side="right") - 1, 0, len(breaks) - 2)
        return s, (u - breaks[s]) / (breaks[s + 1] - breaks[s])

    def points(self, ctrl: np.ndarray, u: np.ndarray) -> np.ndarray:
        """(B, M, 2) the curves with control points `ctrl (B, N, 2)` at parameters `u (M,)`."""
        s, t = self._span_at(u)
        t = t[None, :, None]
        c = self.coefficients(ctrl)[:, s]  # (B, M, 4, 2)
        return c[:, :, 0] + t * (c[:, :, 1] + t * (c[:, :, 2] + t * c[:, :, 3]))

    def headings(self, ctrl: np.ndarray, u: np.ndarray) -> np.ndarray:
        """(M,) the direction (radians, from +x) of the curve with control points `ctrl (N, 2)` at
        parameters `u (M,)`, from the span polynomials' derivative (the parameter runs from start to
        goal, so dC/dt points along the path)."""
        s, t = self._span_at(u)
        t = t[:, None]
        c = self.coefficients(np.asarray(ctrl, dtype=np.float64)[None])[0, s]  # (M, 4, 2)
        d = c[:, 1] + t * (2.0 * c[:, 2] + 3.0 * t * c[:, 3])
        return np.arctan2(d[:, 1], d[:, 0])

    def genes_of(self, free: np.ndarray) -> np.ndarray:
        """(2n,) genes that decode to the free control points `free (n, 2)` (given in decoded order)."""
        return np.asarray(free, dtype=np.float64).reshape(-1)

    def _require_linear(self) -> None:
        if not self.linear:
            raise ValueError("a monotone PP-spline is not linear in its control points: use points() "
                             "or y_basis()")

    def y_basis(self, x_knots: np.ndarray, u: np.ndarray, order: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """For a monotone PP-spline with waypoints at `x_knots (N,)` (decoded): (d^order x / du^order (M,),
        (M, N) matrix A) with d^order y / du^order = A @ the waypoints' y, at parameters `u (M,)`, for
        order 0, 1 or 2 (x is linear on each span, so its second derivative is 0).
        With x held, y is linear in the waypoints' y: what refinement moves."""
        d = self._x_direction
        x_knots = np.asarray(x_knots, dtype=np.float64)
        u = np.clip(np.asarray(u, dtype=np.float64), 0.0, 1.0)
        n = len(x_knots)
        s = np.clip(np.floor(u * (n - 1)).astype(np.int64), 0, n - 2)
        t = u * (n - 1) - s
        h = np.diff(x_knots)[s]
        x_du = h * (n - 1)  # dx/du, constant on a span
        x = x_knots[s] + t * h
        cardinal = CubicSpline(d * x_knots, np.eye(n), bc_type="natural")
        a = cardinal(d * x, order) * (d * x_du[:, None]) ** order
        return (x, x_du, np.zeros_like(x))[order], a

    def basis_at(self, u: np.ndarray) -> np.ndarray:
        """(len(u), N): curve(u) = basis @ control_points for parameters u in [0, 1]."""
        self._require_linear()
        u = np.clip(np.asarray(u, dtype=np.float64), 0.0, 1.0)
        n = self.n_points
        if self.kind == "bspline":
            degree = min(3, n - 1)
            knots = _uniform_clamped_knots(n, degree)
            return BSpline.design_matrix(u, knots, degree).toarray()
        spline = CubicSpline(np.arange(n, dtype=np.float64), np.eye(n), bc_type="natural")
        return spline(u * (n - 1))

    @cached_property
    def breaks(self) -> np.ndarray:
        """The parameters where one cubic span ends and the next begins, 0 and 1 included."""
        n = self.n_points
        if self.kind == "bspline":
            return np.unique(_uniform_clamped_knots(n, min(3, n - 1)))
        return np.linspace(0.0, 1.0, n)

    def evaluate(self, ctrl: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Points (M, 2) of the curve with control points `ctrl (N, 2)` at parameters `u (M,)`, from the
        span polynomials (for a linear representation the same curve as `basis_at(u) @ ctrl`)."""
        return self.points(np.asarray(ctrl, dtype=np.float64)[None], u)[0]

    @property
    def spans(self) -> np.ndarray:
        """(S, 4, N) power-basis matrices: on span s, C(t) = [1, t, t^2, t^3] @ spans[s] @ control points.

        Both representations are piecewise cubic in their parameter (B-spline: between knots; PP-spline:
        between waypoints), so four samples per span determine each matrix exactly. Linear
        representations only. Shared by every representation of the same kind and size (`_span_matrices`).
        """
        self._require_linear()
        return _span_matrices(self.kind, self.n_points)

    @property
    def _span_band(self) -> tuple[np.ndarray, np.ndarray] | None:
        """(columns (S, w), matrices (S, 4, w)): the control points each span depends on, when there are
        fewer of them than all (w = 4 for a cubic B-spline); None for a natural spline (every span
        depends on every waypoint)."""
        self._require_linear()
        return _span_band(self.kind, self.n_points)

    def max_curvature(self, genes: np.ndarray, samples_per_span: int = 65) -> np.ndarray:
        """(B,) the largest curvature |x'y'' - y'x''| / |C'|^3 (1/cell) of each curve, from the exact
        span polynomials sampled `samples_per_span` times per span; a cusp (|C'| = 0) counts as infinite."""
        coef = self.coefficients(self.control_points(genes))  # (B, S, 4, 2): a0 .. a3 per span
        return _max_curvature(coef, np.linspace(0.0, 1.0, samples_per_span))

    def derivative_basis(self, m: int, order: int) -> np.ndarray:
        """(m, N): d^order C / du^order at m evenly spaced parameters = this matrix @ control points."""
        self._require_linear()
        u = np.linspace(0.0, 1.0, m)
        n = self.n_points
        if self.kind == "bspline":
            degree = min(3, n - 1)
            knots = _uniform_clamped_knots(n, degree)
            return np.column_stack([BSpline(knots, np.eye(n)[k], degree).derivative(order)(u) for k in range(n)])
        spline = CubicSpline(np.arange(n, dtype=np.float64), np.eye(n), bc_type="natural")
        return spline(u * (n - 1), order) * (n - 1) ** order

    def basis(self, m: int) -> np.ndarray:
        """Cached (m, N) basis at m parameters spaced evenly over [0, 1]."""
        self._require_linear()
        if m not in self._bases:
            matrix = self.basis_at(np.linspace(0.0, 1.0, m))
            matrix.setflags(write=False)
            self._bases[m] = matrix
        return self._bases[m]

    def curve(self, ctrl: np.ndarray, m: int) -> np.ndarray:
        """control points (B, N, 2) -> points (B, m, 2) at evenly spaced parameters, from the span
        polynomials: a dense (m, N) basis would take m x N x 8 bytes (100 MB for a 3000-cell route sampled
        at 0.025 with 96 control points)."""
        return self.points(ctrl, np.linspace(0.0, 1.0, m))

    def subdivided(self) -> tuple[Representation, np.ndarray]:
        """(the B-spline with every span split at its middle, `matrix (2n + 3, n + 2)`): 2n - 1 free
        points, and its control points = matrix @ these control points for the same curve.

        Knot insertion: the curves with half the knot spacing include every curve of this one, so a
        least-squares fit at more parameters than points reproduces a curve exactly (to rounding).
        Each new point is an average of neighbouring old ones, so x-sorted free points stay sorted.
        """
        if self.kind != "bspline":
            raise ValueError("only a B-spline subdivides into the same curve")
        finer = replace(self, n_free=2 * self.n_free - 1, _bases={})
        u = np.linspace(0.0, 1.0, 8 * finer.n_points)
        matrix, *_ = np.linalg.lstsq(finer.basis_at(u), self.basis_at(u), rcond=None)
        matrix[np.abs(matrix) < 1e-12] = 0.0
        return finer, matrix

    def _speed_bound(self, ctrl: np.ndarray) -> np.ndarray:
        """(B,) an upper bound of |dC/du| over u in [0, 1] for B-spline control points (B, N, 2)."""
        n = self.n_points
        degree = min(3, n - 1)
        knots = _uniform_clamped_knots(n, degree)
        span = knots[degree + 1:degree + n] - knots[1:n]  # t_{i+k+1} - t_{i+1}, i = 0 .. n-2
        diff = np.sqrt((np.diff(ctrl, axis=1) ** 2).sum(axis=2))
        return (degree * diff / span).max(axis=1)

    def dense_groups(self, genes: np.ndarray, spacing: float = SAMPLE_SPACING
                     ) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        """Yield (indices, paths (b, M, 2)) covering every gene row, consecutive points <= spacing apart.

        Each path gets the smallest power-of-two M that meets the spacing, so a long wild path
        does not make the whole batch dense; paths of the same M are evaluated together.
        """
        ctrl = self.control_points(genes)
        if self.kind == "bspline":
            # A B-spline's derivative is a B-spline whose control points bound its speed (convex hull),
            # so this M meets the spacing without sampling first; the check below then always passes.
            speed = self._speed_bound(ctrl)
            guess = np.maximum(_MIN_SAMPLES, speed / spacing + 1.0)
        else:
            # A coarse sample tells how far apart points are; scale M from it, then check below.
            coarse = self.curve(ctrl, _MIN_SAMPLES)
            gap = np.sqrt((np.diff(coarse, axis=1) ** 2).sum(axis=2)).max(axis=1)
            guess = np.maximum(_MIN_SAMPLES, 1.25 * _MIN_SAMPLES * gap / spacing)
        level = np.ceil(np.log2(guess)).astype(np.int64)
        pending = np.arange(len(ctrl))
        while len(pending):
            retry = []
            groups = [(lv, pending[level[pending] == lv]) for lv in np.unique(level[pending])]
            for lv, idx in groups:
                m = 1 << int(lv)
                paths = self.curve(ctrl[idx], m)
                if self.kind == "bspline":
                    ok = np.ones(len(idx), dtype=bool)  # guaranteed by the speed bound
                else:
                    gap = np.sqrt((np.diff(paths, axis=1) ** 2).sum(axis=2)).max(axis=1)
                    ok = (gap <= spacing) | (m >= _MAX_SAMPLES)
                if ok.any():
                    yield idx[ok], paths[ok]
                retry.append(idx[~ok])
                level[idx[~ok]] += 1
            pending = np.concatenate(retry)

    def dense_path(self, genes: np.ndarray, spacing: float = SAMPLE_SPACING) -> np.ndarray:
        """One path (M, 2) on the curve, consecutive points at most `spacing` apart, spaced by arc length.

        Parameters are placed evenly in arc length (found on a 2x finer sample), so a path has about
        length / spacing points rather than as many as its fastest stretch would need everywhere.
        """
        (_, fine), = self.dense_groups(np.atleast_2d(genes), spacing / 2.0)
        fine = fine[0]
        u_fine = np.linspace(0.0, 1.0, len(fine))
        arc = np.concatenate([[0.0], np.cumsum(np.sqrt((np.diff(fine, axis=0) ** 2).sum(axis=1)))])
        count = int(np.ceil(arc[-1] / (0.9 * spacing))) + 1
        u = np.interp(np.linspace(0.0, arc[-1], max(count, 2)), arc, u_fine)
        path = self.evaluate(self.control_points(np.atleast_2d(genes))[0], u)
        if np.sqrt((np.diff(path, axis=0) ** 2).sum(axis=1)).max(initial=0.0) > spacing:
            return fine  # the even-parameter sample always meets the spacing
        return path

    def polyline(self, genes: np.ndarray, tolerance: float = PATH_TOLERANCE) -> np.ndarray:
        """One path (M, 2) from start to goal whose chords stay within `tolerance` of the curve: few points
        where the curve is straight, more where it bends.

        On each span the curve is a cubic in the span parameter t, so C'' is linear in t and its length is
        largest at an end of the span. A chord over a parameter step dt strays from the arc by at most
        dt^2 / 8 x max |C''| (linear interpolation's error bound), so each span is cut into
        ceil(sqrt(max |C''| / (8 tolerance))) equal steps.
        """
        ctrl = self.control_points(np.atleast_2d(genes))
        coef = self.coefficients(ctrl)[0]  # (S, 4, 2)
        bend = np.maximum(np.linalg.norm(2.0 * coef[:, 2], axis=1),
                          np.linalg.norm(2.0 * coef[:, 2] + 6.0 * coef[:, 3], axis=1))
        steps = np.maximum(1, np.ceil(np.sqrt(bend / (8.0 * tolerance)))).astype(np.int64)
        span = np.repeat(np.arange(len(coef)), steps)
        first = np.concatenate([[0], np.cumsum(steps)[:-1]])
        t = ((np.arange(len(span)) - first[span]) / steps[span])[:, None]
        c = coef[span]
        path = np.empty((len(span) + 1, 2))
        path[:-1] = c[:, 0] + t * (c[:, 1] + t * (c[:, 2] + t * c[:, 3]))
        path[0], path[-1] = ctrl[0, 0], ctrl[0, -1]
        return path

    def fit(self, polyline: np.ndarray, samples: int | None = None, rounds: int = 12) -> np.ndarray:
        """Least-squares genes (2n,) whose curve follows `polyline (K, 2)` from start to goal.

        The polyline is resampled evenly by arc length (`samples` points; by default 150, or one a cell
        on a longer route, and at least four per control point, so that a long route's every turn is
        seen and every control point is determined); start and goal stay fixed. The first fit pairs each
        sample with the curve point at the same fraction of the parameter. The curve's parameter is not
        its arc length, so each of `rounds` rounds then projects every sample onto the fitted curve (its
        foot point: the nearest curve point near its current parameter, so as not to jump to another
        stretch of the curve, refined by Newton steps) and fits again, minimising each sample's distance
        from its foot point across the curve and, weighted by FIT_TANGENT_WEIGHT, along it
        (tangent-distance minimisation: a Gauss-Newton step on the distances from the samples to the
        curve, where refitting to the foot points alone converges slowly). The round with the smallest
        two-way geometric error wins. With monotone decoding the result is returned in x order, as
        decoding would use it.
        """
        polyline = np.asarray(polyline, dtype=np.float64)
        if samples is None:
            length = float(np.linalg.norm(np.diff(polyline, axis=0), axis=1).sum())
            samples = max(150, 4 * self.n_points, int(np.ceil(length)))
        pts = resample_polyline(polyline, samples)
        if self.y_of_x:
            return self._fit_y_of_x(pts)
        # The error is measured against the polyline sampled 4x as densely as the fit's samples, so that
        # a curve point between two samples is not counted off by half their spacing.
        check = cKDTree(resample_polyline(polyline, 4 * samples))
        u = np.linspace(0.0, 1.0, samples)
        probe_u = np.linspace(0.0, 1.0, max(512, 2 * samples))
        probe_basis = self.basis_at(probe_u)
        free = self._least_squares(self.basis_at(u), pts)
        best, best_error = free, np.inf
        for round_ in range(rounds + 1):
            ctrl = np.vstack([self.start, free, self.goal])
            probe = probe_basis @ ctrl
            error = _two_way_error(pts, probe, check)
            if error < best_error:
                best, best_error = free, error
            if round_ == rounds:
                break
            u = np.maximum.accumulate(probe_u[_nearest_within(pts, probe, u, probe_u, 0.1)])
            u, tangents = self._foot_points(ctrl, pts, u)
            free = self._least_squares(self.basis_at(u), pts, tangents)
        return best.reshape(-1)

    def _foot_points(self, ctrl: np.ndarray, pts: np.ndarray, u: np.ndarray,
                     steps: int = FIT_NEWTON_STEPS) -> tuple[np.ndarray, np.ndarray]:
        """(parameters (S,), unit tangents (S, 2)) of the points of the curve with control points `ctrl`
        nearest the samples `pts (S, 2)`, by Newton steps on the squared distance from parameters `u`
        (kept in [0, 1] and non-decreasing along the samples, start and goal at the ends)."""
        coef = self.coefficients(ctrl[None])[0]  # (spans, 4, 2) in each span's own t
        width = np.diff(self.breaks)
        for step in range(steps + 1):
            s, t = self._span_at(u)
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

    def _fit_y_of_x(self, pts: np.ndarray) -> np.ndarray:
        """fit() for the monotone PP-spline. For given waypoint x, the best y are a linear least-squares
        problem (y(x) at the samples is linear in the waypoints' y), so only the x are searched, by
        nonlinear least squares on the vertical distances with the y solved inside (variable
        projection). Free-knot fits have many local minima, so it starts from the x the polyline `pts
        (S, 2)` has at evenly spaced arc lengths (taken x-monotone) and from evenly spaced x; when
        neither fits within GREEDY_START_ABOVE of the length, also from waypoints inserted one at a time
        where the fit so far is worst. The best fit, two-way, wins."""
        d = self._x_direction
        lo, hi = min(self.start[0], self.goal[0]), max(self.start[0], self.goal[0])
        xs = d * np.maximum.accumulate(d * np.clip(pts[:, 0], lo, hi))
        inner = np.linspace(0.0, 1.0, self.n_points)[1:-1]
        starts = [np.interp(inner * (len(xs) - 1), np.arange(len(xs)), xs),
                  self.start[0] + inner * (self.goal[0] - self.start[0])]
        probe_u = np.linspace(0.0, 1.0, 512)
        best, best_error = None, np.inf
        for free_x in starts + [None]:  # None: the greedy start, when the others fit poorly
            if free_x is None:
                length = float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())
                if best_error <= GREEDY_START_ABOVE * length or self.n_free > GREEDY_START_MAX_FREE:
                    break
                free_x = self._greedy_waypoint_x(pts, xs)
            else:
                free_x = self._search_waypoint_x(pts, xs, free_x)
            free, _ = self._y_of_x_waypoints(pts, xs, free_x, True)
            probe = self.evaluate(np.vstack([self.start, free, self.goal]), probe_u)
            error = _two_way_error(pts, probe)
            if error < best_error:
                best, best_error = free, error
        return self.genes_of(best)

    def _y_of_x_waypoints(self, pts: np.ndarray, xs: np.ndarray, free_x: np.ndarray,
                          bounded: bool) -> tuple[np.ndarray, np.ndarray]:
        """(free points (n, 2), vertical residuals at the samples `pts` with monotone x `xs`) of the best
        y(x) through waypoints at x `free_x`, the y within the map (`bounded`) or not."""
        d = self._x_direction
        knots = self.control_points(np.column_stack([free_x, np.zeros(self.n_free)]).reshape(1, -1))[0, :, 0]
        a = CubicSpline(d * knots, np.eye(self.n_points), bc_type="natural")(d * xs)
        rhs = pts[:, 1] - a[:, 0] * self.start[1] - a[:, -1] * self.goal[1]
        if bounded:  # (BVLS may end a rounding error outside its bounds; least_squares refuses such a start)
            y = np.clip(lsq_linear(a[:, 1:-1], rhs, bounds=(0.0, self.height), method="bvls").x, 0.0, self.height)
        else:
            y = np.linalg.lstsq(a[:, 1:-1], rhs, rcond=None)[0]
        return np.column_stack([knots[1:-1], y]), a[:, 1:-1] @ y - rhs

    def _search_waypoint_x(self, pts: np.ndarray, xs: np.ndarray, free_x: np.ndarray) -> np.ndarray:
        """The waypoint x, from `free_x`, whose y(x) fits the samples best (vertically).

        The search runs over the steps between consecutive waypoints, each at least the minimum gap, so
        that decoding never has to push waypoints apart (where it does, the residual stops changing and
        the search stalls with waypoints bunched at the gap)."""
        d = self._x_direction
        lo, hi = min(self.start[0], self.goal[0]), max(self.start[0], self.goal[0])
        if lo == hi:  # a vertical task leaves no x to search
            return free_x
        gap = _MIN_KNOT_GAP * (hi - lo) / (self.n_points - 1)

        def from_steps(steps: np.ndarray) -> np.ndarray:
            return self.start[0] + d * np.cumsum(steps)

        steps = np.maximum(np.diff(np.concatenate([[self.start[0]], free_x])) * d, gap)
        steps = least_squares(lambda st: self._y_of_x_waypoints(pts, xs, from_steps(st), False)[1], steps,
                              bounds=(gap, hi - lo), max_nfev=20 * self.n_free, xtol=1e-4, ftol=1e-6).x
        return from_steps(steps)

    def _greedy_waypoint_x(self, pts: np.ndarray, xs: np.ndarray) -> np.ndarray:
        """Waypoint x found one waypoint at a time: each goes where the vertical residual of the fit with
        the waypoints so far is largest (the first where the straight line from start to goal is
        furthest), then all of them are searched again."""
        d = self._x_direction
        ends = d * np.array([self.start[0], self.goal[0]])
        residual = pts[:, 1] - np.interp(d * xs, ends, [self.start[1], self.goal[1]])
        free_x = np.zeros(0)
        for k in range(1, self.n_free + 1):
            free_x = d * np.sort(d * np.append(free_x, xs[np.argmax(np.abs(residual))]))
            fewer = replace(self, n_free=k, _bases={})
            free_x = fewer._search_waypoint_x(pts, xs, free_x)
            residual = fewer._y_of_x_waypoints(pts, xs, free_x, False)[1]
        return free_x

    def _least_squares(self, a: np.ndarray, pts: np.ndarray, tangents: np.ndarray | None = None) -> np.ndarray:
        """Free points (n, 2) minimising the distances between the curve points `a @ [start; free; goal]`
        and the samples `pts (S, 2)` within the map's bounds: the plain squared distances, or with unit
        `tangents (S, 2)` the squared distance across the tangent plus FIT_TANGENT_WEIGHT times the
        squared distance along it.

        With monotone decoding, x is solved as the start's x plus increments towards the goal's x, so
        the points come out in x order between them and decoding keeps exactly the fitted curve.
        """
        n = self.n_free
        offset = pts - np.outer(a[:, 0], self.start) - np.outer(a[:, -1], self.goal)  # what the free points fit
        inner = a[:, 1:-1]
        if self.monotone:  # x = start x + d (cumulative sum of non-negative steps), d the direction to the goal
            d = self._x_direction
            cumulative = np.tril(np.ones((n, n)))
            span = max(abs(self.goal[0] - self.start[0]), 1e-12)
            x_of = inner @ (d * cumulative)
            offset = offset - np.column_stack([inner.sum(axis=1) * self.start[0], np.zeros(len(a))])
            x_upper = span
        else:
            x_of, x_upper = inner, self.width
        if tangents is None:
            directions = [(np.array([1.0, 0.0]), 1.0), (np.array([0.0, 1.0]), 1.0)]
        else:
            normals = np.column_stack([-tangents[:, 1], tangents[:, 0]])
            directions = [(normals, 1.0), (tangents, np.sqrt(FIT_TANGENT_WEIGHT))]
        rows, rhs = [], []
        for v, weight in directions:
            v = np.broadcast_to(v, (len(a), 2))
            rows.append(weight * np.hstack([v[:, :1] * x_of, v[:, 1:] * inner]))
            rhs.append(weight * (v * offset).sum(axis=1))
        upper = np.concatenate([np.full(n, x_upper), np.full(n, self.height)])
        r, c = _reduced(np.vstack(rows), np.concatenate(rhs))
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
        x = self.start[0] + d * np.minimum(cumulative @ z[:n], span) if self.monotone else z[:n]
        return np.column_stack([x, z[n:]])


@njit(cache=True)
def _max_curvature(coef: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(B,) max over spans and parameters `t` of |x'y'' - y'x''| / |C'|^3 for span coefficients
    `coef (B, S, 4, 2)`; infinite where |C'| <= 1e-9 (a cusp). A loop: the vectorised form made
    (B, S, T, 2) temporaries, a sixth of a refinement's time at 190 curves of 93 spans."""
    out = np.zeros(coef.shape[0])
    for b in range(coef.shape[0]):
        worst = 0.0
        for s in range(coef.shape[1]):
            for tk in t:
                dx = coef[b, s, 1, 0] + 2.0 * coef[b, s, 2, 0] * tk + 3.0 * coef[b, s, 3, 0] * tk * tk
                dy = coef[b, s, 1, 1] + 2.0 * coef[b, s, 2, 1] * tk + 3.0 * coef[b, s, 3, 1] * tk * tk
                ddx = 2.0 * coef[b, s, 2, 0] + 6.0 * coef[b, s, 3, 0] * tk
                ddy = 2.0 * coef[b, s, 2, 1] + 6.0 * coef[b, s, 3, 1] * tk
                speed = np.sqrt(dx * dx + dy * dy)
                kappa = np.inf if speed <= 1e-9 else abs(dx * ddy - dy * ddx) / speed**3
                worst = max(worst, kappa)
        out[b] = worst
    return out


@njit(cache=True)
def _banded_coefficients(columns: np.ndarray, matrices: np.ndarray, ctrl: np.ndarray) -> np.ndarray:
    """(B, S, 4, 2): span s of curve b is matrices[s] @ ctrl[b, columns[s]] (a B-spline's spans each
    depend on a few consecutive control points; numpy's batched matmul of 4 x 4 blocks is several
    times slower than this loop)."""
    b, (s, r, w) = ctrl.shape[0], matrices.shape
    out = np.zeros((b, s, r, ctrl.shape[2]))
    for i in range(b):
        for j in range(s):
            for q in range(w):
                c = columns[j, q]
                for k in range(r):
                    m = matrices[j, k, q]
                    for d in range(ctrl.shape[2]):
                        out[i, j, k, d] += m * ctrl[i, c, d]
    return out


def _natural_second_derivatives(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """(B, K) second derivatives d^2 y / dx^2 at the knots of the natural cubic splines through
    (x, y) (B, K), x strictly increasing along each row: the tridiagonal system of the spline's C2
    conditions, zero at both ends, solved by the Thomas algorithm over the whole batch at once
    (it is diagonally dominant, so no pivoting is needed)."""
    h = np.diff(x, axis=1)
    slope = np.diff(y, axis=1) / h
    second = np.zeros_like(x)
    n = x.shape[1] - 2
    if n < 1:
        return second
    sub, diag, sup = h[:, :-1], 2.0 * (h[:, :-1] + h[:, 1:]), h[:, 1:]
    rhs = 6.0 * np.diff(slope, axis=1)
    c, r = np.empty_like(diag), np.empty_like(rhs)
    c[:, 0], r[:, 0] = sup[:, 0] / diag[:, 0], rhs[:, 0] / diag[:, 0]
    for k in range(1, n):
        den = diag[:, k] - sub[:, k] * c[:, k - 1]
        c[:, k] = sup[:, k] / den
        r[:, k] = (rhs[:, k] - sub[:, k] * r[:, k - 1]) / den
    second[:, n] = r[:, n - 1]
    for k in range(n - 2, -1, -1):
        second[:, k + 1] = r[:, k] - c[:, k] * second[:, k + 2]
    return second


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
    nearest = np.zeros(pts.shape[0], np.int64)
    for i in range(pts.shape[0]):
        best = np.inf
        for j in range(lo[i], hi[i]):
            dx = pts[i, 0] - probe[j, 0]
            dy = pts[i, 1] - probe[j, 1]
            d2 = dx * dx + dy * dy
            if d2 < best:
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
