"""Exact distances to a grid's obstacles: from points, segments and polylines to the obstacle cells (each a
closed unit square) and to the map's boundary. This is the vehicle-radius rule of CONTRACT section 1: a
disc of radius R fits wherever the clearance is at least R.

Every function takes `centre_distance (H, W)` (Grid.centre_distance: from each cell's centre to the nearest
obstacle cell's centre), which bounds the clearance of a whole cell from below: a point of cell c and a
point of obstacle square b lie within sqrt(2)/2 of their centres, so they are at least that distance minus
sqrt(2) apart. Cells far from every obstacle are passed over on that bound alone, so a query costs a scan
of the obstacle cells within its reach only near obstacles.

`reach` caps a query: the functions return min(clearance, reach), which is all a test against a radius
needs; `polyline_clearance` finds its own cap, so it is exact.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

SQRT2 = math.sqrt(2.0)


@njit(cache=True, nogil=True, inline="always")
def _point_square(x, y, i, j):
    """Distance from (x, y) to the closed square [i, i + 1] x [j, j + 1]."""
    dx = max(i - x, 0.0, x - (i + 1.0))
    dy = max(j - y, 0.0, y - (j + 1.0))
    return math.sqrt(dx * dx + dy * dy)


@njit(cache=True, nogil=True, inline="always")
def _point_segment(px, py, x0, y0, x1, y1):
    """Distance from (px, py) to the segment (x0, y0)-(x1, y1)."""
    dx, dy = x1 - x0, y1 - y0
    squared = dx * dx + dy * dy
    t = 0.0 if squared == 0.0 else min(max(((px - x0) * dx + (py - y0) * dy) / squared, 0.0), 1.0)
    ex, ey = x0 + t * dx - px, y0 + t * dy - py
    return math.sqrt(ex * ex + ey * ey)


@njit(cache=True, nogil=True)
def _segment_meets_square(x0, y0, x1, y1, i, j):
    """Whether the segment meets the closed square [i, i + 1] x [j, j + 1] (Liang-Barsky clipping)."""
    t0, t1 = 0.0, 1.0
    dx, dy = x1 - x0, y1 - y0
    for p, q in ((-dx, x0 - i), (dx, i + 1.0 - x0), (-dy, y0 - j), (dy, j + 1.0 - y0)):  # all floats
        if p == 0.0:
            if q < 0.0:
                return False
        else:
            r = q / p
            if p < 0.0:
                t0 = max(t0, r)
            else:
                t1 = min(t1, r)
            if t0 > t1:
                return False
    return True


@njit(cache=True, nogil=True)
def _segment_square(x0, y0, x1, y1, i, j):
    """Distance from the segment to the closed square: 0 where they meet; else the closest pair has a
    vertex of one of them (both are convex), so it is the least of the segment's ends to the square and
    the square's corners to the segment."""
    if _segment_meets_square(x0, y0, x1, y1, i, j):
        return 0.0
    d = min(_point_square(x0, y0, i, j), _point_square(x1, y1, i, j))
    for ci in (float(i), i + 1.0):
        for cj in (float(j), j + 1.0):
            d = min(d, _point_segment(ci, cj, x0, y0, x1, y1))
    return d


@njit(cache=True, nogil=True, inline="always")
def _to_boundary(x, y, w, h):
    """Distance from (x, y) to the map's boundary, negative outside the map."""
    return min(x, w - x, y, h - y)


