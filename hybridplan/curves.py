"""Spline paths: genes (B, 2n) -> control points (B, n+2, 2) -> dense paths (B, M, 2), and fit().

Both representations are linear in their control points for a fixed parameter grid, so a path is
`basis (M, N) @ control_points (N, 2)`, with one basis matrix per M computed once and cached.
- `bspline`: clamped uniform B-spline of order 4 (cubic) over start, n free control points, goal.
- `ppspline`: C2 natural cubic spline through start, n free waypoints, goal (uniform parameter).
Genes are laid out [x1, y1, x2, y2, ...]; with monotone decoding the free points are sorted by x.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from numba import njit
from scipy.interpolate import BSpline, CubicSpline
from scipy.optimize import lsq_linear

KINDS = ("bspline", "ppspline")
SAMPLE_SPACING = 0.05  # CONTRACT section 2: paths are sampled at most this far apart
_MIN_SAMPLES = 64
_MAX_SAMPLES = 1 << 22


def _uniform_clamped_knots(n_points: int, degree: int) -> np.ndarray:
    inner = np.linspace(0.0, 1.0, n_points - degree + 1)
    return np.concatenate([np.zeros(degree), inner, np.ones(degree)])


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
    def lower(self) -> np.ndarray:
        return np.zeros(self.n_var)

    @property
    def upper(self) -> np.ndarray:
        return np.tile([self.width, self.height], self.n_free)

    def control_points(self, genes: np.ndarray) -> np.ndarray:
        """genes (B, 2n) -> control points (B, n+2, 2), start and goal fixed, sorted by x if monotone."""
        genes = np.atleast_2d(np.asarray(genes, dtype=np.float64))
        free = genes.reshape(len(genes), self.n_free, 2)
        if self.monotone:
            order = np.argsort(free[:, :, 0], axis=1, kind="stable")
            free = np.take_along_axis(free, order[:, :, None], axis=1)
        b = len(genes)
        start = np.broadcast_to(np.asarray(self.start, dtype=np.float64), (b, 1, 2))
        goal = np.broadcast_to(np.asarray(self.goal, dtype=np.float64), (b, 1, 2))
        return np.concatenate([start, free, goal], axis=1)

    def basis_at(self, u: np.ndarray) -> np.ndarray:
        """(len(u), N): curve(u) = basis @ control_points for parameters u in [0, 1]."""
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
        span polynomials (the same curve as `basis_at(u) @ ctrl`, without building the basis)."""
        u = np.clip(np.asarray(u, dtype=np.float64), 0.0, 1.0)
        breaks = self.breaks
        s = np.clip(np.searchsorted(breaks, u, side="right") - 1, 0, len(breaks) - 2)
        t = (u - breaks[s]) / (breaks[s + 1] - breaks[s])
        coef = self.spans @ ctrl  # (S, 4, 2): power-basis coefficients of each span
        c = coef[s]
        return c[:, 0] + t[:, None] * (c[:, 1] + t[:, None] * (c[:, 2] + t[:, None] * c[:, 3]))

    @cached_property
    def spans(self) -> np.ndarray:
        """(S, 4, N) power-basis matrices: on span s, C(t) = [1, t, t^2, t^3] @ spans[s] @ control points.

        Both representations are piecewise cubic in their parameter (B-spline: between knots; PP-spline:
        between waypoints), so four samples per span determine each matrix exactly.
        """
        breaks = self.breaks
        t = np.array([0.0, 1.0 / 3.0, 2.0 / 3.0, 1.0])
        power_inverse = np.linalg.inv(np.vander(t, 4, increasing=True))
        mats = [power_inverse @ self.basis_at(lo + t * (hi - lo)) for lo, hi in zip(breaks[:-1], breaks[1:])]
        spans = np.ascontiguousarray(np.array(mats))
        spans.setflags(write=False)
        return spans

    def max_curvature(self, genes: np.ndarray, samples_per_span: int = 65) -> np.ndarray:
        """(B,) the largest curvature |x'y'' - y'x''| / |C'|^3 (1/cell) of each curve, from the exact
        span polynomials sampled `samples_per_span` times per span; a cusp (|C'| = 0) counts as infinite."""
        ctrl = self.control_points(genes)
        coef = np.einsum("srn,bnd->bsrd", self.spans, ctrl)  # (B, S, 4, 2): a0 .. a3 per span
        t = np.linspace(0.0, 1.0, samples_per_span)[:, None]
        a1, a2, a3 = coef[:, :, None, 1], coef[:, :, None, 2], coef[:, :, None, 3]
        d1 = a1 + 2.0 * a2 * t + 3.0 * a3 * t**2  # (B, S, T, 2)
        d2 = 2.0 * a2 + 6.0 * a3 * t
        cross = np.abs(d1[..., 0] * d2[..., 1] - d1[..., 1] * d2[..., 0])
        speed = np.sqrt((d1**2).sum(axis=-1))
        with np.errstate(divide="ignore", invalid="ignore"):
            kappa = np.where(speed > 1e-9, cross / speed**3, np.inf)
        return kappa.reshape(len(ctrl), -1).max(axis=1)

    def derivative_basis(self, m: int, order: int) -> np.ndarray:
        """(m, N): d^order C / du^order at m evenly spaced parameters = this matrix @ control points."""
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
        if m not in self._bases:
            matrix = self.basis_at(np.linspace(0.0, 1.0, m))
            matrix.setflags(write=False)
            self._bases[m] = matrix
        return self._bases[m]

    def curve(self, ctrl: np.ndarray, m: int) -> np.ndarray:
        """control points (B, N, 2) -> points (B, m, 2) at evenly spaced parameters."""
        return np.matmul(self.basis(m), ctrl)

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

    def fit(self, polyline: np.ndarray, samples: int = 150, rounds: int = 12) -> np.ndarray:
        """Least-squares genes (2n,) whose curve follows `polyline (K, 2)` from start to goal.

        The polyline is resampled evenly by arc length; start and goal stay fixed. The curve's
        parameter is not its arc length, so each round moves every sample's parameter to where the
        fitted curve passes closest (searching near its current parameter, so as not to jump to
        another stretch of the curve) and fits again; the round with the smallest geometric error wins.
        With monotone decoding the result is returned in x order, as decoding would use it.
        """
        pts = resample_polyline(np.asarray(polyline, dtype=np.float64), samples)
        u = np.linspace(0.0, 1.0, samples)
        probe_u = np.linspace(0.0, 1.0, 512)
        probe_basis = self.basis_at(probe_u)
        best, best_error = None, np.inf
        for _ in range(rounds):
            free = self._least_squares(self.basis_at(u), pts)
            probe = probe_basis @ np.vstack([self.start, free, self.goal])
            error, nearest = _fit_distances(pts, probe, u, probe_u, 0.1)
            if error < best_error:
                best, best_error = free, error
            u = np.maximum.accumulate(probe_u[nearest])
            u[0], u[-1] = 0.0, 1.0
        return best.reshape(-1)

    def _least_squares(self, a: np.ndarray, pts: np.ndarray) -> np.ndarray:
        """Free points (n, 2) minimising |a @ [start; free; goal] - pts| within the map's bounds.

        With monotone decoding, x is solved as a first value plus non-negative increments, so the
        points come out in x order and decoding (which sorts by x) keeps exactly the fitted curve.
        """
        rhs = pts - np.outer(a[:, 0], self.start) - np.outer(a[:, -1], self.goal)
        inner = a[:, 1:-1]
        y = lsq_linear(inner, rhs[:, 1], bounds=(0.0, self.height), method="bvls").x
        if not self.monotone:
            x = lsq_linear(inner, rhs[:, 0], bounds=(0.0, self.width), method="bvls").x
            return np.column_stack([x, y])
        cumulative = np.tril(np.ones((self.n_free, self.n_free)))
        steps = lsq_linear(inner @ cumulative, rhs[:, 0], bounds=(0.0, self.width), method="bvls").x
        x = np.minimum(cumulative @ steps, self.width)
        return np.column_stack([x, y])


