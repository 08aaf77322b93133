"""The clearance's max-min NLPs in CasADi, in epigraph form, with the exact distance to the squares.

A path's clearance is a minimum over its points, so one point decides it and it has no gradient anywhere
else: a descent or a variation moves it only by chance. In epigraph form the minimum is a variable t and
every point's distance a constraint, over the free control points P of a linear representation (the curve
and its derivative are basis @ control points):
- safer: maximise t subject to the curve keeping t from every obstacle square and the map's edge, and its
  length at most a bound;
- shorter: minimise the length subject to the curve keeping a level t.

The distance to a square is convex outside it, but the set of points that keep t from it is not; so a step
is solved as a sequence of convex programs (a convex feasible set, as in Liu, Lin and Tomizuka's CFS): at
the current curve, a point's distance to each obstacle near it (a square, or the map's edge) is replaced by
the distance to the obstacle's supporting line at the point's nearest point of it, n . (C(u) - q) >= t. The
obstacle lies behind that line, so a curve that keeps the line keeps the obstacle, and the current curve
keeps its lines exactly: each program's feasible set lies inside the true one (at the points held, for the
obstacles listed) and holds the current curve. The points held are the objectives' own samples of the curve
(clearance.span_steps, at most 0.05 cell apart), every STRIDE-th of those that could come near an obstacle
in the program, and every local minimum of their clearance (where the curve comes nearest between them).
The length (Gauss-Legendre quadrature of the speed on every span: exact for a straight span, and it sees a
wiggle that samples would not) enters by its exact second-order model at the current curve, which is convex
(in the shorter step with no turning bound, where the curve is so slow that a move could turn it back, by a
model above the length: REVERSIBLE): so every program is a convex quadratic program, solved by CasADi's
`conic` interface (QP_PLUGIN; the matrices are passed as numbers, so nothing is differentiated symbolically).
The safer step's length bound is taken to first order, aimed a little inside (AIM), with the length's curvature
weighted by the last program's multiplier of that row, as in SQP; the next program corrects what the second
order adds. Control points move at most TRUST cells a program, and a quarter of their spacing (TRUST_SPACING),
so only the SLOTS obstacles nearest a point can come near it. A step keeps the best iterate within its
epsilon-constraint; every result is a candidate, which the caller scores exactly and keeps only if the exact
objectives confirm it. With a vehicle's turning bound every program also holds the curvature's first-order
model at points along each span, and a step keeps only iterates whose exact largest curvature is within the
bound (the shorter step undoes a program that turns tighter than the bound and its start, and halves the
move). The shorter step holds SHORTER_SAMPLES times as many points, and where the level it holds is below half
their spacing also the curve's exact nearest point at each local minimum of their clearance
(`ClearanceNLP._nearest`): pulled tight, a curve clips corners between the objectives' samples.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np
import scipy.sparse
from threadpoolctl import threadpool_limits

from hybridplan.model.clearance import clearance_of_points, nearest_squares
from hybridplan.model.curves import SAMPLE_SPACING, Representation
from hybridplan.model.grid import Grid
from hybridplan.model.objectives import CURVATURE_MARGIN

LENGTH_NODES = 4  # Gauss-Legendre nodes per span of the length's quadrature
SLOTS = 3  # obstacles (squares or the map's edge) listed per point: its nearest, by exact distance
STRIDE = 4  # of the objectives' samples near an obstacle, every STRIDE-th is held (0.2 cell apart), and the minima
TRUST = 0.25  # cells a control point coordinate moves in one program, at most
# ... and at most this much of the control points' spacing along the curve: the curvature's first-order
# model holds only for moves small beside it (random-64-64-20's 0.494-cell limit seed at 249 free points 0.3
# cell apart: 0.469 -> 0.487 cell; case_e's shortest at 185: nothing gained -> 127.92 to 127.72)
TRUST_SPACING = 0.25
# The shorter step pulls the curve tight round corners, and between samples 0.05 cell apart that both keep
# 0.008 it can clip a square's corner (room-32-32-4's shortest at 121 free points: seven squares, refused by
# the exact scoring): it samples this many times more finely (room-32-32-4 33.62 -> 33.47; random-64-64-20
# 73.73 -> 73.67, feasible as scored)
SHORTER_SAMPLES = 4
NEAREST_STEPS = 20  # golden-section steps to the nearest point between two samples: 0.618^20 = 7e-5 of their gap
# A program of the shorter step holds at least the curve's level over this: held at 0.002 cell at once from
# 0.053, maze-64-w4's shortest found no program that held it in nine and stayed 1.0093 x the Euclidean
# shortest; lowered a quarter at a time, it reached 1.0055
SHORTER_RAMP = 4.0
PROGRAMS = 4  # convex programs per step, at most
STOP = 2e-4  # relative change of the step's objective that ends it
# ... the shorter step's with no turning bound: it is after hundredths of a percent of the length, and at 2e-4
# (0.06 cell of maze-64-w4's 297) it stopped after 2-4 programs (maze-64-w4's shortest 1.0018 -> 1.0013 x the
# Euclidean shortest, warehouse-96's 1.0006 -> 1.0004). Under a turning bound, with REVERSIBLE, the fronts of
# benchmarks/limit.py's maps were the same to 0.0003 of the Euclidean shortest, for 0.3-2 s more of programs
SHORTER_STOP = 2e-5
# A program's move changes a span's velocity by at most about this many times its trust (a box of half-width
# trust on the span's control points, whose derivative weights sum to at most 1.5 in magnitude, times sqrt 2): at
# a node slower than that the length's model holds the tangent too (`_program`). Fits turn back on themselves
# at corners, where the velocity nearly vanishes: with no turning bound maze-32-32-2's shortest turned back for
# 0.03 cell at the start and round a corner, each program's model promised a shorter curve and the curve grew
# (79.71 -> 79.88); with it, 79.53 in a program. A curve that keeps a turning bound has no cusp, and there (with
# SHORTER_STOP) each program gained less (den312d's lower step: 0.002 cell in 15 programs, where it had gained
# 0.03 in 2)
REVERSIBLE = 2.0
PROXIMAL = 1e-3  # weight of the squared move of the variables in each program's objective: strictly convex
# The safer step's first program weighs the length's curvature by this (then by its own multiplier): about
# the clearance a cell of length buys along a front (0.5 cell of clearance for 3.6 cells on random-64-64-20's)
INITIAL_MULTIPLIER = 0.1
AIM = 1e-3  # the safer step's programs hold the length to this much (relative) under its bound
# With a turning bound: the curvature's first-order model held within an aim x the bound at BEND_POINTS a
# span (between them and beyond the first order it may rise: a step keeps only iterates within the bound).
# The aim starts at TURN_AIM and moves by TURN_AIM_STEP after each program, up while the iterates turn
# within the bound, down when one does not, between TURN_AIM_LEAST and TURN_AIM_MOST: a fixed 0.85 held a
# path keeping 0.49 cell round corners of a one-cell gap to radius 0.6, and so to 0.44 cell of clearance
TURN_AIM, BEND_POINTS = 0.85, 8
TURN_AIM_LEAST, TURN_AIM_MOST, TURN_AIM_STEP = 0.7, 0.97, 0.04
# ... only at the bend points that turn at least TURN_HELD x the bound, and TURN_REACH bend points either side of
# them: a program's move seldom turns a straight stretch to the bound, and where one does the step keeps no such
# iterate (the safer step's next program holds the points that now turn; the shorter step undoes it and moves
# half as far). Held at every bend point, those rows were 2,000 of a program's 2,400 (random-64-64-20's widest
# seeds at 249 free points), and the limit's seeds' and the polish's steps took 1.4-1.7 x as long on
# random-64-64-20, room-32-32-4 and maze-32-32-2, for fronts the same to 0.0015 of the limit's hypervolume
# (benchmarks/README.md, "Turning rows where the curve turns"); 2 bend points either side lost 0.008 cell of
# maze-32-32-2's widest seed
TURN_HELD, TURN_REACH = 0.5, 6
# A shorter step's program holds at first (solve_held_rows) the obstacle rows within this many trusts of its
# level at no move, of all those a move of at most its trust could reach; a row the solution breaks by more than
# ROW_TOLERANCE cells joins, and the program is solved again, at most ROW_ROUNDS times (never more than three on
# benchmarks/limit.py's maps). The safer step holds them all: its level rises, and the rows held as they bind
# moved its members by up to 0.01 cell either way (the programs' solutions are the same only to OSQP's tolerance)
HELD_FIRST = 0.1
ROW_ROUNDS = 4
ROW_TOLERANCE = 1e-6
QP_PLUGIN = "osqp"
QP_OPTIONS = {"osqp": {"osqp": {"verbose": False}},
              "highs": {"highs": {"output_flag": False}},
              "ipqp": {"print_iter": False, "print_info": False, "print_header": False},
              "nlpsol": {"nlpsol": "ipopt", "print_time": False,
                         "nlpsol_options": {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False}}}


@dataclass(frozen=True)
class EpigraphResult:
    genes: np.ndarray  # (2n,) the step's result (the start's when no iterate was better within the constraint)
    level: float  # its clearance, as the objectives measure it
    length: float  # its length, by the quadrature
    programs: int  # convex programs solved
    status: str  # the QP solver's status of the last program
    seconds: float


class ClearanceNLP:
    """The epigraph NLPs of one map and representation (a linear one: not the y(x) PP-spline)."""

    def __init__(self, grid: Grid, rep: Representation, radius: float = 0.0, max_curvature: float | None = None):
        if not rep.linear:
            raise ValueError("the clearance NLP needs a linear representation (not the y(x) PP-spline)")
        self.grid = grid
        self.rep = rep
        self.radius = float(radius)
        # A turning bound (1/cell): each program holds the curvature's first-order model within TURN_AIM x it
        # at BEND_POINTS a span (C' and C'' there are these bases times the control points)
        self.max_curvature = max_curvature
        if max_curvature is not None:
            count = BEND_POINTS * (len(rep.breaks) - 1) + 1
            self.bend_bases = (rep.derivative_basis(count, 1), rep.derivative_basis(count, 2))
            # a bend point's C' and C'' depend on the few free points of its span: the two bases' weights on
            # them (B, width), and the (bend point, free point) pairs where either is not zero, for the
            # curvature's gradient rows (banded: 8 entries a row where dense rows were 2n)
            columns, self.bend_first, self.bend_second, self.bend_used = _bands(*(b[:, 1:-1] for b in self.bend_bases))
            self.bend_pairs = (np.nonzero(self.bend_used)[0], columns[self.bend_used])
        spans = rep.spans  # (S, 4, N): on span s, C(t) = [1, t, t^2, t^3] @ spans[s] @ control points
        self.spans = spans
        # each span's control points (the basis columns it uses) and its matrix on them (S, 4, width)
        self.span_columns = _band_columns(np.abs(spans).max(axis=1) > 0.0)
        self.span_band = np.take_along_axis(spans, self.span_columns[:, None, :], axis=2)
        nodes, weights = np.polynomial.legendre.leggauss(LENGTH_NODES)
        nodes = 0.5 * (nodes + 1.0)
        slopes = np.column_stack([np.zeros_like(nodes), np.ones_like(nodes), 2.0 * nodes, 3.0 * nodes ** 2])
        self.speed = np.einsum("kr,srn->skn", slopes, spans).reshape(-1, spans.shape[2])  # (Q, N): C' at the nodes
        self.speed_weights = np.tile(0.5 * weights, len(spans))
        # C' at the nodes on the free points, sparse: the length's Hessian is a product of these (banded)
        self.free_speed = scipy.sparse.csr_matrix(self.speed[:, 1:-1])

    def length(self, ctrl: np.ndarray) -> float:
        """The length of the curve with control points `ctrl (N, 2)` (the quadrature)."""
        return float(self.speed_weights @ np.linalg.norm(self.speed @ ctrl, axis=1))

    def samples(self, ctrl: np.ndarray, spacing: float = SAMPLE_SPACING, nearest: bool = False
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The curve with control points `ctrl (N, 2)` sampled as the objectives sample it (each span in
        equal parameter steps at most `spacing` apart, 0.05 cell as clearance.span_steps, and the goal): (each
        sample's span (P,), its parameter in the span (P,), its point (P, 2), its exact clearance (P,)).
        `nearest`: with, in their places along the curve, the points where it comes nearest an obstacle
        between the samples (`_nearest`)."""
        coef = np.einsum("srn,nc->src", self.spans, ctrl)  # (S, 4, 2)
        bound = np.max([np.linalg.norm(coef[:, 1], axis=1), np.linalg.norm(coef[:, 1] + coef[:, 2], axis=1),
                        np.linalg.norm(coef[:, 1] + 2.0 * coef[:, 2] + 3.0 * coef[:, 3], axis=1)], axis=0)
        counts = np.maximum(1, np.ceil(bound / spacing).astype(np.int64))
        span = np.repeat(np.arange(len(counts)), counts)
        tau = (np.arange(len(span)) - np.repeat(np.cumsum(counts) - counts, counts)) / counts[span]
        span, tau = np.append(span, len(counts) - 1), np.append(tau, 1.0)
        points, distance = self._curve_at(coef, span, tau)
        if nearest:
            extra = self._nearest(coef, span, tau, distance)
            order = np.lexsort((np.append(tau, extra[1]), np.append(span, extra[0])))
            span, tau, points, distance = (np.concatenate([a, b])[order] for a, b in
                                           zip((span, tau, points, distance), extra))
        return span, tau, points, distance

    def _curve_at(self, coef: np.ndarray, span: np.ndarray, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The points (P, 2) of the curve of span coefficients `coef (S, 4, 2)` at parameters `tau (P,)` of spans
        `span (P,)`, and their exact clearance (P,)."""
        points = np.einsum("pr,prc->pc", np.vander(tau, 4, increasing=True), coef[span])
        return points, clearance_of_points(self.grid.occupancy, self.grid.centre_distance, np.ascontiguousarray(points))

    def _nearest(self, coef: np.ndarray, span: np.ndarray, tau: np.ndarray, distance: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Where the curve of span coefficients `coef (S, 4, 2)` comes nearest an obstacle between samples: at
        each sample (not an end) where the samples' clearance `distance` has a local minimum, a golden-section
        search of NEAREST_STEPS on the exact clearance between it and each neighbour, each within its span, and
        the nearer of the two. (span, parameter, point, clearance) of each. A curve that passes an obstacle's corner
        comes nearer it between samples by up to half their spacing, as the distance to a point grows about as
        fast as the distance along the curve."""
        m = np.flatnonzero(_local_minima(distance))
        m = m[(m > 0) & (m < len(distance) - 1)]
        # each side of the minimum within its own span: a minimum at a span's first sample may have the curve's
        # nearest point at the end of the span before (maze-32-32-2's shortest clipped a corner there)
        s = np.concatenate([span[m - 1], span[m]])
        lo = np.concatenate([tau[m - 1], tau[m]])
        hi = np.concatenate([np.where(span[m] == span[m - 1], tau[m], 1.0),
                             np.where(span[m + 1] == span[m], tau[m + 1], 1.0)])

        ratio = (np.sqrt(5.0) - 1.0) / 2.0
        a, b = lo, hi  # the bracket, and its two inner points c < d with their clearances
        c, d = b - ratio * (b - a), a + ratio * (b - a)
        fc, fd = self._curve_at(coef, s, c)[1], self._curve_at(coef, s, d)[1]
        for _ in range(NEAREST_STEPS):
            left = fc <= fd  # the minimum lies in [a, d], else in [c, b]
            a, b = np.where(left, a, c), np.where(left, d, b)
            kept, kept_f = np.where(left, c, d), np.where(left, fc, fd)  # an inner point of the new bracket too
            new = np.where(left, b - ratio * (b - a), a + ratio * (b - a))  # its other one, the step's evaluation
            new_f = self._curve_at(coef, s, new)[1]
            c, fc = np.where(left, new, kept), np.where(left, new_f, kept_f)
            d, fd = np.where(left, kept, new), np.where(left, kept_f, new_f)
        t, f = np.where(fc <= fd, c, d), np.minimum(fc, fd)
        side = np.where(f[:len(m)] <= f[len(m):], 0, len(m)) + np.arange(len(m))  # the nearer of the two sides
        return (s[side], t[side], *self._curve_at(coef, s[side], t[side]))

    def lines(self, points: np.ndarray, reach: float) -> tuple[np.ndarray, np.ndarray]:
        """The supporting lines of the SLOTS obstacles nearest each of `points (M, 2)` within `reach`: the
        squares (the line through the nearest point, normal to the way to it) and the map's four edges,
        the same line once. (normals (M, S, 2), offsets (M, S)): a point x keeps t from the line when
        normal . x - t >= offset; an unused slot has a zero normal and an offset of -inf. A point inside a
        square (distance 0) gets no line from it: the exact scoring rejects such a curve."""
        m = len(points)
        pts = np.ascontiguousarray(points, dtype=np.float64)
        distance, nearest = nearest_squares(self.grid.occupancy, pts, float(reach), SLOTS)
        away = pts[:, None, :] - nearest
        norm = np.linalg.norm(away, axis=2)
        normal = away / np.where(norm > 0.0, norm, 1.0)[:, :, None]
        offset = (normal * nearest).sum(axis=2)
        distance = np.where(norm > 0.0, distance, np.inf)
        w, h = float(self.grid.width), float(self.grid.height)
        edge = np.column_stack([pts[:, 0], w - pts[:, 0], pts[:, 1], h - pts[:, 1]])
        edge_normal = np.broadcast_to(np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]]), (m, 4, 2))
        edge_offset = np.broadcast_to(np.array([0.0, -w, 0.0, -h]), (m, 4))
        distances = np.concatenate([distance, np.where(edge <= reach, edge, np.inf)], axis=1)
        normals = np.concatenate([normal, edge_normal], axis=1)
        offsets = np.concatenate([offset, edge_offset], axis=1)
        # the same line twice (a wall of squares side by side) would make two constraints one
        for a in range(distances.shape[1]):
            for b in range(a + 1, distances.shape[1]):
                same = (np.abs(normals[:, a] - normals[:, b]).max(axis=1) < 1e-9) & \
                    (np.abs(offsets[:, a] - offsets[:, b]) < 1e-9)
                distances[same, b] = np.inf
        order = np.argsort(distances, axis=1, kind="stable")[:, :SLOTS]
        rows = np.arange(m)[:, None]
        used = np.isfinite(distances[rows, order])
        return normals[rows, order] * used[:, :, None], np.where(used, offsets[rows, order], -np.inf)

    def solve(self, genes0: np.ndarray, mode: str, bound: float, deadline: float | None = None,
              programs: int = PROGRAMS) -> EpigraphResult:
        """One epsilon-constraint step from `genes0 (2n,)`: `mode` "safer" maximises the clearance with the
        length at most `bound`; "shorter" minimises the length keeping `bound` cells of clearance; at most
        `programs` convex programs. The shorter step samples the curve SHORTER_SAMPLES times more finely, so a
        start that keeps `bound` as the objectives sample it is held to what it keeps at those samples; where
        nothing holds there, the step runs again at the objectives' own samples."""
        if mode not in ("safer", "shorter"):
            raise ValueError(f"unknown mode {mode!r}")
        # The programs' matrices are small: more BLAS threads only contend for them, and with another
        # process on the other core, BLAS's spinning threads made a step ten times slower.
        with threadpool_limits(limits=1, user_api="blas"):
            finer = SHORTER_SAMPLES if mode == "shorter" else 1
            result = self._solve(genes0, mode, float(bound), deadline, programs, finer)
            if finer > 1 and np.array_equal(result.genes, genes0):
                # Nothing held at the finer samples (maze-64-w4's shortest at 191 free points: the first
                # program got no move from the QP, where at the objectives' samples four made it 1.0092x the
                # Euclidean shortest instead of 1.0121x): the step again at those, whose result the caller's
                # exact scoring confirms or refuses.
                again = self._solve(genes0, mode, float(bound), deadline, programs, 1)
                result = replace(again, programs=result.programs + again.programs,
                                 seconds=result.seconds + again.seconds)
            return result

    def _solve(self, genes0: np.ndarray, mode: str, bound: float, deadline: float | None,
               most: int, samples: int) -> EpigraphResult:
        t0 = time.perf_counter()
        rep = self.rep
        safer = mode == "safer"

        def held(level: float, length: float) -> bool:  # the step's epsilon-constraint
            return length <= bound * (1.0 + 1e-7) if safer else level >= bound - 1e-7

        ctrl = rep.control_points(np.asarray(genes0, dtype=np.float64)[None])[0]
        spacing = SAMPLE_SPACING / samples
        # Between samples h apart a curve comes at most about h / 2 nearer a corner than they do: a shorter step
        # holding less than that holds the curve's nearest points too (at more, they only make it stricter)
        nearest = not safer and bound < 0.5 * spacing
        sampled = self.samples(ctrl, spacing, nearest)
        level, length = float(sampled[3].min()), self.length(ctrl)
        # at the objectives' own spacing this is `level`, with the nearest points where they are held: the start
        # must then keep the bound at them too (measuring it at the samples alone lost random-32-32-20's lower
        # step, 1.0006 -> 1.0009 of the Euclidean shortest, benchmarks/limit.py)
        objectives_level = level if samples == 1 else float(self.samples(ctrl)[3].min())
        if not safer and objectives_level >= bound - 1e-7:
            # a start that keeps the level as the objectives sample it keeps it as far as this step goes: the finer
            # samples may see it come a little nearer
            bound = min(bound, level)
        start = best = (ctrl, level, length)
        excess = self.turn_excess(ctrl)
        found = held(level, length) and excess <= 0.0
        programs, status = 0, "not run"
        multiplier = INITIAL_MULTIPLIER if safer else 0.0
        aim = TURN_AIM
        trust = min(TRUST, TRUST_SPACING * length / (rep.n_free + 1))
        margin = 0.0  # the shorter step's: how far the last program's curve came under the level it held
        stop = SHORTER_STOP if not safer and self.max_curvature is None else STOP
        for _ in range(most):
            if deadline is not None and time.perf_counter() > deadline:
                break
            # the shorter step lowers the level a program holds at most SHORTER_RAMP-fold below the curve's
            target = bound if safer else max(bound, level / SHORTER_RAMP) + margin
            move, status, next_multiplier = self._program(ctrl, sampled, length, mode, target, multiplier, aim,
                                                          trust)
            programs += 1
            if move is None:
                break
            trial = ctrl.copy()
            trial[1:-1] += move
            trial_excess = self.turn_excess(trial)
            turns = trial_excess <= 0.0
            aim = min(TURN_AIM_MOST, aim + TURN_AIM_STEP) if turns else max(TURN_AIM_LEAST, aim - TURN_AIM_STEP)
            if not safer and not turns and trial_excess > excess:
                # The shorter step pulls the curve tight round corners, where the curvature's first-order model
                # holds only near it: a program that turns tighter than the bound and than its start is undone,
                # and the next moves half as far (room-64-64-8's shortest at 153 free points: 86.45 -> 85.93,
                # where it gained nothing). Not in the safer step, whose fewer programs it cost more than it
                # gave on the coarser representations (random-64-64-20's 0.494 seed, 63 points: 0.457 -> 0.440)
                trust *= 0.5
                continue
            ctrl, excess, multiplier = trial, trial_excess, next_multiplier
            sampled = self.samples(ctrl, spacing, nearest)
            previous = (level, length)
            level, length = float(sampled[3].min()), self.length(ctrl)
            # between its points the curve dips below what they hold, the more the tighter it is pulled: the
            # next program holds that much more
            margin = max(margin, target - level) if not safer else 0.0
            ok = held(level, length) and turns
            if ok and (not found or (level > best[1] if safer else length < best[2])):
                best, found = (ctrl, level, length), True
            change = (level - previous[0]) / max(abs(previous[0]), 1e-3) if safer else \
                (previous[1] - length) / max(previous[1], 1e-9)
            if ok and abs(change) < stop:
                break
        ctrl, level, length = best if found else start
        return EpigraphResult(rep.genes_of(ctrl[1:-1]), level, length, programs, status, time.perf_counter() - t0)

    def turn_excess(self, ctrl: np.ndarray) -> float:
        """How much tighter than the search holds it (objectives.CURVATURE_MARGIN inside the bound) the curve
        with control points `ctrl (N, 2)` turns, by its exact largest curvature (1/cell; at most 0 when it
        turns within, and with no bound): an iterate that turns tighter is no result of a step."""
        if self.max_curvature is None:
            return 0.0
        kappa = self.rep.max_curvature(self.rep.genes_of(ctrl[1:-1])[None])[0]
        return float(kappa - self.max_curvature / (1.0 + CURVATURE_MARGIN))

    def _turn_rows(self, ctrl: np.ndarray, first_row: int, aim: float = TURN_AIM) -> tuple:
        """The turning bound's rows of a program at control points `ctrl (N, 2)`, numbered from `first_row`:
        (rows, columns, values, lower, upper) of -aim k_max <= k + dk/dP . move <= aim k_max at the
        bend points, k the signed curvature and its gradient in the free points
        from k = (x'y'' - y'x'') / s^1.5, s = |C'|^2 (dk/dx' = y'' / s^1.5 - 3 k x' / s, dk/dy' = -x'' / s^1.5
        - 3 k y' / s, dk/dx'' = -y' / s^1.5, dk/dy'' = x' / s^1.5), at the bend points that turn near the
        bound (TURN_HELD, TURN_REACH). No bound: no rows."""
        empty = np.zeros(0, dtype=np.int64)
        if self.max_curvature is None:
            return empty, empty, np.zeros(0), np.zeros(0), np.zeros(0)
        d1, d2 = self.bend_bases
        v, a = d1 @ ctrl, d2 @ ctrl
        s = np.maximum((v ** 2).sum(axis=1), 1e-18)
        kappa = (v[:, 0] * a[:, 1] - v[:, 1] * a[:, 0]) / s ** 1.5
        limit = aim * self.max_curvature
        k, root = kappa, s ** -1.5
        b1, b2, used = self.bend_first, self.bend_second, self.bend_used  # (W, width): on each row's free points
        gx = (a[:, 1] * root - 3.0 * k * v[:, 0] / s)[:, None] * b1 - (v[:, 1] * root)[:, None] * b2
        gy = (-a[:, 0] * root - 3.0 * k * v[:, 1] / s)[:, None] * b1 + (v[:, 0] * root)[:, None] * b2
        turning = np.abs(k) >= TURN_HELD * self.max_curvature
        held = np.convolve(turning, np.ones(2 * TURN_REACH + 1), mode="same") > 0.0
        r, c = self.bend_pairs
        kept = held[r]
        row = (np.cumsum(held) - 1)[r[kept]]  # the held bend points' rows, in order
        rows = first_row + np.concatenate([row, row])
        cols = np.concatenate([c[kept], c[kept] + self.rep.n_free])  # x then y
        values = np.concatenate([gx[used][kept], gy[used][kept]])
        return rows, cols, values, (-limit - k)[held], (limit - k)[held]

    def _program(self, ctrl: np.ndarray, sampled: tuple, length: float, mode: str, bound: float,
                 multiplier: float, aim: float = TURN_AIM, trust: float = TRUST
                 ) -> tuple[np.ndarray | None, str, float]:
        """One convex program at control points `ctrl (N, 2)`, whose samples are `sampled` (`samples`): (the
        free points' move (n, 2), or None when the solver gives none, its status, the length row's
        multiplier). Variables: the move's x (n), its y (n), then t. Rows: one per (held point, obstacle
        line), then with a turning bound one per bend point (_turn_rows), then the length's first-order row."""
        rep = self.rep
        n = rep.n_free
        safer = mode == "safer"
        span, tau, points, distance = sampled
        level = float(distance.min())
        # a program moves a point at most `trust` (its basis weights sum to 1), so only obstacles within the
        # level it may reach plus that can come nearer than that level
        reach = (level if safer else bound) + 2.0 * trust
        near = np.flatnonzero(distance <= reach)
        minima = near[_local_minima(distance)[near]]
        # the shorter step pulls the curve tight round the corners: there it holds every point near one
        held = np.union1d(near[::STRIDE if safer else 1], minima)
        normals, offsets = self.lines(points[held], reach)
        point, slot = np.nonzero(np.isfinite(offsets))
        k = held[point]
        # each row: nx B dx + ny B dy - t >= offset - n . C(u), B the point's basis row on its span's points
        weights = np.einsum("pr,prw->pw", np.vander(tau[k], 4, increasing=True), self.span_band[span[k]])
        columns = self.span_columns[span[k]] - 1  # as free points (start and goal are 0 and N - 1)
        inside = (columns >= 0) & (columns < n)
        nx, ny = normals[point, slot, 0], normals[point, slot, 1]
        rows = np.repeat(np.arange(len(k)), inside.sum(axis=1))
        cols = columns[inside]
        values = weights[inside]
        turn_rows, turn_cols, turn_values, turn_lower, turn_upper = self._turn_rows(ctrl, len(k), aim)
        n_rows = len(k) + len(turn_lower)  # the length's row comes last
        a_rows = np.concatenate([rows, rows, np.arange(len(k)), turn_rows, np.full(2 * n, n_rows)])
        a_cols = np.concatenate([cols, cols + n, np.full(len(k), 2 * n), turn_cols, np.arange(2 * n)])
        # the length's gradient and Hessian in the free points, from the velocity at the quadrature's nodes
        velocity = self.speed @ ctrl  # (Q, 2)
        speed = np.maximum(np.linalg.norm(velocity, axis=1), 1e-12)
        unit = velocity / speed[:, None]
        s = self.speed[:, 1:-1]
        gradient = np.concatenate([s.T @ (self.speed_weights * unit[:, 0]), s.T @ (self.speed_weights * unit[:, 1])])
        per_row = inside.sum(axis=1)
        a_values = np.concatenate([np.repeat(nx, per_row) * values, np.repeat(ny, per_row) * values, -np.ones(len(k)),
                                   turn_values, gradient])
        lower = np.concatenate([offsets[point, slot] - (nx * points[k, 0] + ny * points[k, 1]), turn_lower])
        length_weight = multiplier if safer else 1.0
        hessian = scipy.sparse.identity(2 * n + 1, format="csc") * (2.0 * PROXIMAL)
        if length_weight > 0.0:  # the Hessian of w |v| in v is (w / |v|) (I - u u^T)
            curvature = length_weight * self.speed_weights / speed
            fs = self.free_speed
            # Along u the model is linear: where a move can reverse the velocity it promises a shorter curve
            # the shorter the velocity gets, past zero (a loop), and there the tangent gets 1 / |v| too, whose
            # model |v| + u . d + |d|^2 / (2 |v|) is above |v + d|. Only in the shorter step with no turning
            # bound: a curve that keeps one has no cusp, and the slower model cost it (REVERSIBLE); the safer
            # step's length is a bound the next program corrects
            reversible = not safer and self.max_curvature is None
            slow = (speed < REVERSIBLE * trust).astype(np.float64) if reversible else np.zeros(len(speed))
            parts = (1.0 - (1.0 - slow) * unit[:, 0] ** 2, -(1.0 - slow) * unit[:, 0] * unit[:, 1],
                     1.0 - (1.0 - slow) * unit[:, 1] ** 2)
            xx, xy, yy = (fs.T @ fs.multiply((curvature * c)[:, None]).tocsr() for c in parts)
            hessian = hessian + scipy.sparse.bmat([[xx, xy, None], [xy.T, yy, None],
                                                   [None, None, scipy.sparse.csc_matrix((1, 1))]], format="csc")
        # -t + PROXIMAL (t - level)^2 in the safer step; the length's model in the shorter one (t is held)
        g = np.append(np.zeros(2 * n), -1.0 - 2.0 * PROXIMAL * level) if safer else np.append(gradient, 0.0)
        # aimed a little inside the bound: the iterates come to it from above, by the second order
        uba = np.concatenate([np.full(len(k), np.inf), turn_upper,
                              [bound * (1.0 - AIM) - length if safer else np.inf]])
        t_lo, t_hi = (self.radius, np.inf) if safer else (bound, bound)
        free = ctrl[1:-1]
        lbx = np.concatenate([np.maximum(-trust, rep.lower[0] - free[:, 0]),
                              np.maximum(-trust, rep.lower[1] - free[:, 1]), [t_lo]])
        ubx = np.concatenate([np.minimum(trust, rep.upper[0] - free[:, 0]),
                              np.minimum(trust, rep.upper[1] - free[:, 1]), [t_hi]])
        h = _casadi_matrix(hessian)
        a = scipy.sparse.csr_matrix((a_values, (a_rows, a_cols)), shape=(n_rows + 1, 2 * n + 1))
        x0 = np.append(np.zeros(2 * n), min(max(t_lo, level), t_hi))
        # the shorter step's rows as they bind (its level is held: the rows near it at no move bind, and those its
        # solution breaks); the safer step, whose level rises, holds them all
        first = HELD_FIRST * trust if not safer else np.inf
        value, status, lam_a = solve_held_rows(h, g, a, np.append(lower, -np.inf), uba, lbx, ubx, x0, len(k), first)
        if value is None:
            return None, status, multiplier
        return np.column_stack([value[:n], value[n:2 * n]]), status, abs(float(lam_a[-1]))


