"""The clamped uniform cubic B-spline (kind `bspline`): start, n free control points, goal; x-monotone
when its control points' x are (monotone decoding sorts them)."""

from __future__ import annotations

from dataclasses import replace
from functools import cached_property, lru_cache

import numpy as np
from scipy.interpolate import BSpline

from hybridplan.model.curves.base import _MIN_SAMPLES, LinearRepresentation


def _uniform_clamped_knots(n_points: int, degree: int) -> np.ndarray:
    inner = np.linspace(0.0, 1.0, n_points - degree + 1)
    return np.concatenate([np.zeros(degree), inner, np.ones(degree)])


@lru_cache(maxsize=64)
def _midpoint_insertion(n_points: int, degree: int) -> np.ndarray:
    """(M, n_points) the control points of the clamped uniform B-spline whose every span is halved, as
    combinations of the original's: Boehm's insertion of each span's middle knot, one after the other,
    applied to the identity. Read-only: it is shared (cached) between calls."""
    if degree != 3:  # three control points or fewer: one span, which stays one
        matrix = np.eye(n_points)
        matrix.setflags(write=False)
        return matrix
    knots = _uniform_clamped_knots(n_points, degree)
    inner = np.unique(knots)
    matrix = np.eye(n_points)
    for x in 0.5 * (inner[:-1] + inner[1:]):
        k = int(np.searchsorted(knots, x, side="right")) - 1  # knots[k] <= x < knots[k + 1]
        i = np.arange(k - degree + 1, k + 1)
        a = ((x - knots[i]) / (knots[i + degree] - knots[i]))[:, None]
        matrix = np.vstack([matrix[:k - degree + 1], (1.0 - a) * matrix[i - 1] + a * matrix[i], matrix[k:]])
        knots = np.insert(knots, k + 1, x)
    matrix.setflags(write=False)
    return matrix


class ClampedBSpline(LinearRepresentation):
    """A clamped uniform B-spline of order 4 (degree min(3, N - 1)) over its N control points."""

    @classmethod
    def describes(cls, kind: str, monotone: bool) -> bool:
        return kind == "bspline"

    @property
    def _degree(self) -> int:
        return min(3, self.n_points - 1)

    def basis_at(self, u: np.ndarray) -> np.ndarray:
        """(len(u), N): curve(u) = basis @ control_points for parameters u in [0, 1]."""
        u = np.clip(np.asarray(u, dtype=np.float64), 0.0, 1.0)
        knots = _uniform_clamped_knots(self.n_points, self._degree)
        return BSpline.design_matrix(u, knots, self._degree).toarray()

    @cached_property
    def breaks(self) -> np.ndarray:
        """The knots without repeats: the parameters where one cubic span ends and the next begins."""
        return np.unique(_uniform_clamped_knots(self.n_points, self._degree))

    def derivative_basis(self, m: int, order: int) -> np.ndarray:
        """(m, N): d^order C / du^order at m evenly spaced parameters = this matrix @ control points."""
        u = np.linspace(0.0, 1.0, m)
        n, degree = self.n_points, self._degree
        knots = _uniform_clamped_knots(n, degree)
        return BSpline(knots, np.eye(n), degree).derivative(order)(u)  # every basis function in one call

    def subdivided(self) -> tuple[ClampedBSpline, np.ndarray]:
        """(the B-spline with every span split at its middle, `matrix (2n + 3, n + 2)`): 2n - 1 free
        points, and its control points = matrix @ these control points for the same curve.

        Knot insertion (Boehm's): each new knot's control points are convex combinations of neighbouring
        old ones, so the curve is the same (to rounding) and x-sorted free points stay sorted.
        """
        finer = replace(self, n_free=2 * self.n_free - 1, _bases={})
        return finer, _midpoint_insertion(self.n_points, self._degree)

    def _speed_bound(self, ctrl: np.ndarray) -> np.ndarray:
        """(B,) an upper bound of |dC/du| over u in [0, 1] for B-spline control points (B, N, 2)."""
        n, degree = self.n_points, self._degree
        knots = _uniform_clamped_knots(n, degree)
        span = knots[degree + 1:degree + n] - knots[1:n]  # t_{i+k+1} - t_{i+1}, i = 0 .. n-2
        diff = np.sqrt((np.diff(ctrl, axis=1) ** 2).sum(axis=2))
        return (degree * diff / span).max(axis=1)

    def _first_sample_counts(self, ctrl: np.ndarray, spacing: float) -> tuple[np.ndarray, bool]:
        # A B-spline's derivative is a B-spline whose control points bound its speed (convex hull), so this
        # count meets the spacing without sampling first.
        return np.maximum(_MIN_SAMPLES, self._speed_bound(ctrl) / spacing + 1.0), True
