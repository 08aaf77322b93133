"""The exact length-clearance limit: for a clearance level c, the shortest path that keeps c from every
obstacle cell (a closed unit square) and from the map's edge, in exact geometry.

A path that keeps c is a path of a point in the free space F_c: the map shrunk by c, minus every obstacle
square grown by c. The grown squares' union is the obstacle cells' union grown by c, whose boundary is
made of the cells' edges offset by c and of arcs of radius c around the union's convex corners (an
obstacle cell's corner where the three other cells that meet there are free). A shortest path in F_c is
taut: straight segments tangent to those arcs, and stretches along them. So it is a shortest path in the
tangent graph: its nodes are the tangent points, on each corner's outward quarter circle, of the segments
tangent to two arcs (four per pair of equal circles: two outer, two crossing) or from the start or the goal
to an arc; its edges are those segments that keep c, and the arcs between consecutive tangent points of a
corner that keep c. Dijkstra's algorithm on it gives L(c) exactly, up to the tolerance of the tests.

Two graphs bracket L(c) (`shortest_keeping`):
- `relaxed`: arcs of radius c, a segment or arc kept if it keeps c - TOLERANCE. It holds every piece of the
  true shortest path and maybe some more, which can only shorten: its length is a lower bound.
- otherwise: arcs of radius c + TOLERANCE, a segment or arc kept if it keeps c: a path of lines and arcs that
  keeps c, whose length is an upper bound. This is the path the seeding fits.
Corners no point of whose quarter circle can keep c are dropped first (sampled ARC_SPACING apart, with the
slack a 1-Lipschitz distance leaves between samples); the pair loop is O(corners^2), which is why
`MAX_CORNERS` bounds it (the caller falls back, and says so), and why `limit_plans` measures every pair
once, just above R, and at the levels above only the pairs joined there (`Candidates`).

Every test is exact. A segment: it steps along where the distance transform proves a disc around the
point clear, and measures its exact distance to the obstacle squares (clearance.py) in one-cell pieces
where it does not. An arc: its exact distance to each square near it (`_arc_square`).

A turning bound (`turning_radius` rho > c): the path's arcs of radius c turn tighter than a vehicle may.
The same graph on circles of radius rho moved into their cells (`turning_corners`) gives a path of lines
and arcs of radius rho that keeps c: a path that keeps c and turns no tighter than rho, so its length is an
upper bound on the shortest such path's (L(c) stays a lower bound). On a 64 x 64 random map at rho = 0.51
cell it is 0.05-0.1% longer than L(c) at levels up to 0.44 cell; under a half-cell bound its staircase
keeps 0.976-0.997 of the plain limit's hypervolume on benchmarks/limit.py's 11 maps.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from numba import njit
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from hybridplan.model.clearance import SQRT2, point_clearance, segment_clearance
from hybridplan.model.grid import Grid
from hybridplan.model.threads import over_rows

TOLERANCE = 1e-7  # cells: how much the two graphs relax and tighten the level
ARC_SPACING = 0.02  # cells between the samples of a corner's quarter circle in `live_corners`
ARC_STEP = math.pi / 32  # radians between the points of an arc in a written path (its chords stay within
# c (1 - cos(pi / 64)) = 0.0012 c of it)
# widest_level first tries this much (relative) under the ends' clearance: a task whose ends sit in the
# middle of a corridor as wide as the route's narrowest passage keeps exactly that, and the graphs' tolerance
# would otherwise miss it
TOP_SLACK = 1e-5
MAX_CORNERS = 6000  # the pair loop's size: about 18 million pairs, a few seconds
# corner quarters: the outward quarter of an obstacle cell's corner, by the signs (sx, sy) of its directions
QUARTERS = ((1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0))


def convex_corners(occupancy: np.ndarray) -> np.ndarray:
    """(N, 5) float rows (x, y, sx, sy, cell): each convex corner of the obstacle cells' union, the signs of
    its outward quarter's directions, and the flat index (j W + i) of the obstacle cell it is a corner of.
    A corner is convex when the other three cells that meet at it are free (cells off the map count as
    free); at a pinch (two diagonally opposite obstacle cells) neither cell's corner is convex."""
    occ = np.asarray(occupancy, dtype=bool)
    h, w = occ.shape
    padded = np.zeros((h + 2, w + 2), dtype=bool)
    padded[1:-1, 1:-1] = occ
    rows = []
    # the corner point (x, y) of cell (i, j) = (x - 1 + (sx < 0), ...): the cell lies opposite its quarter
    for sx, sy in QUARTERS:
        di, dj = (1 if sx > 0 else 0), (1 if sy > 0 else 0)  # the corner, from the cell's lower-left
        jj, ii = np.nonzero(occ)
        # the three other cells at the corner, in padded indices (cell (i, j) is padded[j + 1, i + 1])
        ox, oy = int(sx), int(sy)
        free = (~padded[jj + 1, ii + 1 + ox]) & (~padded[jj + 1 + oy, ii + 1]) & (~padded[jj + 1 + oy, ii + 1 + ox])
        ii, jj = ii[free], jj[free]
        rows.append(np.column_stack([ii + di, jj + dj, np.full(len(ii), sx), np.full(len(ii), sy), jj * w + ii]))
    return np.vstack(rows).astype(np.float64) if rows else np.zeros((0, 5))


