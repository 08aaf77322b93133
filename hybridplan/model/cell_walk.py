"""The exact walk of paths through the grid's cells (numba kernels): what every objective is made of.

A path is a polyline through points sampled along the curve (at most 0.05 cell apart for the
contract's exact values). Each segment is walked exactly cell by cell, cut where it crosses a grid
line, and every piece is attributed to the cell that holds it. From the pieces, per path:
- length: sum of piece lengths;
- potential: sum of P(cell) x piece length;
- crossings / overshoot: distinct obstacle cells with a piece of positive length / length off the map;
- hindrance: distinct obstacle cells in the neighbourhoods of the distinct cells visited;
- visibility: mean of the per-cell visibility over the distinct cells visited.
A model scores length and one or more safety measures (all in the same walk).
Cells off the map have no potential, hindrance or visibility; leaving the map is paid for in overshoot.
A piece that only touches a cell (through a corner) does not visit it. A piece that runs exactly along a
grid line lies between two cells and is given to the free one of them, on all four sides alike (an
obstacle's edge is touched, not entered); between two obstacle cells it crosses one. Passing through
the corner point shared by two diagonally opposite obstacle cells (a pinch) crosses both: no route of
positive width passes there (CONTRACT section 1).
The kernels here fill arrays; `objectives.ObjectiveModel` calls them and turns their sums into objectives.
"""

from __future__ import annotations

import threading

import numpy as np
from numba import njit

from hybridplan.model.clearance import span_steps
from hybridplan.model.grid import read_only

_POSITIVE = 1e-12  # a piece shorter than this only touches a cell (a corner or an edge)
_VERTEX = 1e-9  # a path point this close to a grid corner point passes through it
# Each measure is one bit, so that one walk can accumulate several at once.
# Clearance is not walked cell by cell: it is the smallest exact point clearance over the samples
# (clearance.min_clearance_of_curves), filled in after the walk.
_POTENTIAL_BIT, _HINDRANCE_BIT, _VISIBILITY_BIT, _CLEARANCE_BIT = 1, 2, 4, 8
_MEASURE_CODE = {"potential": _POTENTIAL_BIT, "hindrance": _HINDRANCE_BIT, "visibility": _VISIBILITY_BIT,
                 "clearance": _CLEARANCE_BIT}


@njit(cache=True, nogil=True, inline="always")
def _first_crossing(x0, dx):
    """Segment parameter where x0 + t dx first meets a grid line, and the step between such lines."""
    if dx > 0.0:
        return (np.floor(x0) + 1.0 - x0) / dx, 1.0 / dx
    if dx < 0.0:
        return (np.ceil(x0) - 1.0 - x0) / dx, -1.0 / dx
    return np.inf, np.inf


# Per-path accumulators of the walk, in one small array so the helpers can share them.
_TOTAL, _OUTSIDE, _POT, _CROSSED, _NEAR, _VIS_SUM, _VIS_COUNT, _RARE = range(8)
_ACCUMULATORS = 8


@njit(cache=True, nogil=True)
def _free_cell(occ, i, j):
    h, w = occ.shape
    return 0 <= i < w and 0 <= j < h and not occ[j, i]


@njit(cache=True, nogil=True)
def _on_map(occ, i, j):
    h, w = occ.shape
    return 0 <= i < w and 0 <= j < h


@njit(cache=True, nogil=True)
def _edge_cell(occ, i, j, along_x, along_y):
    """The cell that a piece in half-open cell (i, j) belongs to. A piece along the grid line y = j
    (`along_y`) lies between cells (i, j) and (i, j - 1), and one along x = i (`along_x`) between
    (i, j) and (i - 1, j): it goes to the free one, else to the one on the map, so that an edge is
    treated alike from all four sides."""
    if along_y and not along_x:
        if not _free_cell(occ, i, j) and (_free_cell(occ, i, j - 1)
                                          or (not _on_map(occ, i, j) and _on_map(occ, i, j - 1))):
            return i, j - 1
    elif along_x and not along_y:
        if not _free_cell(occ, i, j) and (_free_cell(occ, i - 1, j)
                                          or (not _on_map(occ, i, j) and _on_map(occ, i - 1, j))):
            return i - 1, j
    return i, j


@njit(cache=True, nogil=True, inline="always")
def _near_corner(x, y):
    return abs(x - np.floor(x + 0.5)) <= _VERTEX and abs(y - np.floor(y + 0.5)) <= _VERTEX