def solve_held_rows(h, g: np.ndarray, a: scipy.sparse.csr_matrix, lba: np.ndarray, uba: np.ndarray, lbx: np.ndarray,
                    ubx: np.ndarray, x0: np.ndarray, obstacle: int, first: float) -> tuple:
    """The convex program min x'hx/2 + g'x, lba <= a x <= uba, lbx <= x <= ubx (`h` a casadi DM, `a` sparse rows)
    whose first `obstacle` rows are lower bounds most of which its solution leaves slack: (its solution, or None
    when the solver gives none, the solver's status, the multipliers of a's rows, 0 on those not held). Held at
    first: the obstacle rows within `first` of their bound at `x0` and every other row; the obstacle rows a
    solution breaks by more than ROW_TOLERANCE join, and it is solved again from that solution, at most ROW_ROUNDS
    times. Where the last solution breaks none it is the whole program's (convex: a solution of fewer of its
    rows that keeps the rest is one of all). OSQP's time grows with the rows it holds: a warehouse map's shortest
    path, pulled tight along aisles with racks within half a cell all the way, held 5,800-9,300 rows a program;
    held as they bind, 40-1,900 (benchmarks/README.md, "Rows held as they bind")."""
    import casadi

    obstacle_rows, obstacle_lower = a[:obstacle], lba[:obstacle]
    slack = obstacle_rows @ x0 - obstacle_lower
    held = np.concatenate([np.flatnonzero(slack <= first), np.arange(obstacle, a.shape[0])])
    x, lam_x, lam_held = x0, np.zeros(len(x0)), np.zeros(len(held))
    for _ in range(ROW_ROUNDS):
        a_held = _casadi_matrix(a[held])
        solver = casadi.conic("epigraph", QP_PLUGIN, {"h": h.sparsity(), "a": a_held.sparsity()},
                              {**QP_OPTIONS[QP_PLUGIN], "error_on_fail": False})
        # from the last solution and its multipliers (OSQP starts from both)
        result = solver(h=h, g=g, a=a_held, lba=lba[held], uba=uba[held], lbx=lbx, ubx=ubx, x0=x, lam_a0=lam_held,
                        lam_x0=lam_x)
        stats = solver.stats()
        status = str(stats.get("return_status", "?"))
        value = np.asarray(result["x"]).ravel()
        if not stats.get("success", False) or not np.all(np.isfinite(value)):
            return None, status, None
        x, lam_x, lam_held = value, np.asarray(result["lam_x"]).ravel(), np.asarray(result["lam_a"]).ravel()
        if len(held) == a.shape[0]:  # every row held (the safer step): the whole program's solution
            break
        broken = np.flatnonzero(obstacle_rows @ x - obstacle_lower < -ROW_TOLERANCE)
        broken = broken[~np.isin(broken, held)]
        if not len(broken):
            break
        grown = np.union1d(held, broken)
        lam_grown = np.zeros(len(grown))
        lam_grown[np.searchsorted(grown, held)] = lam_held
        held, lam_held = grown, lam_grown
    lam_a = np.zeros(a.shape[0])
    lam_a[held] = lam_held
    return x, status, lam_a