@njit(cache=True, nogil=True)
def _clearance_except(occ, x, y, reach, own):
    """min(reach, distance from (x, y) to the map's edge and to every obstacle square but cell `own`)."""
    h, w = occ.shape
    d = min(reach, x, w - x, y, h - y)
    if d <= 0.0:
        return d
    squared = d * d
    for cj in range(max(int(math.floor(y - d)), 0), min(int(math.floor(y + d)), h - 1) + 1):
        dy = max(cj - y, 0.0, y - (cj + 1.0))
        if dy * dy >= squared:
            continue
        for ci in range(max(int(math.floor(x - d)), 0), min(int(math.floor(x + d)), w - 1) + 1):
            if occ[cj, ci] and cj * w + ci != own:
                dx = max(ci - x, 0.0, x - (ci + 1.0))
                squared = min(squared, dx * dx + dy * dy)
    return min(d, math.sqrt(squared))


@njit(cache=True, nogil=True, inline="always")
def _angle_in(theta, phi0, phi1):
    """Whether the angle theta lies in [phi0, phi1] (phi1 - phi0 at most pi), taken modulo 2 pi."""
    t = (theta - phi0 + math.pi) % (2.0 * math.pi) - math.pi + phi0
    return phi0 <= t <= phi1


@njit(cache=True, nogil=True)
def _arc_square(cx, cy, r, phi0, phi1, i, j):
    """The exact distance from the arc of radius r about (cx, cy) from angle phi0 to phi1 (phi0 <= phi1 <=
    phi0 + pi) to the closed square [i, i + 1] x [j, j + 1]. The closest pair of an arc and a convex
    polygon that do not meet has an end of the arc (its distance to the square), or a point of the arc
    radially in line with a corner of the square or with the foot of the centre's perpendicular on an edge
    (the distance along that ray); they meet where the circle crosses an edge within the arc."""
    best = math.inf
    for phi in (phi0, phi1):
        x, y = cx + r * math.cos(phi), cy + r * math.sin(phi)
        dx = max(i - x, 0.0, x - (i + 1.0))
        dy = max(j - y, 0.0, y - (j + 1.0))
        best = min(best, math.sqrt(dx * dx + dy * dy))
    if best == 0.0:
        return 0.0
    for k in range(4):  # edges: y = j (k 0), y = j + 1 (1), x = i (2), x = i + 1 (3)
        horizontal = k < 2
        fixed = (j + k) if horizontal else (i + k - 2)
        lo = float(i) if horizontal else float(j)
        offset = (fixed - cy) if horizontal else (fixed - cx)
        centre_along = cx if horizontal else cy
        # where the circle crosses the edge's line: along = centre_along +- sqrt(r^2 - offset^2)
        rest = r * r - offset * offset
        if rest >= 0.0:
            root = math.sqrt(rest)
            for along in (centre_along - root, centre_along + root):
                if lo <= along <= lo + 1.0:
                    px, py = (along, fixed) if horizontal else (fixed, along)
                    if _angle_in(math.atan2(py - cy, px - cx), phi0, phi1):
                        return 0.0
        # the foot of the centre's perpendicular on the edge
        foot = min(max(centre_along, lo), lo + 1.0)
        for along in (foot, lo, lo + 1.0):  # the foot, and the edge's two ends (the square's corners)
            px, py = (along, fixed) if horizontal else (fixed, along)
            if _angle_in(math.atan2(py - cy, px - cx), phi0, phi1):
                best = min(best, abs(math.sqrt((px - cx) ** 2 + (py - cy) ** 2) - r))
    return best


@njit(cache=True, nogil=True)
def _arc_keeps(occ, cx, cy, radius, phi0, phi1, own, keep):
    """Whether the arc of `radius` about (cx, cy) from angle phi0 to phi1 keeps `keep` from every obstacle
    square but cell `own` (exactly, _arc_square) and from the map's edge."""
    h, w = occ.shape
    # the map's edge: the arc's extremes in x and y lie at its ends or where it crosses an axis direction
    for phi in (phi0, phi1, 0.0, 0.5 * math.pi, math.pi, 1.5 * math.pi):
        if phi == phi0 or phi == phi1 or _angle_in(phi, phi0, phi1):
            x, y = cx + radius * math.cos(phi), cy + radius * math.sin(phi)
            if min(x, w - x, y, h - y) < keep:
                return False
    reach = radius + keep  # a square farther than this from the centre keeps `keep` from every arc point
    for cj in range(max(int(math.floor(cy - reach)), 0), min(int(math.floor(cy + reach)), h - 1) + 1):
        dy = max(cj - cy, 0.0, cy - (cj + 1.0))
        for ci in range(max(int(math.floor(cx - reach)), 0), min(int(math.floor(cx + reach)), w - 1) + 1):
            if not occ[cj, ci] or cj * w + ci == own:
                continue
            dx = max(ci - cx, 0.0, cx - (ci + 1.0))
            if dx * dx + dy * dy < reach * reach and _arc_square(cx, cy, radius, phi0, phi1, ci, cj) < keep:
                return False
    return True


