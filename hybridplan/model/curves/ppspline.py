"""The C2 natural cubic PP-splines through start, n free waypoints and goal (kind `ppspline`): parametric in
a uniform parameter (`NaturalPPSpline`, free decoding), or, with monotone decoding, y as a natural cubic
spline in x through the waypoints sorted by x (`YOfXPPSpline`, the paper's monotone representation)."""

from __future__ import annotations

from functools import cached_property
from typing import ClassVar

import numpy as np
from scipy.interpolate import CubicSpline

from hybridplan.model.curves import fitting
from hybridplan.model.curves.base import LinearRepresentation, Representation

# A monotone PP-spline's waypoints are kept at least this fraction of (goal x - start x) / spans apart in
# x, so that every span of y(x) has a width (genes at a bound, or equal, would give none). With 1e-3,
# near-equal x let y(x) swing thousands of cells off the map (paths 1e7 cells long, a memory and time sink
# to sample); with 0.1 the longest of 2000 random 12-waypoint curves on a 30 x 24 map, all waypoints at
# one x, was 3000 cells.
_MIN_KNOT_GAP = 0.1


class NaturalPPSpline(LinearRepresentation):
    """The parametric natural cubic spline through the N points, at parameters evenly spaced in [0, 1]."""

    @classmethod
    def describes(cls, kind: str, monotone: bool) -> bool:
        return kind == "ppspline" and not monotone

    def basis_at(self, u: np.ndarray) -> np.ndarray:
        """(len(u), N): curve(u) = basis @ control_points for parameters u in [0, 1]."""
        u = np.clip(np.asarray(u, dtype=np.float64), 0.0, 1.0)
        n = self.n_points
        spline = CubicSpline(np.arange(n, dtype=np.float64), np.eye(n), bc_type="natural")
        return spline(u * (n - 1))

    @cached_property
    def breaks(self) -> np.ndarray:
        """The waypoints' parameters."""
        return np.linspace(0.0, 1.0, self.n_points)

    def derivative_basis(self, m: int, order: int) -> np.ndarray:
        """(m, N): d^order C / du^order at m evenly spaced parameters = this matrix @ control points."""
        u = np.linspace(0.0, 1.0, m)
        n = self.n_points
        spline = CubicSpline(np.arange(n, dtype=np.float64), np.eye(n), bc_type="natural")
        return spline(u * (n - 1), order) * (n - 1) ** order


class YOfXPPSpline(Representation):
    """y as a natural cubic spline in x through x-sorted waypoints, parameter u evenly spaced over them
    (x linear in u on each span). Its spans move with its waypoints' x, so it is not linear in them."""

    y_of_x: ClassVar[bool] = True
    min_knot_gap: ClassVar[float] = _MIN_KNOT_GAP

    @classmethod
    def describes(cls, kind: str, monotone: bool) -> bool:
        return kind == "ppspline" and monotone

    @cached_property
    def breaks(self) -> np.ndarray:
        """The waypoints' parameters."""
        return np.linspace(0.0, 1.0, self.n_points)

    def _decoded(self, ctrl: np.ndarray) -> np.ndarray:
        """Waypoints closer in x than the minimum gap allows are pushed apart (waypoints that already keep
        that gap are left exactly as they are, so decoding control points as genes gives the same curve)."""
        ctrl[:, :, 0] = self._spread_knots(ctrl[:, :, 0])
        return ctrl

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
        """(B, S, 4, 2) power-basis coefficients of every span (between consecutive waypoints) of the
        curves with control points `ctrl (B, N, 2)`: x(t) = x_k + t h_k, y(t) the natural spline's cubic."""
        ctrl = np.asarray(ctrl, dtype=np.float64)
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

    def fit(self, polyline: np.ndarray, samples: int | None = None, rounds: int = fitting.FIT_ROUNDS) -> np.ndarray:
        """Least-squares genes (2n,) whose curve follows `polyline (K, 2)` (fitting.fit_y_of_x: a free-knot
        fit by variable projection; `rounds` is the linear kinds' and unused here)."""
        return fitting.fit_y_of_x(self, polyline, samples)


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