def _casadi_matrix(matrix: scipy.sparse.spmatrix):
    """A scipy sparse matrix as a casadi DM of the same non-zeros (compressed columns, as a DM holds them)."""
    import casadi

    columns = matrix.tocsc()
    columns.sort_indices()
    return casadi.DM(casadi.Sparsity(columns.shape[0], columns.shape[1], columns.indptr.tolist(),
                                     columns.indices.tolist()), columns.data)


def _band_columns(used: np.ndarray) -> np.ndarray:
    """(R, width) int: row by row the columns where `used (R, N)` is true, in order, padded to the widest
    row with columns where it is not."""
    width = int(used.sum(axis=1).max())
    return np.sort(np.argsort(~used, axis=1, kind="stable")[:, :width], axis=1)


def _bands(*bases: np.ndarray) -> tuple[np.ndarray, ...]:
    """(columns, then each of `bases (W, n)` on them, then where any is not zero; each (W, width)): row by
    row the columns where any basis is not zero, padded to the widest row with column 0 and weight 0."""
    used = np.logical_or.reduce([basis != 0.0 for basis in bases])
    columns = _band_columns(used)
    kept = np.take_along_axis(used, columns, axis=1)
    weights = [np.where(kept, np.take_along_axis(basis, columns, axis=1), 0.0) for basis in bases]
    return (np.where(kept, columns, 0), *weights, kept)