@njit(cache=True, nogil=True)
def _meets_obstacle(occ, x0, y0, x1, y1):
    """Whether the segment (on the map) meets an obstacle cell: the cells of its pieces between grid lines,
    a cell walk (a piece on a grid line is given to the cell above or to the right; either way it touches
    an obstacle where this says so). A quick test that rejects most segments before the exact one."""
    h, w = occ.shape
    dx, dy = x1 - x0, y1 - y0
    # the parameters where the segment crosses vertical and horizontal grid lines, merged in order
    tx, ty = math.inf, math.inf
    stepx, stepy = math.inf, math.inf
    if dx != 0.0:
        stepx = 1.0 / abs(dx)
        tx = ((math.floor(x0) + 1.0 - x0) if dx > 0 else (x0 - math.ceil(x0) + 1.0)) * stepx
    if dy != 0.0:
        stepy = 1.0 / abs(dy)
        ty = ((math.floor(y0) + 1.0 - y0) if dy > 0 else (y0 - math.ceil(y0) + 1.0)) * stepy
    t = 0.0
    while t < 1.0:
        tn = min(tx, ty, 1.0)
        if tn > t:
            tm = 0.5 * (t + tn)
            i = min(max(int(math.floor(x0 + tm * dx)), 0), w - 1)
            j = min(max(int(math.floor(y0 + tm * dy)), 0), h - 1)
            if occ[j, i]:
                return True
        if tn == tx:
            tx += stepx
        if tn == ty:
            ty += stepy
        t = tn
    return False


@njit(cache=True, nogil=True)
def segment_keeps(occ, centre_distance, x0, y0, x1, y1, keep):
    """Whether the segment keeps at least `keep` from every obstacle square and from the map's edge, exactly.
    Where the distance transform proves a disc around a point clear (its cell's centre distance less
    sqrt(2) bounds every point's clearance there from below), it steps past the disc; elsewhere it measures
    the next piece of at most one cell exactly."""
    h, w = occ.shape
    if min(x0, w - x0, y0, h - y0, x1, w - x1, y1, h - y1) < keep:  # the edge: nearest at an end
        return False
    length = math.sqrt((x1 - x0) ** 2 + (y1 - y0) ** 2)
    if length == 0.0:
        return point_clearance(occ, centre_distance, x0, y0, keep + 1.0) >= keep
    if keep > 0.0 and _meets_obstacle(occ, x0, y0, x1, y1):
        return False
    ux, uy = (x1 - x0) / length, (y1 - y0) / length
    t = 0.0
    while t < length:
        px, py = x0 + t * ux, y0 + t * uy
        free = centre_distance[min(int(py), h - 1), min(int(px), w - 1)] - SQRT2 - keep
        if free > 0.5:
            t += free
            continue
        t1 = min(t + 1.0, length)
        if segment_clearance(occ, centre_distance, px, py, x0 + t1 * ux, y0 + t1 * uy, keep + 1.0) < keep:
            return False
        t = t1
    return True


@njit(cache=True, nogil=True, inline="always")
def _in_quarter(mx, my, sx, sy):
    return sx * mx >= -1e-9 and sy * my >= -1e-9


@njit(cache=True, nogil=True)
def live_corners(occ, centre_distance, corners, radius, keep):
    """(N,) bool: whether some point of each corner's outward quarter circle of `radius` may keep `keep`
    from every other obstacle square and from the edge (a corner with none cannot be on a path that keeps
    it; one that may is kept, so that the relaxed graph drops no corner of the true path)."""
    out = np.zeros(len(corners), dtype=np.bool_)
    for k in range(len(corners)):
        x, y, sx, sy, own = corners[k, 0], corners[k, 1], corners[k, 2], corners[k, 3], int(corners[k, 4])
        a = math.atan2(sy, sx) - 0.25 * math.pi  # the quarter [a, a + pi/2]
        steps = max(1, int(math.ceil(0.5 * math.pi * radius / ARC_SPACING)))
        for q in range(steps + 1):
            phi = a + 0.5 * math.pi * q / steps
            # distance is 1-Lipschitz along the arc: a point between samples keeps at most half a step more
            if _clearance_except(occ, x + radius * math.cos(phi), y + radius * math.sin(phi), keep + 1.0,
                                 own) >= keep - 0.5 * ARC_SPACING:
                out[k] = True
                break
    return out


@njit(cache=True, nogil=True)
def _append(out, used, a, b, x0, y0, x1, y1):
    """Row `used` of the growing `out (R, 6)` set to (a, b, x0, y0, x1, y1): (out, used + 1)."""
    if used == len(out):
        out = np.concatenate((out, np.empty((len(out), 6))))
    out[used, 0], out[used, 1], out[used, 2], out[used, 3], out[used, 4], out[used, 5] = a, b, x0, y0, x1, y1
    return out, used + 1