@njit(cache=True, nogil=True)
def point_clearance(occ, centre_distance, x, y, reach):
    """min(reach, distance from (x, y) to the nearest obstacle square, distance to the map's boundary); the
    last is negative off the map, and so is what is returned there."""
    h, w = occ.shape
    d = min(reach, _to_boundary(x, y, w, h))
    if d <= 0.0:
        return d
    i, j = min(int(x), w - 1), min(int(y), h - 1)
    if centre_distance[j, i] - SQRT2 >= d:
        return d
    squared = d * d  # squared distances in the scan: one square root at the end
    for cj in range(max(int(math.floor(y - d)), 0), min(int(math.floor(y + d)), h - 1) + 1):
        dy = max(cj - y, 0.0, y - (cj + 1.0))
        if dy * dy >= squared:
            continue
        for ci in range(max(int(math.floor(x - d)), 0), min(int(math.floor(x + d)), w - 1) + 1):
            if occ[cj, ci]:
                dx = max(ci - x, 0.0, x - (ci + 1.0))
                squared = min(squared, dx * dx + dy * dy)
    return min(d, math.sqrt(squared))


@njit(cache=True, nogil=True)
def segment_clearance(occ, centre_distance, x0, y0, x1, y1, reach):
    """min(reach, distance from the segment to the nearest obstacle square, distance to the boundary).
    The distance to the boundary is least at an end (it is linear along the segment)."""
    h, w = occ.shape
    d = min(reach, _to_boundary(x0, y0, w, h), _to_boundary(x1, y1, w, h))
    if d <= 0.0:
        return d
    half = 0.5 * math.sqrt((x1 - x0) ** 2 + (y1 - y0) ** 2)  # every point is this near an end
    i0, j0 = min(int(x0), w - 1), min(int(y0), h - 1)
    i1, j1 = min(int(x1), w - 1), min(int(y1), h - 1)
    if min(centre_distance[j0, i0], centre_distance[j1, i1]) - SQRT2 - half >= d:
        return d
    for cj in range(max(int(math.floor(min(y0, y1) - d)), 0), min(int(math.floor(max(y0, y1) + d)), h - 1) + 1):
        for ci in range(max(int(math.floor(min(x0, x1) - d)), 0), min(int(math.floor(max(x0, x1) + d)), w - 1) + 1):
            if occ[cj, ci] and _point_square(0.5 * (x0 + x1), 0.5 * (y0 + y1), ci, cj) < d + half:
                d = min(d, _segment_square(x0, y0, x1, y1, ci, cj))
                if d <= 0.0:
                    return 0.0
    return d


@njit(cache=True, nogil=True)
def polyline_clearance(occ, centre_distance, path):
    """The exact clearance of the polyline `path (M, 2)`: its smallest distance to an obstacle square or to
    the map's boundary (negative if it leaves the map). A vertex's distance to the nearest obstacle
    centre plus sqrt(2)/2 bounds it from above, so the segments are scanned with that reach."""
    reach = np.inf
    for k in range(len(path)):
        reach = min(reach, _upper_bound(occ, centre_distance, path[k, 0], path[k, 1]))
    if reach <= 0.0:  # a vertex on the boundary or off the map
        return reach
    d = reach + 1e-9
    if len(path) == 1:
        return point_clearance(occ, centre_distance, path[0, 0], path[0, 1], d)
    for k in range(len(path) - 1):
        d = min(d, segment_clearance(occ, centre_distance, path[k, 0], path[k, 1], path[k + 1, 0], path[k + 1, 1],
                                     d))
        if d <= 0.0:
            return d
    return d


@njit(cache=True)
def near_obstacles(occ, radius, fine):
    """For each sub-cell (a square 1 / fine cell wide, row-major over (H * fine, W * fine)), the obstacle
    cells nearer to it than `radius` (exact square-to-square distances), as compressed rows: (starts
    (N + 1,), flat obstacle cell indices). A point's clearance up to the radius is decided by those alone;
    a sub-cell with none, and the map's edge farther than the radius, keeps the radius everywhere.

    Two shortcuts that list what decides the same depths: a sub-cell of an obstacle cell lists that cell
    alone (a point in it is at distance 0, whatever else is near), and a cell with no obstacle in its
    window (a summed-area count) is not scanned. Most of a map is one or the other."""
    return near_obstacles_in(occ, radius, fine, 0, occ.shape[0], 0, occ.shape[1])