@njit(cache=True, nogil=True)
def _fit_distances(pts, probe, u, probe_u, window):
    """fit's distances between samples `pts (S, 2)` and curve points `probe (P, 2)`: the two-way error
    (the largest distance of a sample from the curve or of the curve from the samples) and, per
    sample, the nearest probe among those with parameter within `window` of the sample's `u`.
    One pass over the pairs, without the (S, P) matrix."""
    n_s, n_p = pts.shape[0], probe.shape[0]
    row_min = np.full(n_s, np.inf)
    col_min = np.full(n_p, np.inf)
    nearest = np.zeros(n_s, np.int64)
    for i in range(n_s):
        best = np.inf
        for j in range(n_p):
            dx = pts[i, 0] - probe[j, 0]
            dy = pts[i, 1] - probe[j, 1]
            d2 = dx * dx + dy * dy
            row_min[i] = min(row_min[i], d2)
            col_min[j] = min(col_min[j], d2)
            if abs(probe_u[j] - u[i]) <= window and d2 < best:
                best = d2
                nearest[i] = j
    return np.sqrt(max(row_min.max(), col_min.max())), nearest


def resample_polyline(polyline: np.ndarray, count: int) -> np.ndarray:
    """`count` points spaced evenly by arc length along `polyline (K, 2)`, both ends kept."""
    seg = np.linalg.norm(np.diff(polyline, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] == 0.0:
        return np.repeat(polyline[:1], count, axis=0)
    target = np.linspace(0.0, s[-1], count)
    return np.column_stack([np.interp(target, s, polyline[:, d]) for d in range(2)])