@njit(cache=True, nogil=True)
def _pinch_cells(occ, x, y):
    """If (x, y) is a grid corner point shared by two diagonally opposite obstacle cells, the flat
    indices of those two cells (the first pair found), else (-1, -1)."""
    if not _near_corner(x, y):
        return -1, -1
    h, w = occ.shape
    i, j = int(np.floor(x + 0.5)), int(np.floor(y + 0.5))
    if 0 < i < w and 0 < j < h:
        if occ[j - 1, i - 1] and occ[j, i]:
            return (j - 1) * w + i - 1, j * w + i
        if occ[j, i - 1] and occ[j - 1, i]:
            return j * w + i - 1, (j - 1) * w + i
    return -1, -1


@njit(cache=True, nogil=True)
def _count_pinch(occ, x, y, b, stamp_visit, acc):
    """Count the two obstacle cells of a pinch at (x, y) as crossed by path b (distinct cells)."""
    c0, c1 = _pinch_cells(occ, x, y)
    if c0 >= 0:
        for c in (c0, c1):
            if stamp_visit[c] != b:
                stamp_visit[c] = b
                acc[_CROSSED] += 1.0


@njit(cache=True, nogil=True, inline="always")
def _walk_segment(x0, y0, x1, y1, run, run_along_x, run_along_y, careful, b, occ, potential, visibility,
                  measures, radius, stamp_visit, stamp_near, acc):
    """Walk the segment from (x0, y0) to (x1, y1) of path b, which leaves the cell of (x0, y0), and add
    it to b's accumulators `acc`: first `run`, the length walked in the cell of (x0, y0) so far, as one
    piece (`run_along_x`/`_y`: all of it lies on that cell's left/bottom grid line); then the segment
    cut at the vertical and horizontal grid lines it crosses, each piece given to the cell that holds
    its midpoint. Callers lengthen `run` instead while a segment stays in one cell (`_same_cell`).

    Pieces along a grid line and points on a corner point (pinches) are rare, and testing for them
    in full made the walk 1.8 times slower. So with `careful` False the walk only notices them
    (`acc[_RARE]`), and the caller walks that path again with `careful` True, which gives such a
    piece to its free side (`_edge_cell`) and counts pinches. Both passes are this code, inlined into the
    walkers (`_walk_curve`, `_walk_polyline`). The walkers themselves are ordinary calls: numba's own
    inlining copies a function's IR at every call site, and with the walkers inlined too the two scoring
    kernels took 48 s to compile, against 32 s now, at the same speed (benchmarks/README, "Speed").

    A stamp `stamp_*[cell] == b` marks a cell already counted for path b, so a distinct cell costs
    O(1) and the work follows the path's length, not the map's area. `measures` holds one bit per
    safety measure to accumulate.
    """
    h, w = occ.shape
    dx = x1 - x0
    dy = y1 - y0
    seg = np.sqrt(dx * dx + dy * dy)
    tx, dtx = _first_crossing(x0, dx)
    ty, dty = _first_crossing(y0, dy)
    seg_along_x = (dx == 0.0) & (x0 == np.floor(x0))
    seg_along_y = (dy == 0.0) & (y0 == np.floor(y0))
    if seg_along_x | seg_along_y | run_along_x | run_along_y | _near_corner(x0, y0):
        acc[_RARE] = 1.0
    if careful:
        _count_pinch(occ, x0, y0, b, stamp_visit, acc)
    # The first piece is the open run, in the cell of (x0, y0); the segment's own pieces follow.
    i, j = int(np.floor(x0)), int(np.floor(y0))
    if careful and (run_along_x | run_along_y):
        i, j = _edge_cell(occ, i, j, run_along_x, run_along_y)
    piece = run
    t = 0.0
    while True:
        acc[_TOTAL] += piece
        if i < 0 or i >= w or j < 0 or j >= h:
            acc[_OUTSIDE] += piece
        else:
            if measures & _POTENTIAL_BIT:
                acc[_POT] += potential[j, i] * piece
            c = j * w + i
            if piece > _POSITIVE and stamp_visit[c] != b:
                stamp_visit[c] = b
                if occ[j, i]:
                    acc[_CROSSED] += 1.0
                if measures & _VISIBILITY_BIT:
                    acc[_VIS_SUM] += visibility[j, i]
                    acc[_VIS_COUNT] += 1.0
                if measures & _HINDRANCE_BIT:
                    for nj in range(max(j - radius, 0), min(j + radius + 1, h)):
                        for ni in range(max(i - radius, 0), min(i + radius + 1, w)):
                            nc = nj * w + ni
                            if occ[nj, ni] and stamp_near[nc] != b:
                                stamp_near[nc] = b
                                acc[_NEAR] += 1.0
        if t >= 1.0:
            return
        tn = min(tx, ty, 1.0)
        # A corner point is where an x line and a y line are crossed at once, or any crossing of a
        # piece that runs along a line.
        if abs(tx - ty) * seg <= _VERTEX:
            acc[_RARE] = 1.0
            if careful:
                _count_pinch(occ, x0 + tn * dx, y0 + tn * dy, b, stamp_visit, acc)
        elif careful and (seg_along_x | seg_along_y):
            _count_pinch(occ, x0 + tn * dx, y0 + tn * dy, b, stamp_visit, acc)
        piece = (tn - t) * seg
        tm = 0.5 * (t + tn)
        i = int(np.floor(x0 + tm * dx))
        j = int(np.floor(y0 + tm * dy))
        if careful and (seg_along_x | seg_along_y):
            i, j = _edge_cell(occ, i, j, seg_along_x, seg_along_y)
        if tn == tx:
            tx += dtx
        if tn == ty:
            ty += dty
        t = tn