@njit(cache=True, nogil=True)
def _pair_segments(occ, centre_distance, corners, p, q, radius, keep, out, used):
    """The segments tangent to the arcs of corners p and q (two outer, two crossing) at the corners'
    outward quarters that keep `keep`, appended to `out`: (out, used)."""
    px, py, psx, psy = corners[p, 0], corners[p, 1], corners[p, 2], corners[p, 3]
    qx, qy, qsx, qsy = corners[q, 0], corners[q, 1], corners[q, 2], corners[q, 3]
    dx, dy = qx - px, qy - py
    dist = math.sqrt(dx * dx + dy * dy)
    if dist == 0.0:
        return out, used
    ux, uy = dx / dist, dy / dist
    nx, ny = -uy, ux
    for kind in range(4):
        s = 1.0 if kind % 2 == 0 else -1.0
        if kind < 2:  # outer: both tangent points on the same side, the normals alike
            mx, my = s * nx, s * ny
            qmx, qmy = mx, my
        else:  # crossing: normals opposite, m . u = 2 r / dist
            ratio = 2.0 * radius / dist
            if ratio >= 1.0:
                continue
            side = math.sqrt(1.0 - ratio * ratio)
            mx, my = ratio * ux + s * side * nx, ratio * uy + s * side * ny
            qmx, qmy = -mx, -my
        if not (_in_quarter(mx, my, psx, psy) and _in_quarter(qmx, qmy, qsx, qsy)):
            continue
        x0, y0 = px + radius * mx, py + radius * my
        x1, y1 = qx + radius * qmx, qy + radius * qmy
        if segment_keeps(occ, centre_distance, x0, y0, x1, y1, keep):
            out, used = _append(out, used, p + 0.0, q + 0.0, x0, y0, x1, y1)
    return out, used


@njit(cache=True, nogil=True)
def tangent_edges(occ, centre_distance, corners, live, ends, radius, keep, starts, others):
    """The tangent graph's segments at arcs of `radius`, kept where they keep `keep`: rows (a, b, x0, y0,
    x1, y1) with a, b the corner indices of the two ends (-2 the start, -1 the goal; `ends (2, 2)`). Only
    corners with `live[k]` take part. The pairs of corners measured: every pair when `starts` is empty,
    else corner p with others[starts[p]:starts[p + 1]] (candidates, each pair once)."""
    n = len(corners)
    out = np.empty((1024, 6))
    used = 0
    if segment_keeps(occ, centre_distance, ends[0, 0], ends[0, 1], ends[1, 0], ends[1, 1], keep):
        out, used = _append(out, used, -2.0, -1.0, ends[0, 0], ends[0, 1], ends[1, 0], ends[1, 1])
    for e in range(2):  # an end to a corner's arc: its two tangents
        ex, ey = ends[e, 0], ends[e, 1]
        for q in range(n):
            if not live[q]:
                continue
            cx, cy, sx, sy = corners[q, 0], corners[q, 1], corners[q, 2], corners[q, 3]
            d = math.sqrt((ex - cx) ** 2 + (ey - cy) ** 2)
            if d < radius * (1.0 - 1e-12):
                continue
            beta = math.acos(min(1.0, radius / d))
            base = math.atan2(ey - cy, ex - cx)
            for s in (-1.0, 1.0):
                mx, my = math.cos(base + s * beta), math.sin(base + s * beta)
                tx, ty = cx + radius * mx, cy + radius * my
                if _in_quarter(mx, my, sx, sy) and segment_keeps(occ, centre_distance, ex, ey, tx, ty, keep):
                    out, used = _append(out, used, e - 2.0, q + 0.0, ex, ey, tx, ty)
    for p in range(n):
        if not live[p]:
            continue
        if len(starts) == 0:
            for q in range(p + 1, n):
                if live[q]:
                    out, used = _pair_segments(occ, centre_distance, corners, p, q, radius, keep, out, used)
        else:
            for k in range(starts[p], starts[p + 1]):
                if live[others[k]]:
                    out, used = _pair_segments(occ, centre_distance, corners, p, others[k], radius, keep, out, used)
    return out[:used].copy()


def turning_corners(corners: np.ndarray, level: float, turning_radius: float) -> np.ndarray:
    """convex_corners' rows with each corner's circle of radius `turning_radius` (> level) moved into its
    cell along the corner's diagonal until it passes `level` from the corner: the circle holds the corner's
    circle of radius `level`, touching it on the diagonal. Its arc over the corner's outward quarter keeps
    `level` from the corner's own cell too: where it lies inside the quarter it holds the smaller circle;
    beside the cell's edge it is nearest where it crosses the edge's line, at sqrt(rho^2 - a^2) - a >= level
    from it (a = (rho - level) / sqrt 2), with equality only at level 0 and level rho. The cell column
    says no cell (-1): the exact tests measure every square, the corner's own included."""
    moved = corners.copy()
    shift = (turning_radius - level) / SQRT2
    moved[:, 0] -= shift * corners[:, 2]
    moved[:, 1] -= shift * corners[:, 3]
    moved[:, 4] = -1.0
    return moved


@dataclass(frozen=True)
class LimitPath:
    """The shortest path that keeps `level` (upper: a path of lines and arcs that keeps it; relaxed: a
    lower bound on its length, `polyline` then only its route)."""

    level: float
    length: float
    polyline: np.ndarray  # (M, 2): the segments' ends and each arc's points ARC_STEP apart


