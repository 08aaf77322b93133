"""The curve interface every stage uses (`Representation`) and what all curve kinds share: decoding genes
into control points, evaluating span polynomials, headings, curvature, dense and adaptive paths.

Every curve is piecewise cubic, one span between consecutive breaks of its parameter u in [0, 1], and
`coefficients` gives each span's power-basis coefficients. All kinds but the y(x) PP-spline are linear in
their control points for a fixed parameter grid (`linear`), so a path is `basis (M, N) @ control_points
(N, 2)`, with one basis matrix per M computed once and cached. A kind supplies its breaks, its basis
(linear kinds) or its coefficients (the others), and may refine how decoding and dense sampling work.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from functools import cache
from typing import Any, ClassVar

import numpy as np
from numba import njit

from hybridplan.model.curves import fitting
from hybridplan.model.curves.curvature import exact_max_curvature

KINDS = ("bspline", "ppspline")
HEADING_REACH = 0.05  # cells: the least distance of a heading's neighbour point from its end (a zero speed is a cusp)
SAMPLE_SPACING = 0.05  # CONTRACT section 2: paths are sampled at most this far apart
# CONTRACT section 5: a written path stays within 0.001 cell of its curve. Chords keep within this much; the
# rest of the 0.001 is for writing coordinates to 4 decimals (at most 0.00005 x sqrt(2) off).
PATH_TOLERANCE = 0.0009
_MIN_SAMPLES = 64
_MAX_SAMPLES = 1 << 22


# A front's solutions, the fits' candidates and the replan's kept members each build a Representation of
# their own; the span matrices depend on the kind and the number of points alone, and computing them (one
# scipy design matrix per span) cost 7 s of front.html's exports for 200 paths. So they are computed once.
@cache
def _span_matrices(kind_class: type[LinearRepresentation], kind: str, n_points: int) -> np.ndarray:
    """`Representation.spans` of the linear representation `kind_class` (of `kind`) with `n_points` control
    points."""
    rep = kind_class(kind, n_points - 2, (0.0, 0.0), (1.0, 0.0), 1.0, 1.0, monotone=False)
    breaks = rep.breaks
    t = np.array([0.0, 1.0 / 3.0, 2.0 / 3.0, 1.0])
    power_inverse = np.linalg.inv(np.vander(t, 4, increasing=True))
    mats = [power_inverse @ rep.basis_at(lo + t * (hi - lo)) for lo, hi in zip(breaks[:-1], breaks[1:])]
    spans = np.ascontiguousarray(np.array(mats))
    spans.setflags(write=False)
    return spans


@cache
def _span_band(kind_class: type[LinearRepresentation], kind: str, n_points: int
               ) -> tuple[np.ndarray, np.ndarray] | None:
    """`Representation._span_band` of the linear representation `kind_class` (of `kind`) with `n_points`
    control points."""
    spans = _span_matrices(kind_class, kind, n_points)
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
    """How genes become a curve from `start` to `goal` inside a `width` x `height` map.

    `Representation(kind, n_free, start, goal, width, height, monotone)` builds the subclass that
    describes that kind and decoding (as `pathlib.Path(...)` builds a PosixPath): the subclasses are the
    curve kinds, and the fields are the same for all of them."""

    kind: str
    n_free: int
    start: tuple[float, float]
    goal: tuple[float, float]
    width: float
    height: float
    monotone: bool = True
    _bases: dict = field(default_factory=dict, repr=False)
    # (start, goal) headings in radians, or None: the curve leaves the start along the first and arrives at the
    # goal along the second (_along_headings); a clamped B-spline's end tangents point at its neighbour points
    end_headings: tuple[float | None, float | None] = (None, None)

    # What a kind says about itself (class attributes, set by each subclass).
    linear: ClassVar[bool] = False  # the curve is `basis @ control points` for a fixed basis (LinearRepresentation)
    y_of_x: ClassVar[bool] = False  # y as a function of x (the monotone PP-spline)

    def __new__(cls, *args: Any, **kwargs: Any) -> Representation:
        if cls is Representation:  # the kind's class, by the same arguments the fields take
            kind = args[0] if args else kwargs.get("kind")
            monotone = args[6] if len(args) > 6 else kwargs.get("monotone", True)
            cls = _kind_class(kind, bool(monotone))
        return super().__new__(cls)

    @classmethod
    def describes(cls, kind: str, monotone: bool) -> bool:
        """Whether this class is the curve of `kind` with this decoding."""
        return False

    def __post_init__(self) -> None:
        if not type(self).describes(self.kind, self.monotone):
            raise ValueError(f"{type(self).__name__} is not the {self.kind!r} curve with monotone={self.monotone}")
        if self.n_free < 1:
            raise ValueError("n_free must be at least 1")

    @property
    def n_points(self) -> int:
        return self.n_free + 2

    @property
    def n_var(self) -> int:
        return 2 * self.n_free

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
        taken into the x range between them (their genes' bounds), so that x never turns back; a kind
        may then adjust them (`_decoded`)."""
        genes = np.atleast_2d(np.asarray(genes, dtype=np.float64))
        free = genes.reshape(len(genes), self.n_free, 2)
        if self.monotone:
            free = np.take_along_axis(free, self.decoded_order(genes)[:, :, None], axis=1)
            lo, hi = sorted((self.start[0], self.goal[0]))
            free = np.concatenate([np.clip(free[:, :, :1], lo, hi), free[:, :, 1:]], axis=2)
        b = len(genes)
        start = np.broadcast_to(np.asarray(self.start, dtype=np.float64), (b, 1, 2))
        goal = np.broadcast_to(np.asarray(self.goal, dtype=np.float64), (b, 1, 2))
        ctrl = self._decoded(np.concatenate([start, free, goal], axis=1))
        return ctrl if self.end_headings == (None, None) else self._along_headings(ctrl)

    def _along_headings(self, ctrl: np.ndarray) -> np.ndarray:
        """`ctrl (B, N, 2)` with the start's neighbour projected onto the ray from the start along its heading,
        and the goal's onto the ray that reaches the goal along its own, each at least HEADING_REACH away:
        a clamped B-spline's tangent at an end points from the end to its neighbour, so the curve leaves and
        arrives along the headings whatever the genes (a projection: the search and the fits move the free
        point, the curve follows the ray)."""
        for heading, end, neighbour, sign in ((self.end_headings[0], self.start, 1, 1.0),
                                              (self.end_headings[1], self.goal, -2, -1.0)):
            if heading is None:
                continue
            direction = sign * np.array([np.cos(heading), np.sin(heading)])
            reach = np.maximum((ctrl[:, neighbour] - np.asarray(end)) @ direction, HEADING_REACH)
            ctrl[:, neighbour] = np.asarray(end) + reach[:, None] * direction
        return ctrl

    def _decoded(self, ctrl: np.ndarray) -> np.ndarray:
        """The control points (B, N, 2) as this kind uses them, from the sorted, clipped ones (a new array
        the kind may change in place)."""
        return ctrl

    def decoded_order(self, genes: np.ndarray) -> np.ndarray:
        """(B, n): the free points of `genes (B, 2n)` in the order monotone decoding puts them, by x in
        the direction from start to goal (stable)."""
        free_x = np.atleast_2d(np.asarray(genes, dtype=np.float64)).reshape(-1, self.n_free, 2)[:, :, 0]
        return np.argsort(free_x * self._x_direction, axis=1, kind="stable")

    def coefficients(self, ctrl: np.ndarray) -> np.ndarray:
        """(B, S, 4, 2) power-basis coefficients of every span of the curves with control points
        `ctrl (B, N, 2)`: on span s, C(t) = sum_r coef[b, s, r] t^r for t in [0, 1]."""
        raise NotImplementedError

    @property
    def breaks(self) -> np.ndarray:
        """The parameters where one cubic span ends and the next begins, 0 and 1 included."""
        raise NotImplementedError

    def subdivided(self) -> tuple[Representation, np.ndarray]:
        """(the same curves at about twice the points, `matrix`): only a B-spline has it (knot insertion)."""
        raise ValueError("only a B-spline subdivides into the same curve")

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

    def evaluate(self, ctrl: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Points (M, 2) of the curve with control points `ctrl (N, 2)` at parameters `u (M,)`, from the
        span polynomials (for a linear representation the same curve as `basis_at(u) @ ctrl`)."""
        return self.points(np.asarray(ctrl, dtype=np.float64)[None], u)[0]

    def max_curvature(self, genes: np.ndarray) -> np.ndarray:
        """(B,) the largest curvature (1/cell) of each curve, exactly, from its span polynomials
        (curvature.exact_max_curvature); a cusp counts as infinite."""
        coef = np.ascontiguousarray(self.coefficients(self.control_points(genes)), dtype=np.float64)
        return exact_max_curvature(coef, np.empty(len(coef)))

    def curve(self, ctrl: np.ndarray, m: int) -> np.ndarray:
        """control points (B, N, 2) -> points (B, m, 2) at evenly spaced parameters, from the span
        polynomials: a dense (m, N) basis would take m x N x 8 bytes (100 MB for a 3000-cell route sampled
        at 0.025 with 96 control points)."""
        return self.points(ctrl, np.linspace(0.0, 1.0, m))

    def _first_sample_counts(self, ctrl: np.ndarray, spacing: float) -> tuple[np.ndarray, bool]:
        """(B,) a first guess of the samples each curve needs for points at most `spacing` apart, and
        whether the guess is sure to meet it: here from a coarse sample (how far apart its points are),
        checked after sampling."""
        coarse = self.curve(ctrl, _MIN_SAMPLES)
        gap = np.sqrt((np.diff(coarse, axis=1) ** 2).sum(axis=2)).max(axis=1)
        return np.maximum(_MIN_SAMPLES, 1.25 * _MIN_SAMPLES * gap / spacing), False

    def dense_groups(self, genes: np.ndarray, spacing: float = SAMPLE_SPACING
                     ) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        """Yield (indices, paths (b, M, 2)) covering every gene row, consecutive points <= spacing apart.

        Each path gets the smallest power-of-two M that meets the spacing, so a long wild path
        does not make the whole batch dense; paths of the same M are evaluated together.
        """
        ctrl = self.control_points(genes)
        guess, guaranteed = self._first_sample_counts(ctrl, spacing)
        level = np.ceil(np.log2(guess)).astype(np.int64)
        pending = np.arange(len(ctrl))
        while len(pending):
            retry = []
            groups = [(lv, pending[level[pending] == lv]) for lv in np.unique(level[pending])]
            for lv, idx in groups:
                m = 1 << int(lv)
                paths = self.curve(ctrl[idx], m)
                if guaranteed:
                    ok = np.ones(len(idx), dtype=bool)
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

    def fit(self, polyline: np.ndarray, samples: int | None = None, rounds: int = fitting.FIT_ROUNDS) -> np.ndarray:
        """Least-squares genes (2n,) whose curve follows `polyline (K, 2)` from start to goal (fitting.py)."""
        raise NotImplementedError


class LinearRepresentation(Representation):
    """A kind whose curve is `basis @ control points` for a fixed basis at fixed parameters: it gives its
    basis (`basis_at`, `derivative_basis`) and breaks, and shares the span matrices, cached bases and
    the fit made of linear least squares."""

    linear: ClassVar[bool] = True

    def coefficients(self, ctrl: np.ndarray) -> np.ndarray:
        """(B, S, 4, 2) power-basis coefficients of every span of the curves with control points
        `ctrl (B, N, 2)`: on span s, C(t) = sum_r coef[b, s, r] t^r for t in [0, 1]: the span matrices
        times the control points."""
        ctrl = np.asarray(ctrl, dtype=np.float64)
        band = self._span_band
        if band is None:
            return np.matmul(self.spans[None], ctrl[:, None])  # (1, S, 4, N) @ (B, 1, N, 2)
        return _banded_coefficients(band[0], band[1], ctrl)

    def basis_at(self, u: np.ndarray) -> np.ndarray:
        """(len(u), N): curve(u) = basis @ control_points for parameters u in [0, 1]."""
        raise NotImplementedError

    def derivative_basis(self, m: int, order: int) -> np.ndarray:
        """(m, N): d^order C / du^order at m evenly spaced parameters = this matrix @ control points."""
        raise NotImplementedError

    @property
    def spans(self) -> np.ndarray:
        """(S, 4, N) power-basis matrices: on span s, C(t) = [1, t, t^2, t^3] @ spans[s] @ control points.

        Both representations are piecewise cubic in their parameter (B-spline: between knots; PP-spline:
        between waypoints), so four samples per span determine each matrix exactly. Shared by every
        representation of the same kind and size (`_span_matrices`).
        """
        return _span_matrices(type(self), self.kind, self.n_points)

    @property
    def _span_band(self) -> tuple[np.ndarray, np.ndarray] | None:
        """(columns (S, w), matrices (S, 4, w)): the control points each span depends on, when there are
        fewer of them than all (w = 4 for a cubic B-spline); None for a natural spline (every span
        depends on every waypoint)."""
        return _span_band(type(self), self.kind, self.n_points)

    def basis(self, m: int) -> np.ndarray:
        """Cached (m, N) basis at m parameters spaced evenly over [0, 1]."""
        if m not in self._bases:
            matrix = self.basis_at(np.linspace(0.0, 1.0, m))
            matrix.setflags(write=False)
            self._bases[m] = matrix
        return self._bases[m]

    def fit(self, polyline: np.ndarray, samples: int | None = None, rounds: int = fitting.FIT_ROUNDS) -> np.ndarray:
        """Least-squares genes (2n,) whose curve follows `polyline (K, 2)` from start to goal
        (fitting.fit_linear: tangent-distance rounds)."""
        return fitting.fit_linear(self, polyline, samples, rounds)


def _kind_class(kind: str, monotone: bool) -> type[Representation]:
    """The subclass of Representation that describes `kind` with this decoding (they are all imported
    with the package)."""
    pending = list(Representation.__subclasses__())
    while pending:
        cls = pending.pop(0)
        if cls.describes(kind, monotone):
            return cls
        pending.extend(cls.__subclasses__())
    raise ValueError(f"unknown representation {kind!r}")


def representation_of(scenario: dict[str, Any], control_points: np.ndarray) -> Representation:
    """The Representation of a curve with `control_points (N, 2)` under front.json's `scenario`
    (representation kind and monotone, start, goal, size)."""
    rep_info = scenario["representation"]
    return Representation(rep_info["kind"], len(control_points) - 2, tuple(scenario["start"]),
                          tuple(scenario["goal"]), scenario["width"], scenario["height"], rep_info["monotone"],
                          end_headings=(scenario.get("start_yaw"), scenario.get("goal_yaw")))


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