@njit(cache=True)
def near_obstacles_in(occ, radius, fine, row0, row1, col0, col1):
    """`near_obstacles` of the sub-cells of the cells in rows [row0, row1) and columns [col0, col1) alone,
    row-major over that window's sub-cells: a changed map's lists recomputed around the change
    (field_update.changed_grid)."""
    h, w = occ.shape
    reach = int(math.ceil(radius)) + 1
    side = 1.0 / fine
    squared = radius * radius
    count = np.zeros((h + 1, w + 1), np.int64)  # count[j, i]: obstacle cells in rows < j, columns < i
    for j in range(h):
        for i in range(w):
            count[j + 1, i + 1] = count[j, i + 1] + count[j + 1, i] - count[j, i] + occ[j, i]
    width = (col1 - col0) * fine
    starts = np.zeros((row1 - row0) * fine * width + 1, np.int64)
    cells = np.empty(1024, np.int64)
    used = 0
    for b in range(row0 * fine, row1 * fine):
        y0 = b * side
        j = b // fine
        j0, j1 = max(j - reach, 0), min(j + reach, h - 1) + 1
        for a in range(col0 * fine, col1 * fine):
            x0 = a * side
            i = a // fine
            i0, i1 = max(i - reach, 0), min(i + reach, w - 1) + 1
            if used + (j1 - j0) * (i1 - i0) > len(cells):
                cells = np.concatenate((cells, np.empty(len(cells) + (j1 - j0) * (i1 - i0), np.int64)))
            if occ[j, i]:
                cells[used] = j * w + i
                used += 1
            elif count[j1, i1] - count[j0, i1] - count[j1, i0] + count[j0, i0] > 0:
                for cj in range(j0, j1):
                    dy = max(cj - (y0 + side), y0 - (cj + 1.0), 0.0)
                    for ci in range(i0, i1):
                        if occ[cj, ci]:
                            dx = max(ci - (x0 + side), x0 - (ci + 1.0), 0.0)
                            if dx * dx + dy * dy < squared:
                                cells[used] = cj * w + ci
                                used += 1
            starts[(b - row0 * fine) * width + (a - col0 * fine) + 1] = used
    return starts, cells[:used].copy()


@njit(cache=True, nogil=True, inline="always")
def _depth(occ, near_starts, near_cells, fine, x, y, radius):
    """How far (x, y) is within `radius` of an obstacle square or the map's edge (0 where it keeps the
    radius), from the obstacle cells `near_obstacles` lists for its sub-cell."""
    h, w = occ.shape
    edge = min(x, w - x, y, h - y)
    if edge <= 0.0:
        return radius - edge
    sub = min(int(y * fine), h * fine - 1) * w * fine + min(int(x * fine), w * fine - 1)
    squared = radius * radius
    for k in range(near_starts[sub], near_starts[sub + 1]):
        ci, cj = near_cells[k] % w, near_cells[k] // w
        dx = max(ci - x, 0.0, x - (ci + 1.0))
        dy = max(cj - y, 0.0, y - (cj + 1.0))
        squared = min(squared, dx * dx + dy * dy)
    return max(0.0, radius - min(edge, math.sqrt(squared)))


@njit(cache=True, nogil=True)
def intrusion_of_points(occ, near_starts, near_cells, fine, points, radius):
    """Sum over the polyline `points (M, 2)` of its length times how far it comes within `radius` of an
    obstacle or the boundary (trapezoid rule on max(0, radius - clearance) at the points): zero when every
    point keeps the radius, and growing with the depth and the length of the intrusion, so that a search
    can climb out of it. `near_starts`, `near_cells`: near_obstacles(occ, radius, fine)."""
    total = 0.0
    previous = _depth(occ, near_starts, near_cells, fine, points[0, 0], points[0, 1], radius)
    for k in range(1, len(points)):
        here = _depth(occ, near_starts, near_cells, fine, points[k, 0], points[k, 1], radius)
        if previous > 0.0 or here > 0.0:
            step = math.sqrt((points[k, 0] - points[k - 1, 0]) ** 2 + (points[k, 1] - points[k - 1, 1]) ** 2)
            total += 0.5 * (previous + here) * step
        previous = here
    return total


