"""Whether a pose can be left at all under a turning bound: a proof that it cannot, or no verdict.

A path that leaves point p along heading yaw with curvature at most 1/r, parametrised by arc length s, has
a heading within s/r of yaw. In p's frame (x along yaw, y to its left), for s <= pi r / 2:
    dx/ds = cos(heading) >= cos(s/r),       so x(s) >= r sin(s/r);
    |dy/ds| = |sin(heading)| <= sin(s/r),   so |y(s)| <= r (1 - cos(s/r)).
So until the path first reaches x = r (by s = pi r / 2 at the latest), every point of it has
s <= r asin(x / r), hence |y| <= r - sqrt(r^2 - x^2): it stays in the "horn" between the two turning
circles, {0 <= x <= r, |y| <= r - sqrt(r^2 - x^2)}, and it leaves the horn only across its far side
{x = r, |y| <= r}, unless it ends inside it. If no way through the horn's free part joins p to that side
(or to the path's other end), every path leaving p along yaw meets an obstacle, the map's edge or the
vehicle's radius of them: the pose cannot meet the bound. A path arriving along a heading is the same
path driven back, leaving along the heading turned by pi.

The free part is over-approximated, so that a "blocked" verdict is a proof: the horn by the chords of
its arcs (they lie outside it), the obstacle cells' union grown by R by inscribed polygons and shrunk by
SLACK, the map by its rectangle less R, plus SLACK. A solvable task is never refused; a pose that cannot
be left in a subtler way (past the horn) is left to the planner, which then finds no feasible path.
"""

from __future__ import annotations

import math

import numpy as np

SLACK = 1e-6  # cells: the free part is taken this much larger than it is
HORN_CHORDS = 32  # chords along each of the horn's two arcs


def horn(point: tuple[float, float], yaw: float, turning_radius: float):
    """The horn of a pose (module docstring), as a shapely polygon that contains it, and its far side."""
    import shapely

    phi = np.linspace(0.0, 0.5 * math.pi, HORN_CHORDS + 1)
    # the arcs' points (r sin phi, +-r (1 - cos phi)) lie on the turning circles; their chords bulge outwards
    upper = np.column_stack([np.sin(phi), 1.0 - np.cos(phi)]) * turning_radius
    lower = upper[::-1] * [1.0, -1.0]
    local = np.vstack([upper, lower])
    c, s = math.cos(yaw), math.sin(yaw)
    world = local @ np.array([[c, s], [-s, c]]) + np.asarray(point, dtype=float)
    far_side = shapely.LineString(world[[HORN_CHORDS, HORN_CHORDS + 1]])
    return shapely.Polygon(world).buffer(SLACK), far_side


def cannot_leave(occupancy: np.ndarray, point: tuple[float, float], yaw: float, turning_radius: float,
                 radius: float, other_end: tuple[float, float]) -> bool:
    """True when it is proven (module docstring) that no path of curvature <= 1 / `turning_radius` leaves
    `point` along `yaw` keeping `radius` from every obstacle cell and the map's edge (at radius 0: out of
    the cells' interiors and on the map), other than one that ends at `other_end` within the horn."""
    import shapely

    if turning_radius <= 0.0:
        return False
    region, far_side = horn(point, yaw, turning_radius)
    height, width = occupancy.shape
    region = region.intersection(shapely.box(radius - SLACK, radius - SLACK, width - radius + SLACK,
                                             height - radius + SLACK))
    if region.is_empty:  # the point is not on the map less the radius (the scenario's checks refuse that first)
        return True
    x0, y0, x1, y1 = region.bounds
    reach = radius + 1.0
    i0, j0 = max(0, int(math.floor(x0 - reach))), max(0, int(math.floor(y0 - reach)))
    i1, j1 = min(width, int(math.ceil(x1 + reach))), min(height, int(math.ceil(y1 + reach)))
    window = np.pad(occupancy[j0:j1, i0:i1], 1)
    # leaving a cell out only adds free space (a refusal stays a proof); one whose four neighbours are
    # obstacles would mostly add a hole that they enclose, and the union of thousands of squares is slow
    inner = window[1:-1, :-2] & window[1:-1, 2:] & window[:-2, 1:-1] & window[2:, 1:-1]
    jj, ii = np.nonzero(window[1:-1, 1:-1] & ~inner)
    if len(ii):
        ii, jj = ii + i0, jj + j0
        cells = shapely.union_all(shapely.box(ii, jj, ii + 1.0, jj + 1.0))
        # grown, shapely's buffer puts its vertices on the grown squares' arcs, so its chords lie inside them;
        # shrunk (radius 0), cells that touch at a corner part, as a path may pass between them there
        blocked = cells.buffer(radius - SLACK, quad_segs=8) if radius > SLACK else cells.buffer(-SLACK)
        region = region.difference(blocked)
    start = shapely.Point(point)
    parts = getattr(region, "geoms", [region])
    own = [part for part in parts if not part.is_empty and part.distance(start) <= 10.0 * SLACK]
    if not own:  # the point itself is not free (the scenario's checks refuse that first)
        return True
    end = shapely.Point(other_end)
    return not any(part.distance(far_side) <= SLACK or part.distance(end) <= SLACK for part in own)