def shortest_keeping(grid: Grid, start, goal, level: float, relaxed: bool = False,
                     corners: np.ndarray | None = None, candidates: Candidates | None = None,
                     turning_radius: float = 0.0) -> LimitPath | None:
    """The shortest path from `start` to `goal` that keeps `level` (cells) from every obstacle square and
    the map's edge (the module's docstring: `relaxed` gives the lower bound), or None if there is none.
    `corners`: convex_corners(grid.occupancy), when the caller has them. `candidates`: the pairs of corners
    to measure (those joined at a lower level, `Candidates.of`), instead of every pair: the free space
    shrinks as the level grows, so a segment that keeps this level keeps any lower one nearly where it
    is; the path is still one that keeps the level, but it may miss a pair the lower level did not join.
    `turning_radius` above the level (not `relaxed`): the path turns no tighter than it (turning_corners),
    and None means only that this construction found none."""
    occ = np.ascontiguousarray(grid.occupancy, dtype=np.bool_)
    distance = grid.centre_distance
    if corners is None:
        corners = convex_corners(occ)
    level = float(level)
    if relaxed:
        radius, keep, arc_keep = level, level - TOLERANCE, level - TOLERANCE
    elif turning_radius > level + TOLERANCE:
        corners = turning_corners(corners, level + TOLERANCE, turning_radius)
        radius, keep, arc_keep = float(turning_radius), level, level
    else:
        radius, keep, arc_keep = level + TOLERANCE, level, level
    ends = np.array([start, goal], dtype=np.float64)
    for x, y in ends:
        if point_clearance(occ, distance, float(x), float(y), keep + 1.0) < keep:
            return None
    live = live_corners(occ, distance, corners, radius, keep)
    if candidates is None and live.sum() > MAX_CORNERS:
        raise LimitTooLarge(int(live.sum()))
    starts, others = (candidates.starts, candidates.others) if candidates is not None else (_NONE, _NONE)
    edges = tangent_edges(occ, distance, np.ascontiguousarray(corners), live, ends, radius, keep, starts, others)
    return _route(occ, corners, edges, radius, arc_keep, level, ends)


_NONE = np.zeros(0, dtype=np.int64)


@dataclass(frozen=True)
class Candidates:
    """Pairs of corners, each once, as compressed rows: corner p with others[starts[p]:starts[p + 1]]."""

    starts: np.ndarray  # (N + 1,) int64
    others: np.ndarray  # (P,) int64

    @classmethod
    def of(cls, edges: np.ndarray, corners: int) -> Candidates:
        """The pairs of corners that the segments `edges` (tangent_edges' rows) join."""
        pairs = edges[:, :2].astype(np.int64)
        pairs = np.unique(np.sort(pairs[(pairs >= 0).all(axis=1)], axis=1), axis=0)
        starts = np.searchsorted(pairs[:, 0], np.arange(corners + 1)) if len(pairs) else np.zeros(corners + 1, np.int64)
        return cls(starts.astype(np.int64), np.ascontiguousarray(pairs[:, 1]) if len(pairs) else _NONE)


class LimitTooLarge(Exception):
    """More live corners than MAX_CORNERS: the exact construction would take too long."""

    def __init__(self, corners: int):
        super().__init__(f"{corners} corners keep the level (at most {MAX_CORNERS} are measured)")
        self.corners = corners


@njit(cache=True, nogil=True)
def _arc_edges(occ, corners, vertex_corner, phi, order, radius, arc_keep):
    """The arcs between consecutive tangent points of each corner: rows (u, v, length) for vertices u, v
    (`order`: the corners' vertices sorted by corner, then by angle `phi` within the corner's quarter),
    kept where the arc keeps `arc_keep`; coinciding points are joined at length 0."""
    out = np.empty((len(order), 3))
    used = 0
    for k in range(len(order) - 1):
        u, v = order[k], order[k + 1]
        c = vertex_corner[u]
        if c < 0 or vertex_corner[v] != c:
            continue
        if phi[v] - phi[u] > 0.0 and not _arc_keeps(occ, corners[c, 0], corners[c, 1], radius, phi[u], phi[v],
                                                     int(corners[c, 4]), arc_keep):
            continue
        out[used, 0], out[used, 1], out[used, 2] = u, v, radius * (phi[v] - phi[u])
        used += 1
    return out[:used]