@njit(cache=True, nogil=True, inline="always")
def _same_cell(x0, y0, x1, y1):
    """Whether both points lie in one (half-open) cell, so the segment between them does too (convex)."""
    return np.floor(x0) == np.floor(x1) and np.floor(y0) == np.floor(y1)


@njit(cache=True, nogil=True, inline="always")
def _forward_differences(a1, a2, a3, h):
    """First, second and third forward differences at t = 0, step h, of a1 t + a2 t^2 + a3 t^3."""
    h2 = h * h
    h3 = h2 * h
    return a1 * h + a2 * h2 + a3 * h3, 2.0 * a2 * h2 + 6.0 * a3 * h3, 6.0 * a3 * h3


@njit(cache=True, nogil=True)
def _store(acc, b, codes, length, safety, crossings, overshoot):
    """Path b's values from its accumulators; `safety[b, k]` is the measure `codes[k]`."""
    length[b] = acc[_TOTAL]
    overshoot[b] = acc[_OUTSIDE]
    crossings[b] = int(acc[_CROSSED])
    for k in range(codes.shape[0]):
        if codes[k] == _POTENTIAL_BIT:
            safety[b, k] = acc[_POT]
        elif codes[k] == _HINDRANCE_BIT:
            safety[b, k] = acc[_NEAR]
        elif codes[k] == _VISIBILITY_BIT:
            safety[b, k] = acc[_VIS_SUM] / acc[_VIS_COUNT] if acc[_VIS_COUNT] > 0 else 0.0


@njit(cache=True, nogil=True)
def _measure_bits(codes):
    bits = 0
    for code in codes:
        bits |= code
    return bits


@njit(cache=True, nogil=True)
def _walk_polyline(paths, b, stamp, careful, occ, potential, visibility, measures, radius,
                   stamp_visit, stamp_near, acc):
    """Walk polyline b of `paths (B, M, 2)` into `acc` (cells stamped with `stamp`)."""
    acc[:] = 0.0
    run = 0.0
    last = paths.shape[1] - 1
    along_x = paths[b, 0, 0] == np.floor(paths[b, 0, 0])
    along_y = paths[b, 0, 1] == np.floor(paths[b, 0, 1])
    for k in range(last):
        x0, y0, x1, y1 = paths[b, k, 0], paths[b, k, 1], paths[b, k + 1, 0], paths[b, k + 1, 1]
        # This step is written out here and in _walk_curve: as a helper that returns the run, even
        # inlined, it made numba's code about ten times slower.
        if _same_cell(x0, y0, x1, y1):
            run += np.sqrt((x1 - x0) * (x1 - x0) + (y1 - y0) * (y1 - y0))
            along_x &= x1 == x0
            along_y &= y1 == y0
        else:
            _walk_segment(x0, y0, x1, y1, run, along_x, along_y, careful, stamp, occ, potential, visibility,
                          measures, radius, stamp_visit, stamp_near, acc)
            run = 0.0
            along_x = x1 == np.floor(x1)
            along_y = y1 == np.floor(y1)
    end_x, end_y = paths[b, last, 0], paths[b, last, 1]
    _walk_segment(end_x, end_y, end_x, end_y, run, along_x, along_y, careful, stamp, occ, potential, visibility,
                  measures, radius, stamp_visit, stamp_near, acc)  # the last run