@njit(cache=True, nogil=True, inline="always")
def span_steps(coef, spacing):
    """Equal parameter steps that keep the points of the cubic span `coef (4, 2)` (power basis) at most
    `spacing` apart. C'(t) = a1 + 2 a2 t + 3 a3 t^2 is a quadratic with Bernstein control points a1,
    a1 + a2 and a1 + 2 a2 + 3 a3: by the convex hull property its length is at most theirs."""
    bound = max(math.hypot(coef[1, 0], coef[1, 1]), math.hypot(coef[1, 0] + coef[2, 0], coef[1, 1] + coef[2, 1]),
                math.hypot(coef[1, 0] + 2.0 * coef[2, 0] + 3.0 * coef[3, 0],
                           coef[1, 1] + 2.0 * coef[2, 1] + 3.0 * coef[3, 1]))
    return max(1, int(math.ceil(bound / spacing)))


@njit(cache=True, nogil=True)
def curve_points(coefs, spacing):
    """(M, 2) points of the piecewise cubic `coefs (S, 4, 2)` (power basis in each span's parameter,
    Representation.coefficients), at most `spacing` apart: each span in `span_steps` equal parameter steps,
    as the objectives' walk samples it."""
    counts = np.empty(coefs.shape[0], np.int64)
    for s in range(coefs.shape[0]):
        counts[s] = span_steps(coefs[s], spacing)
    points = np.empty((counts.sum() + 1, 2))
    k = 0
    for s in range(coefs.shape[0]):
        c = coefs[s]
        for q in range(0 if s == 0 else 1, counts[s] + 1):
            t = q / counts[s]
            points[k, 0] = c[0, 0] + t * (c[1, 0] + t * (c[2, 0] + t * c[3, 0]))
            points[k, 1] = c[0, 1] + t * (c[1, 1] + t * (c[2, 1] + t * c[3, 1]))
            k += 1
    return points[:k]


@njit(cache=True, nogil=True)
def intrusion_of_curves(occ, near_starts, near_cells, fine, coefs, spacing, radius, out):
    """`intrusion_of_points` of the piecewise cubics `coefs (B, S, 4, 2)` at the points `curve_points`
    gives, into `out (B,)`; the points are made on the way (the search calls this for every individual)."""
    for b in range(coefs.shape[0]):
        total = 0.0
        previous, px, py = -1.0, 0.0, 0.0
        for s in range(coefs.shape[1]):
            c = coefs[b, s]
            n = span_steps(c, spacing)
            for q in range(0 if s == 0 else 1, n + 1):
                t = q / n
                x = c[0, 0] + t * (c[1, 0] + t * (c[2, 0] + t * c[3, 0]))
                y = c[0, 1] + t * (c[1, 1] + t * (c[2, 1] + t * c[3, 1]))
                here = _depth(occ, near_starts, near_cells, fine, x, y, radius)
                if previous > 0.0 or (here > 0.0 and previous >= 0.0):
                    total += 0.5 * (previous + here) * math.sqrt((x - px) ** 2 + (y - py) ** 2)
                previous, px, py = here, x, y
        out[b] = total


@njit(cache=True, nogil=True)
def _lower_bound(occ, centre_distance, x, y):
    """A lower bound on point_clearance at (x, y), from its cell's centre distance (it is the exact
    distance to the boundary, negative, off the map)."""
    h, w = occ.shape
    edge = _to_boundary(x, y, w, h)
    if edge <= 0.0:
        return edge
    return min(edge, centre_distance[min(int(y), h - 1), min(int(x), w - 1)] - SQRT2)