def _route(occ, corners, edges, radius, arc_keep, level, ends) -> LimitPath | None:
    """Dijkstra's shortest path on the tangent graph of `edges` (tangent_edges' rows), with each corner's
    arcs between its consecutive tangent points that keep `arc_keep`. The graph is directed, on (tangent
    point, sense of going round its circle): a segment leaves a circle in the sense it was gone round and
    enters the next in the sense it meets it, and an arc is gone along in its sense. A taut path needs
    none of it, but the turning graph's circles are not the free space's boundary, and there an undirected
    path could run up a segment and back along an arc: a cusp."""
    # vertices: 0 the start, 1 the goal, then the two ends of segment e (2 + 2e, 3 + 2e); the graph's nodes
    # 2v (v gone round clockwise) and 2v + 1 (counterclockwise; the start and the goal: that node alone)
    m = len(edges)
    count = 2 + 2 * m
    vertex_corner = np.concatenate([[-2, -1], edges[:, :2].ravel()]).astype(np.int64)
    points = np.vstack([ends, edges[:, 2:].reshape(-1, 2)])
    centre = corners[np.maximum(vertex_corner, 0), :2] if len(corners) else points
    quarter = (np.arctan2(corners[:, 3], corners[:, 2]) - 0.25 * np.pi) if len(corners) else np.zeros(0)
    start_angle = quarter[np.maximum(vertex_corner, 0)] if len(corners) else np.zeros(count)
    # the angle of each tangent point about its corner, within [a - pi, a + pi) of its quarter's start a
    raw = np.arctan2(points[:, 1] - centre[:, 1], points[:, 0] - centre[:, 0])
    phi = np.mod(raw - start_angle + np.pi, 2 * np.pi) - np.pi + start_angle
    order = np.lexsort((phi, vertex_corner))
    arcs = _arc_edges(occ, corners, vertex_corner, phi, order, radius, arc_keep)
    first, second = 2 + 2 * np.arange(m), 3 + 2 * np.arange(m)
    direction = points[second] - points[first]
    lengths = np.hypot(direction[:, 0], direction[:, 1])

    def sense(v: np.ndarray) -> np.ndarray:  # 1 where going along `direction` at v goes round v's circle ccw
        offset = points[v] - centre[v]
        ccw = offset[:, 0] * direction[:, 1] - offset[:, 1] * direction[:, 0] > 0.0
        return np.where(vertex_corner[v] >= 0, ccw.astype(np.int64), 1)

    def flipped(v: np.ndarray, s: np.ndarray) -> np.ndarray:  # the other sense, at a corner
        return np.where(vertex_corner[v] >= 0, 1 - s, 1)

    s_first, s_second = sense(first), sense(second)
    u, v = arcs[:, 0].astype(np.int64), arcs[:, 1].astype(np.int64)  # phi[u] <= phi[v]
    # an end of a segment at the start or the goal is that vertex itself: joined to it at length 0 (from the
    # start, into the goal)
    at_start = np.flatnonzero(vertex_corner == -2)[1:]
    at_goal = np.flatnonzero(vertex_corner == -1)[1:]
    rows = np.concatenate([2 * first + s_first, 2 * second + flipped(second, s_second), 2 * u + 1, 2 * v,
                           np.full(len(at_start), 1), 2 * at_goal + 1])
    cols = np.concatenate([2 * second + s_second, 2 * first + flipped(first, s_first), 2 * v + 1, 2 * u,
                           2 * at_start + 1, np.full(len(at_goal), 3)])
    weights = np.concatenate([lengths, lengths, arcs[:, 2], arcs[:, 2], np.zeros(len(at_start) + len(at_goal))])
    # csgraph takes an explicit zero for no edge: a tiny weight stands in for length 0
    graph = coo_matrix((np.maximum(weights, 1e-300), (rows.astype(np.int64), cols.astype(np.int64))),
                       shape=(2 * count, 2 * count)).tocsr()
    dist, pred = dijkstra(graph, directed=True, indices=1, return_predecessors=True)
    if not np.isfinite(dist[3]):
        return None
    nodes = [3]
    while nodes[-1] != 1:
        nodes.append(int(pred[nodes[-1]]))
    route = [n // 2 for n in reversed(nodes)]
    polyline = [points[0]]
    for a, b in zip(route[:-1], route[1:]):
        c = vertex_corner[a]
        if c >= 0 and vertex_corner[b] == c and phi[a] != phi[b]:  # along the corner's arc
            steps = max(1, int(math.ceil(abs(phi[b] - phi[a]) / ARC_STEP)))
            t = phi[a] + (phi[b] - phi[a]) * np.arange(1, steps) / steps
            polyline.extend(corners[c, :2] + radius * np.column_stack([np.cos(t), np.sin(t)]))
        polyline.append(points[b])
    polyline = np.array(polyline)
    distinct = np.concatenate([[True], np.any(np.abs(np.diff(polyline, axis=0)) > 1e-12, axis=1)])
    return LimitPath(level, float(dist[3]), polyline[distinct])


def end_clearance(grid: Grid, start, goal) -> float:
    """The most any path can keep: the smaller of the start's and the goal's exact clearance."""
    occ = np.ascontiguousarray(grid.occupancy, dtype=np.bool_)
    reach = float(grid.width + grid.height)
    return min(float(point_clearance(occ, grid.centre_distance, float(x), float(y), reach)) for x, y in (start, goal))


def widest_level(grid: Grid, start, goal, corners: np.ndarray | None = None, steps: int = 8,
                 floor: float = 0.0, candidates: Candidates | None = None) -> tuple[float, float]:
    """(lo, hi): a level some path keeps (lo, its path found by `shortest_keeping`) and one no path keeps
    more than (hi, from the relaxed graph), bracketing the largest clearance a path from `start` to
    `goal` can keep. No path keeps more than its ends do; below that, bisection, `steps` halvings of the
    bracket. `floor`: a level known to be kept (the vehicle's radius); `candidates`: as shortest_keeping's
    (the upper graph's then, the relaxed graph measures every pair)."""
    if corners is None:
        corners = convex_corners(grid.occupancy)
    top = end_clearance(grid, start, goal)
    lo, hi = floor, top
    # just under the ends' clearance, so that the upper graph's arcs (TOLERANCE wider) pass where a gap
    # leaves exactly that much (a one-cell gap for an end at a cell's centre beside an obstacle)
    below = max(top * (1.0 - TOP_SLACK) - 10.0 * TOLERANCE, floor)
    if shortest_keeping(grid, start, goal, below, corners=corners, candidates=candidates) is not None:
        return below, top
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        if shortest_keeping(grid, start, goal, mid, corners=corners, candidates=candidates) is not None:
            lo = mid
        elif shortest_keeping(grid, start, goal, mid, relaxed=True, corners=corners) is None:
            hi = mid
        else:  # within the two graphs' tolerance of the widest: as tight as they can tell
            return mid, mid + 2.0 * TOLERANCE
    return lo, hi


LIMIT_LEVELS = 8  # the limit seeding source's clearance levels (seeds), from just above R to the widest
CANDIDATE_LEVEL = 1e-3  # cells above R: where limit_plans measures every pair of corners
# cells above R: the shortest path's level among limit_plans' (under a turning bound the turning graph's, up
# to 0.7% longer than the Euclidean one; the fronts' shortest stayed 0.5-0.8% above it where the lowest level
# was 0.16 cell up, on 96 x 96 and 128 x 128 maps). Not at R: a fit cuts its corners by up to 0.03 cell
SHORT_LEVEL = 0.05
TURNING_STEPS = 5  # halvings of the bracket on the widest level of a turning path (limit_plans)
DETOUR = 0.01  # a turning path at most this much longer than the widest level's plain path takes its route


def joined_pairs(grid: Grid, start, goal, level: float, corners: np.ndarray) -> Candidates:
    """The pairs of corners that a segment keeping `level` joins in the upper graph (Candidates.of)."""
    occ = np.ascontiguousarray(grid.occupancy, dtype=np.bool_)
    radius = level + TOLERANCE
    live = live_corners(occ, grid.centre_distance, corners, radius, level)
    if live.sum() > MAX_CORNERS:
        raise LimitTooLarge(int(live.sum()))
    ends = np.array([start, goal], dtype=np.float64)
    edges = tangent_edges(occ, grid.centre_distance, np.ascontiguousarray(corners), live, ends, radius, level,
                          _NONE, _NONE)
    return Candidates.of(edges, len(corners))


@dataclass(frozen=True)
class LimitPlans:
    """The limit seeding source: the shortest path that keeps each of `levels`, exactly (shortest_keeping's
    upper paths: lines and arcs that keep the level), sorted by level. Empty, with `why`, when the exact
    construction was too large or no level above the vehicle's radius is kept."""

    levels: np.ndarray  # (K,) clearance kept, cells
    lengths: np.ndarray  # (K,)
    polylines: tuple[np.ndarray, ...]
    widest: tuple[float, float]  # a level some path keeps, and one no path keeps more than
    corners: int  # convex corners of the obstacle cells
    seconds: float
    why: str = ""  # why there are no plans
    turning_radius: float = 0.0  # the turning graph's circles (0: none)
    turned: int = 0  # how many of the paths turn no tighter than turning_radius (the others: plain limit's)
    plain_widest: np.ndarray | None = None  # the plain limit's path at the widest level (its route)
    plain_length: float = 0.0  # its length: the plain limit's longest (a turning path may go further round)

    def as_dict(self) -> dict:
        """The source's summary for front.json's run.seeding."""
        out = {"levels": [round(float(v), 6) for v in self.levels],
               "lengths": [round(float(v), 4) for v in self.lengths],
               "widest": [round(float(v), 6) for v in self.widest], "corners": self.corners,
               "seconds": round(self.seconds, 4)}
        if self.turning_radius:
            out.update(turning_radius=round(self.turning_radius, 6), turned=self.turned)
        return {**out, "why": self.why} if self.why else out


def _widest_turning(level_path, lo: float, hi: float, longest: float) -> tuple | None:
    """(level, path): the widest level between `lo` and `hi` at which `level_path` gives a turning path at
    most `longest` long, to TURNING_STEPS halvings; None if none is."""
    best = None
    for _ in range(TURNING_STEPS):
        mid = 0.5 * (lo + hi)
        path, turns, _ = level_path(mid, False)
        if turns and path.length <= longest:
            lo, best = mid, (mid, path)
        else:
            hi = mid
    return best


def _turning_tops(level_path, levels, paths, turned, plain_top: float) -> tuple:
    """limit_plans' levels, paths and turning flags with up to two more levels below the top one (the
    widest, whose plain path is `plain_top` long): the widest level a turning path keeps on about the plain
    route (at most DETOUR longer than the top's plain path, which no plain path below is) when the top's
    path is not one, and the widest a turning path keeps by any route when the top's is plain. The longer
    way round can end beyond the reference point (the plain limit's) and still pay: on a 32 x 32 random map
    its seed at 0.498 cell (49.7 cells long, the reference 38.5) became a front path keeping 0.499 at 38.0
    (the front's HV +3.6%). The two bisections run at once, one a thread."""
    top = len(levels) - 1

    def short(k: int) -> bool:
        return turned[k] and paths[k].length <= plain_top * (1.0 + DETOUR)

    searches = []
    below = next((k for k in range(top - 1, -1, -1) if short(k)), None)
    if not short(top) and below is not None:
        searches.append((float(levels[below]), plain_top * (1.0 + DETOUR)))
    below = next((k for k in range(top - 1, -1, -1) if turned[k]), None)
    if not turned[top] and below is not None:
        searches.append((float(levels[below]), math.inf))
    found: list = [None] * len(searches)

    def run(first: int, last: int) -> None:
        for j in range(first, last):
            found[j] = _widest_turning(level_path, searches[j][0], float(levels[top]), searches[j][1])

    over_rows(len(searches), run, min_rows=1)
    levels, paths, turned = list(levels), list(paths), list(turned)
    for item in found:
        if item is not None and item[0] not in levels:
            levels.append(item[0])
            paths.append(item[1])
            turned.append(True)
    order = np.argsort(levels, kind="stable")
    return np.array(levels)[order], [paths[k] for k in order], [turned[k] for k in order]


def limit_plans(grid: Grid, start, goal, radius: float = 0.0, count: int = LIMIT_LEVELS,
                turning_radius: float = 0.0) -> LimitPlans:
    """The shortest paths that keep `count` clearance levels evenly spread above `radius` up to the widest
    any path keeps (widest_level), the last one that widest, one more at half the first level's height
    above the radius, and one SHORT_LEVEL above it where that is lower (the shortest path's). With a
    `turning_radius`, each level's path turns no tighter than it where the turning graph finds one, else it
    is the plain limit's (whose fit the epigraph NLP loosens). Then up to two more levels near the widest,
    found by bisection (_turning_tops)."""
    t0 = time.perf_counter()
    corners = convex_corners(grid.occupancy)
    empty = np.zeros(0)
    try:
        # every pair of corners measured once, just above the radius; the levels above measure the pairs
        # joined there (shortest_keeping's candidates): on a 64 x 64 random map 1,700 corners make 1.5
        # million pairs, of which some 5,000 are joined
        candidates = joined_pairs(grid, start, goal, radius + CANDIDATE_LEVEL, corners)
        lo, hi = widest_level(grid, start, goal, corners, floor=radius, candidates=candidates)
        # evenly spread above the radius, one at half the first step, and one SHORT_LEVEL above the radius
        # where that is lower still: the front's short end
        levels = radius + (lo - radius) * np.append(0.5 / count, np.arange(1, count + 1) / count) if lo > radius \
            else empty
        if len(levels) and levels[0] > radius + 2.0 * SHORT_LEVEL:
            levels = np.append(radius + SHORT_LEVEL, levels)
        paths: list[LimitPath | None] = [None] * len(levels)
        turned = [False] * len(levels)
        widest: list[LimitPath | None] = [None]  # the plain limit's path at the widest level (its thread sets it)

        def level_path(level: float, plain_too: bool) -> tuple:
            """(the level's path, whether it turns no tighter than turning_radius (the turning graph's, or
            the plain one at a level of at least that: its arcs' radius), the plain limit's path if computed:
            when there is no turning path, or `plain_too`)"""
            path = shortest_keeping(grid, start, goal, level, corners=corners, candidates=candidates,
                                    turning_radius=turning_radius) if turning_radius > level else None
            plain = shortest_keeping(grid, start, goal, level, corners=corners, candidates=candidates) \
                if path is None or plain_too else None
            if path is not None:
                return path, True, plain
            return plain, 0.0 < turning_radius <= level, plain

        def some(first: int, last: int) -> None:  # the levels are independent: one a thread (nogil kernels)
            for k in range(first, last):
                top = k == len(levels) - 1
                paths[k], turned[k], plain = level_path(float(levels[k]), top)
                if top:
                    widest[0] = plain

        over_rows(len(levels), some, min_rows=1)
        if turning_radius > 0.0 and widest[0] is not None:
            levels, paths, turned = _turning_tops(level_path, levels, paths, turned, widest[0].length)
    except LimitTooLarge as error:
        return LimitPlans(empty, empty, (), (radius, radius), len(corners), time.perf_counter() - t0,
                          f"not computed: {error}; the lattice and OMPL seeds alone")
    kept = [k for k, p in enumerate(paths) if p is not None]
    why = "" if kept else f"no path keeps more than the vehicle's radius ({radius:.4g} cells)"
    plain = widest[0]
    return LimitPlans(levels[kept], np.array([paths[k].length for k in kept]),
                      tuple(paths[k].polyline for k in kept), (lo, hi), len(corners), time.perf_counter() - t0, why,
                      turning_radius, sum(turned[k] for k in kept), plain.polyline if plain else None,
                      plain.length if plain else 0.0)