def _local_minima(values: np.ndarray) -> np.ndarray:
    """(P,) bool: where `values` is no larger than its neighbours along the curve."""
    minimum = np.ones(len(values), dtype=bool)
    minimum[1:] &= values[1:] <= values[:-1]
    minimum[:-1] &= values[:-1] <= values[1:]
    return minimum


# The default pipeline's polish of a clearance front (refine_front): the safest member made as safe as
# the limit's widest level allows, at that level's length and a little more, the shortest made shorter twice,
# at its own clearance and at SHORTEST_LEVEL above the least a feasible path keeps (where that is lower), and
# SPREAD members between made safer at their own length. Held at its own clearance (0.004-0.05 cell on the
# limit benchmark's maps under the turning bound), the shortest path stayed up to 0.9% above the Euclidean
# shortest: at each corner it turns round, a path that keeps c more is about c x its turn there longer (its arc
# round the corner). Held at the lower level alone, it gained 0.03-0.4% on five of the eleven maps and lost
# 0.02-0.2% on three, where the step found less (benchmarks/README.md, "The shortest end at the least clearance").
SHORTEST_LEVEL = 2e-3
WIDEST_SLACK = 3e-3  # the safest member's length bound: the limit's widest path's, this much longer
SPREAD = 0  # members between the ends, made safer at their own length (they gained nothing on the benchmark: 0)
END_PROGRAMS = 8  # the front's two ends are where the most is to gain: their steps may take more programs


