"""Exact reference fronts for potential scenarios: every Pareto-optimal (length, potential) pair over
paths made of 16-connected moves between free cell centres.

Each move is a straight segment scored by the shared objective module (so it is exact under the
contract's definitions) and allowed only if it crosses no obstacle cell. The search is BOA*
(Hernandez et al. 2020): labels leave a heap in lexicographic order of (length + distance to goal,
potential); a label is kept only if its potential is below every potential already settled at its node
and at the goal, which for two objectives is exactly Pareto dominance. Spline fronts are compared
against it by hypervolume: a ratio near 1 says the optimiser ends near the best that grid-aligned
polylines can do (smooth curves can do slightly better, so a ratio can exceed 1).
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass

import numpy as np

from hybridplan.objectives import ObjectiveModel
from hybridplan.scenario import Scenario

MOVES = [(1, 0), (0, 1), (-1, 0), (0, -1), (1, 1), (-1, 1), (-1, -1), (1, -1),
         (1, 2), (2, 1), (-1, 2), (-2, 1), (-1, -2), (-2, -1), (1, -2), (2, -1)]


@dataclass(frozen=True)
class ReferenceFront:
    values: np.ndarray  # (K, 2) natural (length, potential), sorted by length
    labels_expanded: int


def _edges(scenario: Scenario) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """All feasible moves: (from cell index, to cell index, length, potential), scored in one batch."""
    grid = scenario.grid
    h, w = grid.height, grid.width
    jj, ii = np.nonzero(~grid.occupancy)
    src, dst, segs = [], [], []
    for di, dj in MOVES:
        ni, nj = ii + di, jj + dj
        ok = (ni >= 0) & (ni < w) & (nj >= 0) & (nj < h)
        ok[ok] &= ~grid.occupancy[nj[ok], ni[ok]]
        a = np.column_stack([ii[ok], jj[ok]]) + 0.5
        b = np.column_stack([ni[ok], nj[ok]]) + 0.5
        src.append(jj[ok] * w + ii[ok])
        dst.append(nj[ok] * w + ni[ok])
        segs.append(np.stack([a, b], axis=1))
    src_a, dst_a, seg_a = np.concatenate(src), np.concatenate(dst), np.concatenate(segs)
    m = ObjectiveModel(grid, "potential").measure_paths(seg_a)
    free = m.feasible
    return src_a[free], dst_a[free], m.length[free], m.safety[free]


def reference_front(scenario: Scenario) -> ReferenceFront:
    """The exact bi-objective front of 16-connected cell-centre paths from start to goal (potential only)."""
    if scenario.measures != ("potential",):
        raise ValueError("exact reference fronts are defined for length against potential only")
    grid = scenario.grid
    w = grid.width
    model = ObjectiveModel(grid, "potential")
    src, dst, length, potential = _edges(scenario)
    order = np.argsort(src, kind="stable")
    src, dst, length, potential = src[order], dst[order], length[order], potential[order]
    n_cells = grid.width * grid.height
    first = np.searchsorted(src, np.arange(n_cells + 1))

    si, sj = grid.cell_of_clamped(scenario.start)
    gi, gj = grid.cell_of_clamped(scenario.goal)
    start_cell, goal_cell = sj * w + si, gj * w + gi
    # Start and goal need not be cell centres: join them to their cells' centres with exact segments.
    head = model.measure_paths(np.array([[scenario.start, (si + 0.5, sj + 0.5)]]))
    tail = model.measure_paths(np.array([[(gi + 0.5, gj + 0.5), scenario.goal]]))
    centres = np.column_stack([np.arange(n_cells) % w, np.arange(n_cells) // w]) + 0.5
    goal_centre = np.array([gi + 0.5, gj + 0.5])
    to_goal = np.sqrt(((centres - goal_centre) ** 2).sum(axis=1))  # admissible for length

    best_potential = np.full(n_cells, np.inf)
    heap = [(head.length[0] + to_goal[start_cell], head.safety[0], head.length[0], start_cell)]
    front: list[tuple[float, float]] = []
    expanded = 0
    while heap:
        _, pot, dist, cell = heapq.heappop(heap)
        if pot >= best_potential[cell] or pot >= best_potential[goal_cell]:
            continue
        best_potential[cell] = pot
        expanded += 1
        if cell == goal_cell:
            front.append((dist + tail.length[0], pot + tail.safety[0]))
            continue
        for e in range(first[cell], first[cell + 1]):
            nxt = dst[e]
            npot = pot + potential[e]
            if npot < best_potential[nxt] and npot < best_potential[goal_cell]:
                nd = dist + length[e]
                heapq.heappush(heap, (nd + to_goal[nxt], npot, nd, nxt))
    values = np.array(front, dtype=np.float64).reshape(-1, 2)
    return ReferenceFront(values[np.argsort(values[:, 0])], expanded)
