"""Homotopy signatures of paths over obstacle components, and stable class labels.

Obstacle cells are grouped into 8-connected components, and each component gets one representative
point: the centre of its cell nearest the component's centroid, so it lies inside the obstacle. The
signature of a path from start to goal is the vector of winding numbers, around every representative
point, of the closed loop "path, then the straight line from goal back to start". Two paths that can
be deformed into each other through free space never cross a representative point, so they share a
signature; a path that passes an obstacle on the other side, or loops around it, changes the entry
for that obstacle. Per component, not per cell, so the vector stays short and well defined.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from hybridplan.grid import Grid


@lru_cache(maxsize=8)
def representative_points(grid: Grid) -> np.ndarray:
    """(K, 2): one point inside each 8-connected obstacle component, in component order (cached per grid)."""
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
    points.setflags(write=False)
    return points


def _swept_angle(points: np.ndarray, centres: np.ndarray) -> np.ndarray:
    """(K,) total signed angle that the polyline `points (M, 2)` sweeps around each centre."""
    rel = points[:, None, :] - centres[None, :, :]
    theta = np.arctan2(rel[..., 1], rel[..., 0])
    step = np.diff(theta, axis=0)
    step = (step + np.pi) % (2.0 * np.pi) - np.pi
    return step.sum(axis=0)


SIGNATURE_STEP = 0.5  # cells between the points the winding is summed over


def signature(path: np.ndarray, centres: np.ndarray) -> tuple[int, ...]:
    """Winding numbers of `path (M, 2)` closed by the straight line back to its start, around each centre.

    The path is thinned to points about 0.5 cell apart first: a centre is the middle of an obstacle
    cell, so a feasible path stays at least 0.5 from it, and a step of 0.5 then turns at most 60 degrees
    around it, well inside the half turn that summing wrapped angle steps needs.
    """
    if len(centres) == 0:
        return ()
    step = np.sqrt((np.diff(path, axis=0) ** 2).sum(axis=1))
    keep = np.unique(np.concatenate([[0], np.searchsorted(np.cumsum(step), np.arange(
        SIGNATURE_STEP, step.sum(), SIGNATURE_STEP)), [len(path) - 1]]))
    loop = np.vstack([path[keep], path[:1]])
    turns = _swept_angle(loop, centres) / (2.0 * np.pi)
    return tuple(int(v) for v in np.rint(turns))


@dataclass
class ClassRegistry:
    """Names signatures H1, H2, ... in the order they are registered, so labels are stable in a run."""

    labels: dict[tuple[int, ...], str] = field(default_factory=dict)

    def label(self, sig: tuple[int, ...]) -> str:
        if sig not in self.labels:
            self.labels[sig] = f"H{len(self.labels) + 1}"
        return self.labels[sig]