@njit(cache=True, nogil=True)
def _score_paths(paths, occ, potential, visibility, codes, radius, stamp_visit, stamp_near, first_stamp,
                 length, safety, crossings, overshoot):
    """Exact scoring of polylines `paths (B, M, 2)`; writes the output arrays (`safety` is (B, K)). Path b
    marks cells with the stamps first_stamp + 2b and + 2b + 1 (`Stamps`)."""
    measures = _measure_bits(codes)
    acc = np.zeros(_ACCUMULATORS)
    for b in range(paths.shape[0]):
        _walk_polyline(paths, b, first_stamp + 2 * b, False, occ, potential, visibility, measures, radius,
                       stamp_visit, stamp_near, acc)
        if acc[_RARE]:
            _walk_polyline(paths, b, first_stamp + 2 * b + 1, True, occ, potential, visibility, measures, radius,
                           stamp_visit, stamp_near, acc)
        _store(acc, b, codes, length, safety, crossings, overshoot)


@njit(cache=True, nogil=True)
def _walk_curve(coefs, b, stamp, careful, spacing, occ, potential, visibility, measures, radius,
                stamp_visit, stamp_near, acc):
    """Walk curve b (span coefficients `coefs[b]`) into `acc`, sampled span by span (see `_score_spans`)."""
    acc[:] = 0.0
    run = 0.0
    px = coefs[b, 0, 0, 0]
    py = coefs[b, 0, 0, 1]
    along_x = px == np.floor(px)
    along_y = py == np.floor(py)
    for s in range(coefs.shape[1]):
        coef = coefs[b, s]
        n = span_steps(coef, spacing)
        # The points at t = q / n by forward differences (a cubic's third difference is constant):
        # three additions per coordinate and point. Horner's rule with a division for t made the
        # whole kernel 1.5 times slower. The span's end is taken exactly, so spans join exactly.
        x, dx1, dx2, dx3 = coef[0, 0], *_forward_differences(coef[1, 0], coef[2, 0], coef[3, 0], 1.0 / n)
        y, dy1, dy2, dy3 = coef[0, 1], *_forward_differences(coef[1, 1], coef[2, 1], coef[3, 1], 1.0 / n)
        for q in range(1, n + 1):
            if q < n:
                x += dx1
                y += dy1
                dx1 += dx2
                dy1 += dy2
                dx2 += dx3
                dy2 += dy3
            else:
                x = coef[0, 0] + coef[1, 0] + coef[2, 0] + coef[3, 0]
                y = coef[0, 1] + coef[1, 1] + coef[2, 1] + coef[3, 1]
            if _same_cell(px, py, x, y):
                run += np.sqrt((x - px) * (x - px) + (y - py) * (y - py))
                along_x &= x == px
                along_y &= y == py
            else:
                _walk_segment(px, py, x, y, run, along_x, along_y, careful, stamp, occ, potential, visibility,
                              measures, radius, stamp_visit, stamp_near, acc)
                run = 0.0
                along_x = x == np.floor(x)
                along_y = y == np.floor(y)
            px = x
            py = y
    _walk_segment(px, py, px, py, run, along_x, along_y, careful, stamp, occ, potential, visibility,
                  measures, radius, stamp_visit, stamp_near, acc)  # the last run


@njit(cache=True, nogil=True)
def _score_spans(coefs, spacing, occ, potential, visibility, codes, radius, stamp_visit, stamp_near, first_stamp,
                 length, safety, crossings, overshoot):
    """Exact scoring of piecewise-cubic curves, sampled span by span and never stored.

    `coefs (B, S, 4, 2)` are the power-basis coefficients of each curve's spans: on span s,
    C(t) = sum_r coefs[b, s, r] t^r, t in [0, 1] (`Representation.coefficients`). Each span gets only
    as many points as its own speed needs (a bound on |C'(t)| over the span), so every chord, no
    longer than its arc, is at most `spacing`. Stamps as in `_score_paths`.
    """
    measures = _measure_bits(codes)
    acc = np.zeros(_ACCUMULATORS)
    for b in range(coefs.shape[0]):
        _walk_curve(coefs, b, first_stamp + 2 * b, False, spacing, occ, potential, visibility, measures, radius,
                    stamp_visit, stamp_near, acc)
        if acc[_RARE]:
            _walk_curve(coefs, b, first_stamp + 2 * b + 1, True, spacing, occ, potential, visibility, measures,
                        radius, stamp_visit, stamp_near, acc)
        _store(acc, b, codes, length, safety, crossings, overshoot)