@njit(cache=True, nogil=True)
def _upper_bound(occ, centre_distance, x, y):
    """An upper bound on point_clearance at (x, y): the nearest obstacle centre is within its cell's centre
    distance plus sqrt(2)/2 of the point."""
    h, w = occ.shape
    edge = _to_boundary(x, y, w, h)
    if edge <= 0.0:
        return edge
    return min(edge, centre_distance[min(int(y), h - 1), min(int(x), w - 1)] + 0.5 * SQRT2)


@njit(cache=True, nogil=True)
def min_clearance_of_points(occ, centre_distance, points):
    """The smallest exact point clearance over `points (M, 2)` (the `clearance` safety measure of a path
    sampled at those points). Branch and bound on the cells' centre distances: a point whose lower bound
    is not below the smallest found so far is passed over, so most points cost one look-up."""
    best = np.inf
    for k in range(len(points)):
        x, y = points[k, 0], points[k, 1]
        if _lower_bound(occ, centre_distance, x, y) < best:
            reach = min(best, _upper_bound(occ, centre_distance, x, y))
            best = min(best, point_clearance(occ, centre_distance, x, y, reach + 1e-9) if reach > 0.0 else reach)
    return best


@njit(cache=True, nogil=True)
def min_clearance_of_curves(occ, centre_distance, coefs, spacing, out):
    """`min_clearance_of_points` of the piecewise cubics `coefs (B, S, 4, 2)` sampled by `curve_points`,
    into `out (B,)`."""
    for b in range(coefs.shape[0]):
        out[b] = min_clearance_of_points(occ, centre_distance, curve_points(coefs[b], spacing))


@njit(cache=True, nogil=True)
def clearance_of_points(occ, centre_distance, points):
    """(M,) the exact clearance of each of `points (M, 2)` (point_clearance, each scanned only as far as its
    cell's bound: the nearest obstacle centre lies within its centre distance plus half a diagonal)."""
    out = np.empty(len(points))
    for k in range(len(points)):
        x, y = points[k, 0], points[k, 1]
        reach = _upper_bound(occ, centre_distance, x, y)
        out[k] = point_clearance(occ, centre_distance, x, y, reach + 1e-9) if reach > 0.0 else reach
    return out


@njit(cache=True, nogil=True)
def nearest_squares(occ, points, reach, slots):
    """For each of `points (M, 2)`, the `slots` obstacle squares nearest to it within `reach`, by exact
    distance: (distance (M, slots), nearest point of each square (M, slots, 2)), nearest first; a slot
    with no square within reach holds an infinite distance."""
    h, w = occ.shape
    distance = np.full((len(points), slots), np.inf)
    nearest = np.zeros((len(points), slots, 2))
    for k in range(len(points)):
        x, y = points[k, 0], points[k, 1]
        for cj in range(max(int(math.floor(y - reach)), 0), min(int(math.floor(y + reach)), h - 1) + 1):
            qy = min(max(y, float(cj)), cj + 1.0)
            for ci in range(max(int(math.floor(x - reach)), 0), min(int(math.floor(x + reach)), w - 1) + 1):
                if not occ[cj, ci]:
                    continue
                qx = min(max(x, float(ci)), ci + 1.0)
                d = math.sqrt((qx - x) ** 2 + (qy - y) ** 2)
                if d > reach or d >= distance[k, slots - 1]:
                    continue
                s = slots - 1  # insert in order
                while s > 0 and distance[k, s - 1] > d:
                    distance[k, s] = distance[k, s - 1]
                    nearest[k, s, 0], nearest[k, s, 1] = nearest[k, s - 1, 0], nearest[k, s - 1, 1]
                    s -= 1
                distance[k, s] = d
                nearest[k, s, 0], nearest[k, s, 1] = qx, qy
    return distance, nearest