@dataclass(frozen=True)
class PolishStep:
    member: int  # index of the front member (sorted by length) the step started from
    mode: str
    bound: float
    before: tuple[float, float]  # (length, clearance), exact
    after: tuple[float, float]
    accepted: bool
    programs: int
    seconds: float

    def as_dict(self) -> dict:
        return {"member": self.member, "mode": self.mode, "bound": round(self.bound, 6),
                "before": [round(float(v), 6) for v in self.before], "after": [round(float(v), 6) for v in self.after],
                "accepted": self.accepted, "programs": self.programs, "seconds": round(self.seconds, 4)}


def polish_plan(values: np.ndarray, widest_length: float | None, least: float = 0.0,
                spread: int = SPREAD) -> list[tuple[int, str, float, int]]:
    """The steps for a front of natural (length, clearance) `values (K, 2)` sorted by length: (member,
    mode, bound, programs) for the safest (safer, to the limit's widest path's length `widest_length` and a
    little more, or its own length if longer), the shortest (shorter, at its own clearance, and at
    SHORTEST_LEVEL above `least`, the clearance every feasible path keeps, where that is lower) and `spread`
    members evenly between them (safer, at their own length)."""
    k = len(values)
    if k == 0:
        return []
    safest = int(np.argmax(values[:, 1]))
    reach = float(values[safest, 0]) if widest_length is None else max(float(values[safest, 0]),
                                                                       widest_length * (1.0 + WIDEST_SLACK))
    own, low = float(values[0, 1]), least + SHORTEST_LEVEL
    plan = [(safest, "safer", reach, END_PROGRAMS), (0, "shorter", own, END_PROGRAMS)]
    if low < own:
        plan.append((0, "shorter", low, END_PROGRAMS))
    for member in np.linspace(0, k - 1, spread + 2)[1:-1].round().astype(int):
        if int(member) not in (0, safest):
            plan.append((int(member), "safer", float(values[member, 0]), PROGRAMS))
    return plan
