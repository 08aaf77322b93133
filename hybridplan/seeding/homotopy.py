"""Homotopy signatures of paths over obstacle components, and stable class labels.

Obstacle cells are grouped into 8-connected components, and each component gets one representative
point: the centre of its cell nearest the component's centroid, so it lies inside the obstacle. The
signature of a path from start to goal is the vector of winding numbers, around every representative
point, of the closed loop "path, then the straight line from goal back to start". Two paths that can
be deformed into each other through free space never cross a representative point, so they share a
signature; a path that passes an obstacle on the other side, or loops around it, changes the entry
for that obstacle. Per component, not per cell, so the vector stays short and well defined.

The winding numbers are counted, not summed from angles: a point's winding number is the signed
number of times the loop crosses the vertical ray above it. The points are indexed by grid column, so
each loop segment meets only the columns it spans, and within a column every point below the crossing
at once. The cost per path grows with the columns the loop spans (its length), not with the number of
obstacles, and it is exact for any polyline, however far apart its points.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
from numba import njit

from hybridplan.model.grid import Grid


@dataclass(frozen=True, eq=False)
class Centres:
    """The representative points of a grid's obstacle components, indexed by column for counting."""

    points: np.ndarray  # (K, 2) one point inside each component, in component order
    by_column: np.ndarray  # (K,) the components in column order (by x, then y)
    column_first: np.ndarray  # (W + 1,): the points in column c are column_y[column_first[c]:column_first[c + 1]]
    column_y: np.ndarray  # (K,) the points' y, by column, then by y

    def __len__(self) -> int:
        return len(self.points)


@lru_cache(maxsize=8)
def representative_points(grid: Grid) -> Centres:
    """One point inside each 8-connected obstacle component (cached per grid)."""
    labels, count = grid.obstacle_components
    jj, ii = np.nonzero(labels)
    lab = labels[jj, ii] - 1
    size = np.bincount(lab, minlength=count)
    centre_x = np.bincount(lab, weights=ii + 0.5, minlength=count) / size
    centre_y = np.bincount(lab, weights=jj + 0.5, minlength=count) / size
    dist = (ii + 0.5 - centre_x[lab]) ** 2 + (jj + 0.5 - centre_y[lab]) ** 2
    order = np.lexsort((dist, lab))  # by component, nearest to its centroid first
    first = order[np.searchsorted(lab[order], np.arange(count))]
    points = np.column_stack([ii[first] + 0.5, jj[first] + 0.5])
    by_column = np.lexsort((points[:, 1], points[:, 0]))
    column_first = np.searchsorted(points[by_column, 0], np.arange(grid.width + 1)).astype(np.int64)
    for a in (points, by_column, column_first):
        a.setflags(write=False)
    return Centres(points, by_column, column_first, np.ascontiguousarray(points[by_column, 1]))


@njit(cache=True)
def _winding_steps(loop, column_first, column_y):
    """The winding numbers of the closed polyline `loop (M, 2)` (last point = first) around the points
    indexed by (column_first, column_y), as a step function over their column order: (positions,
    values), the winding number being values[k] from positions[k] up to the next position, 0 elsewhere.

    A segment moving right crosses the ray above a point at (c + 0.5, y) when it spans x = c + 0.5
    (half-open, so a vertex on the line counts once) at a height above y; moving right above a point
    turns clockwise around it (-1). All points of column c below the crossing form one index range."""
    width = len(column_first) - 1
    at = []
    delta = []
    for k in range(len(loop) - 1):
        x0, y0, x1, y1 = loop[k, 0], loop[k, 1], loop[k + 1, 0], loop[k + 1, 1]
        if x0 == x1:
            continue
        if x1 > x0:
            lo, hi, turn = x0, x1, -1
        else:
            lo, hi, turn = x1, x0, 1
        c0 = max(int(np.ceil(lo - 0.5)), 0)
        c1 = min(int(np.ceil(hi - 0.5)) - 1, width - 1)
        slope = (y1 - y0) / (x1 - x0)
        for c in range(c0, c1 + 1):
            a, b = column_first[c], column_first[c + 1]
            if a == b:
                continue
            below = np.searchsorted(column_y[a:b], y0 + (c + 0.5 - x0) * slope)
            if below > 0:
                at.append(a)
                delta.append(turn)
                at.append(a + below)
                delta.append(-turn)
    positions = np.array(at, dtype=np.int64)
    changes = np.array(delta, dtype=np.int64)
    order = np.argsort(positions, kind="mergesort")
    out_at = []
    out_value = []
    value = 0
    last = 0  # the step function is 0 before its first position
    k = 0
    while k < len(order):
        here = positions[order[k]]
        while k < len(order) and positions[order[k]] == here:
            value += changes[order[k]]
            k += 1
        if value != last:
            out_at.append(here)
            out_value.append(value)
            last = value
    return np.array(out_at, dtype=np.int64), np.array(out_value, dtype=np.int64)


def signature(path: np.ndarray, centres: Centres) -> tuple[int, ...]:
    """The winding numbers of `path (M, 2)`, closed by the straight line back to its start, around every
    representative point: as (position, winding) pairs, flattened, of the step function
    `_winding_steps` returns (the same numbers give the same tuple)."""
    if len(centres) == 0:
        return ()
    path = np.asarray(path, dtype=np.float64)
    # The closing line may pass exactly through a representative point (the straight line from start to
    # goal along a diagonal, say). Drawn between the ends rounded to 1e-6, it is the very same segment for
    # every path of the task, so such a point falls on the same side of it every time.
    ends = np.round(path[[-1, 0]], 6)
    loop = np.ascontiguousarray(np.vstack([path, ends, path[:1]]))
    at, value = _winding_steps(loop, centres.column_first, centres.column_y)
    return tuple(int(v) for v in np.column_stack([at, value]).ravel())


def winding_numbers(path: np.ndarray, centres: Centres) -> np.ndarray:
    """(K,) the winding number around each representative point, in component order: the signature
    spelled out (it costs a pass over all components, so the pipeline itself keeps the step form)."""
    sig = np.array(signature(path, centres), dtype=np.int64).reshape(-1, 2)
    in_column_order = np.zeros(len(centres), dtype=np.int64)
    for (at, value), end in zip(sig, [*sig[1:, 0], len(centres)]):
        in_column_order[at:end] = value
    out = np.empty(len(centres), dtype=np.int64)
    out[centres.by_column] = in_column_order
    return out


@dataclass
class ClassRegistry:
    """Names signatures H1, H2, ... in the order they are registered, so labels are stable in a run."""

    labels: dict[tuple[int, ...], str] = field(default_factory=dict)
    # New labels are numbered after this and after every label held: a replan keeps the previous run's
    # labels for the classes that survive, and a new class must not take a previous class's name.
    numbered_after: int = 0

    def label(self, sig: tuple[int, ...]) -> str:
        if sig not in self.labels:
            number = max([self.numbered_after, *(int(h[1:]) for h in self.labels.values())]) + 1
            self.labels[sig] = f"H{number}"
        return self.labels[sig]