@njit(cache=True, nogil=True)
def segment_is_free(occ, x0, y0, x1, y1):
    """Exactly whether the segment stays on the map and passes through no obstacle cell and no pinch.

    The same walk as `_score_paths`, for one segment, stopping at the first piece of positive
    length in an obstacle cell or off the map, or at a pinch; touching a corner or running along an
    obstacle's edge is allowed, as in the objectives. OMPL's motion validator calls this, so seeds are
    feasible by the objectives' own definition.
    """
    h, w = occ.shape
    dx = x1 - x0
    dy = y1 - y0
    seg = np.sqrt(dx * dx + dy * dy)
    if _pinch_cells(occ, x0, y0)[0] >= 0:
        return False
    if seg == 0.0:
        i, j = int(np.floor(x0)), int(np.floor(y0))
        return 0 <= i < w and 0 <= j < h and not occ[j, i]
    tx, dtx = _first_crossing(x0, dx)
    ty, dty = _first_crossing(y0, dy)
    along_x = dx == 0.0 and x0 == np.floor(x0)
    along_y = dy == 0.0 and y0 == np.floor(y0)
    t = 0.0
    while t < 1.0:
        tn = min(tx, ty, 1.0)
        if _pinch_cells(occ, x0 + tn * dx, y0 + tn * dy)[0] >= 0:
            return False
        if (tn - t) * seg > _POSITIVE:
            tm = 0.5 * (t + tn)
            i, j = _edge_cell(occ, int(np.floor(x0 + tm * dx)), int(np.floor(y0 + tm * dy)), along_x, along_y)
            if i < 0 or i >= w or j < 0 or j >= h or occ[j, i]:
                return False
        if tn == tx:
            tx += dtx
        if tn == ty:
            ty += dty
        t = tn
    return True


class Stamps(threading.local):
    """The scoring kernels' marks of the cells a path has already counted (`stamp[cell] == the path's
    stamp`), kept from call to call (one set per thread, for callers that score from several). Filling two
    arrays of the map's size at every call cost more than the walk on large maps (55 ms a call at 2048 x
    2048, 185 ms at 4096 x 4096, some 700 calls a run); each call takes stamp values above every earlier
    call's instead, so no earlier mark can match."""

    visit: np.ndarray | None = None
    near: np.ndarray | None = None
    next_stamp = 0

    def take(self, cells: int, paths: int, hindrance: bool) -> tuple[np.ndarray, np.ndarray, int]:
        """(stamp_visit, stamp_near, first_stamp) for one call on `paths` paths over `cells` cells; the
        neighbourhood marks are a stand-in of one cell unless the hindrance is scored."""
        if self.visit is None or self.visit.size != cells:
            self.visit, self.near, self.next_stamp = np.full(cells, -1, np.int32), None, 0
        if hindrance and (self.near is None or self.near.size != cells):
            self.near = np.full(cells, -1, np.int32)  # marks below next_stamp, all -1, match no later call
        if self.next_stamp + 2 * paths >= _LAST_STAMP:  # int32: start again from clean marks
            self.visit.fill(-1)
            if self.near is not None:
                self.near.fill(-1)
            self.next_stamp = 0
        first = self.next_stamp
        self.next_stamp += 2 * paths
        near = self.near if hindrance else _NO_NEAR
        return self.visit, near, first


_LAST_STAMP = 2**31 - 1
_NO_NEAR = np.full(1, -1, np.int32)  # what the kernels get for the neighbourhood marks without hindrance
STAMPS = Stamps()


def integrate_field(occupancy: np.ndarray, field: np.ndarray, paths: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact (length, line integral of the cell-constant `field (H, W)`, feasible) of the polylines
    `paths (B, M, 2)`, each (B,): the potential's walk with any field (the lattice's move costs)."""
    paths = np.ascontiguousarray(paths, dtype=np.float64)
    b = len(paths)
    length, integral = np.empty(b), np.empty((b, 1))
    crossings, overshoot = np.empty(b, dtype=np.int64), np.empty(b)
    visit, near, first = STAMPS.take(occupancy.size, b, hindrance=False)
    _score_paths(paths, read_only(occupancy, np.bool_), read_only(field), read_only(np.zeros((1, 1))),
                 np.array([_POTENTIAL_BIT], dtype=np.int64), 0, visit, near, first, length, integral, crossings,
                 overshoot)
    return length, integral[:, 0], (crossings == 0) & (overshoot <= 0.0)
