"""The 16-connected lattice of free cell centres and its Pareto fronts of grid paths.

A move joins two free cell centres by one of the 16 steps (1, 0), (1, 1), (1, 2), ... and is a straight
segment scored by the shared objective module, so its length and potential are exact under the
contract. A move is allowed only if the objective module finds it feasible: it passes through no
obstacle cell and does not squeeze through the corner point shared by two diagonally opposite
obstacle cells (CONTRACT section 1; only the diagonal steps pass through corner points at all: a
knight step crosses grid lines mid-edge).

Two fronts are searched here, both in numba over the moves in compressed rows:
- `exact_front`: every Pareto-optimal (length, cost) pair for an additive per-move cost, by BOA*
  (Hernandez et al. 2020). Labels leave a heap in lexicographic order of (length + distance to goal,
  cost); a label is kept only if its cost is below every cost already settled at its node and at the
  goal, which for two objectives is exactly Pareto dominance. For the potential this is the exact
  front of the contract's objectives over lattice paths.
- `supported_front`: the supported points only (those on the lower convex hull), by the dichotomic
  weighted-sum search of Aneja and Nair (1979): one Dijkstra per weight, each weight the normal of the
  hull edge between two points already found. This is the stand-in for measures that are not sums
  along a path (hindrance, visibility), searched over an additive per-cell proxy, and the fallback
  when an exact front would need more labels than `max_labels`.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numba import njit

from hybridplan.grid import Grid
from hybridplan.objectives import integrate_field

MOVES = ((1, 0), (0, 1), (-1, 0), (0, -1), (1, 1), (-1, 1), (-1, -1), (1, -1),
         (1, 2), (2, 1), (-1, 2), (-2, 1), (-1, -2), (-2, -1), (1, -2), (2, -1))
# Costs within this of each other are equal: sums of the same moves in another order differ by
# rounding, and without it BOA* keeps thousands of tied labels (and tied front points) apart.
TIE = 1e-9


@dataclass(frozen=True, eq=False)
class Lattice:
    """The allowed moves of a grid in compressed rows: moves out of cell c (index j * W + i) are
    `first[c]:first[c + 1]`, to `dst`, with exact `length` and `cost` (the line integral of a per-cell
    field along the move)."""

    width: int
    height: int
    first: np.ndarray  # (H W + 1,)
    dst: np.ndarray  # (E,)
    length: np.ndarray  # (E,)
    cost: np.ndarray  # (E,)

    def centre(self, cells: np.ndarray) -> np.ndarray:
        """(K, 2) the centres of cell indices `cells (K,)`."""
        cells = np.asarray(cells)
        return np.column_stack([cells % self.width, cells // self.width]) + 0.5

    @cached_property
    def reversed_rows(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The moves reversed, in compressed rows: (first, dst, move), where `move` is the index of the
        forward move that each reversed one undoes (for its length and cost)."""
        src = np.repeat(np.arange(len(self.first) - 1), np.diff(self.first))
        order = np.argsort(self.dst, kind="stable")
        first = np.searchsorted(self.dst[order], np.arange(len(self.first))).astype(np.int64)
        return first, src[order].astype(np.int64), order.astype(np.int64)

    def cell(self, point: tuple[float, float]) -> int:
        i = min(max(int(np.floor(point[0])), 0), self.width - 1)
        j = min(max(int(np.floor(point[1])), 0), self.height - 1)
        return j * self.width + i


def build_lattice(grid: Grid, cost_field: np.ndarray, monotone: bool = False) -> Lattice:
    """Every allowed move of `grid`, costed by `cost_field (H, W)`; with `monotone`, only moves that do
    not go left (the lattice of x-monotone paths)."""
    occ = grid.occupancy
    h, w = grid.height, grid.width
    jj, ii = np.nonzero(~occ)
    src, dst, segs = [], [], []
    for di, dj in MOVES:
        if monotone and di < 0:
            continue
        ni, nj = ii + di, jj + dj
        ok = (ni >= 0) & (ni < w) & (nj >= 0) & (nj < h)
        ok[ok] &= ~occ[nj[ok], ni[ok]]
        a = np.column_stack([ii[ok], jj[ok]]) + 0.5
        b = np.column_stack([ni[ok], nj[ok]]) + 0.5
        src.append(jj[ok] * w + ii[ok])
        dst.append(nj[ok] * w + ni[ok])
        segs.append(np.stack([a, b], axis=1))
    src_a, dst_a = np.concatenate(src), np.concatenate(dst)
    # The objective module's walk decides which moves are free, pinches included (the no-squeeze rule).
    length, cost, free = integrate_field(occ, cost_field, np.concatenate(segs))
    src_a, dst_a, length, cost = src_a[free], dst_a[free], length[free], cost[free]
    order = np.argsort(src_a, kind="stable")
    first = np.searchsorted(src_a[order], np.arange(w * h + 1)).astype(np.int64)
    return Lattice(w, h, first, dst_a[order].astype(np.int64), length[order], cost[order])


@dataclass(frozen=True)
class LatticeFront:
    """Non-dominated lattice paths from start to goal, sorted by length."""

    values: np.ndarray  # (K, 2) (length, cost) of each path, start and goal segments included
    paths: tuple[np.ndarray, ...]  # K polylines (M, 2): start, the cell centres, goal
    method: str  # "exact" (BOA*) or "supported" (dichotomic weighted sums)
    labels: int  # labels expanded (exact) or shortest-path searches run (supported)


def _ends(lattice: Lattice, grid: Grid, cost_field: np.ndarray, start, goal):
    """Start and goal cells, and the exact (length, cost) of the segments joining start and goal to
    their cells' centres (they need not be centres)."""
    s, g = lattice.cell(start), lattice.cell(goal)
    segs = np.array([[start, lattice.centre([s])[0]], [lattice.centre([g])[0], goal]], dtype=np.float64)
    length, cost, _ = integrate_field(grid.occupancy, cost_field, segs)
    return s, g, length, cost


def _polyline(lattice: Lattice, cells: list[int], start, goal) -> np.ndarray:
    inner = lattice.centre(np.array(cells, dtype=np.int64))
    path = np.vstack([np.asarray(start, dtype=np.float64)[None], inner, np.asarray(goal, dtype=np.float64)[None]])
    keep = np.ones(len(path), dtype=bool)
    keep[1:] = np.abs(np.diff(path, axis=0)).sum(axis=1) > 0.0  # start or goal at its centre: one point
    return path[keep]


def exact_front(grid: Grid, lattice: Lattice, cost_field: np.ndarray, start, goal,
                max_labels: int = 5_000_000) -> LatticeFront | None:
    """The exact (length, cost) front by BOA*, or None when it would take more than `max_labels` labels.

    Both heuristics are exact: the shortest lattice length and the smallest lattice cost from each
    cell to the goal (one Dijkstra each over the reversed moves), so BOA* expands few labels that
    cannot reach the front."""
    s, g, end_len, end_cost = _ends(lattice, grid, cost_field, start, goal)
    back_first, back_dst, back_move = lattice.reversed_rows
    to_goal_length = _shortest(back_first, back_dst, lattice.length[back_move], g, -1)[0]
    to_goal_cost = _shortest(back_first, back_dst, lattice.cost[back_move], g, -1)[0]
    if not np.isfinite(to_goal_length[s]):
        return LatticeFront(np.zeros((0, 2)), (), "exact", 0)
    found, node, parent, g1, g2, expanded = _boa_star(lattice.first, lattice.dst, lattice.length, lattice.cost,
                                                      to_goal_length, to_goal_cost, s, g, end_len[0], end_cost[0],
                                                      max_labels)
    if expanded < 0:
        return None
    paths, values = [], []
    for label in found:
        cells = []
        k = label
        while k >= 0:
            cells.append(int(node[k]))
            k = parent[k]
        paths.append(_polyline(lattice, cells[::-1], start, goal))
        values.append((g1[label] + end_len[1], g2[label] + end_cost[1]))
    keep = _without_ties(np.array(values, dtype=np.float64).reshape(-1, 2))
    return LatticeFront(np.array(values, dtype=np.float64).reshape(-1, 2)[keep],
                        tuple(paths[k] for k in keep), "exact", int(expanded))


def _without_ties(values: np.ndarray) -> np.ndarray:
    """Indices of the rows of `values (K, 2)` that no other row dominates within TIE, by length.

    BOA* finds goal labels in order of length, but two lengths that are equal up to rounding may come
    out in either order: of such a group only the cheapest is on the front."""
    keep: list[int] = []
    for k in np.lexsort((values[:, 1], values[:, 0])):
        if keep and values[k, 0] <= values[keep[-1], 0] + TIE:
            if values[k, 1] < values[keep[-1], 1]:
                keep[-1] = int(k)  # the same length up to rounding, and cheaper
        elif not keep or values[k, 1] < values[keep[-1], 1] - TIE:
            keep.append(int(k))
    return np.array(keep, dtype=np.int64)


@njit(cache=True)
def _shortest(first, dst, weight, source, target):
    """Dijkstra from `source` over moves of `weight`: (distance (N,), the node and the move each node is
    reached by (N,), -1 for none). It stops once `target` is settled; a target of -1 settles every node."""
    n = first.shape[0] - 1
    dist = np.full(n, np.inf)
    came_node = np.full(n, -1, np.int64)
    came_move = np.full(n, -1, np.int64)
    done = np.zeros(n, np.bool_)
    dist[source] = 0.0
    heap = [(0.0, source)]
    while len(heap) > 0:
        d, v = heapq.heappop(heap)
        if done[v]:
            continue
        done[v] = True
        if v == target:
            break
        for e in range(first[v], first[v + 1]):
            m = dst[e]
            nd = d + weight[e]
            if nd < dist[m]:
                dist[m] = nd
                came_node[m] = v
                came_move[m] = e
                heapq.heappush(heap, (nd, m))
    return dist, came_node, came_move


@njit(cache=True)
def _grow(a, size):
    out = np.empty(2 * len(a), a.dtype)
    out[:size] = a[:size]
    return out


@njit(cache=True)
def _boa_star(first, dst, c1, c2, h1, h2, start, goal, g1_start, g2_start, max_labels):
    """BOA* labels: (goal labels in the order found, node, parent, g1, g2 of every label, expanded);
    expanded is -1 when the label budget ran out. (An open list of arrays instead of heapq's tuples
    measured 1.2-2.3 times slower on case_e.)"""
    n = first.shape[0] - 1
    best = np.full(n, np.inf)  # the smallest cost settled at each node so far
    capacity = 1 << 12
    node = np.empty(capacity, np.int64)
    parent = np.empty(capacity, np.int64)
    g1 = np.empty(capacity)
    g2 = np.empty(capacity)
    node[0], parent[0], g1[0], g2[0] = start, -1, g1_start, g2_start
    size = 1
    heap = [(g1_start + h1[start], g2_start, 0)]
    found = [0]
    found.pop()
    expanded = 0
    while len(heap) > 0:
        _, cost, label = heapq.heappop(heap)
        v = node[label]
        if cost >= best[v] - TIE or cost + h2[v] >= best[goal] - TIE:
            continue
        best[v] = cost
        expanded += 1
        if v == goal:
            found.append(label)
            continue
        for e in range(first[v], first[v + 1]):
            m = dst[e]
            c = cost + c2[e]
            if c >= best[m] - TIE or c + h2[m] >= best[goal] - TIE:
                continue
            if size == max_labels:
                return found, node[:size], parent[:size], g1[:size], g2[:size], -1
            if size == len(node):
                node, parent, g1, g2 = _grow(node, size), _grow(parent, size), _grow(g1, size), _grow(g2, size)
            d = g1[label] + c1[e]
            node[size], parent[size], g1[size], g2[size] = m, label, d, c
            heapq.heappush(heap, (d + h1[m], c, size))
            size += 1
    return found, node[:size], parent[:size], g1[:size], g2[:size], expanded


def supported_front(grid: Grid, lattice: Lattice, cost_field: np.ndarray, start, goal,
                    max_searches: int = 64) -> LatticeFront:
    """The supported (length, cost) points: the shortest and the cheapest paths, then, for each pair
    of neighbours on the hull found so far, the path minimising the weighted sum whose weight is that
    edge's normal; a new point strictly below the edge splits it (Aneja and Nair 1979)."""
    s, g, end_len, end_cost = _ends(lattice, grid, cost_field, start, goal)
    searches = 0

    def solve(weight: float) -> tuple[tuple[float, float], list[int]]:
        """The path minimising length + weight x cost, as ((length, cost), cells); no cells if none."""
        nonlocal searches
        searches += 1
        dist, came_node, came_move = _shortest(lattice.first, lattice.dst, lattice.length + weight * lattice.cost,
                                               s, g)
        if not np.isfinite(dist[g]):
            return (np.inf, np.inf), []
        cells, moves = [g], []
        while cells[-1] != s:
            moves.append(came_move[cells[-1]])
            cells.append(int(came_node[cells[-1]]))
        length = float(lattice.length[moves].sum()) + end_len.sum()
        return (length, float(lattice.cost[moves].sum()) + end_cost.sum()), cells[::-1]

    short = solve(1e-9)  # the shortest path, ties broken by cost
    if not short[1]:  # the goal cannot be reached on this lattice
        return LatticeFront(np.zeros((0, 2)), (), "supported", searches)
    total_length = float(lattice.length.max(initial=1.0)) * lattice.width * lattice.height
    cheap = solve(1e3 * total_length / max(float(lattice.cost[lattice.cost > 0].min(initial=1.0)), 1e-9))
    points = {short[0]: short[1], cheap[0]: cheap[1]}
    pending = [(short[0], cheap[0])] if cheap[0][1] < short[0][1] else []
    while pending and searches < max_searches:
        a, b = pending.pop()
        weight = (b[0] - a[0]) / (a[1] - b[1])  # the normal of the edge a-b
        value, cells = solve(weight)
        # strictly below the edge: a new supported point between a and b
        if value[0] + weight * value[1] < a[0] + weight * a[1] - 1e-9 * (1.0 + abs(a[0])):
            points.setdefault(value, cells)
            pending.extend([(a, value), (value, b)])
    values = sorted(points)
    return LatticeFront(np.array(values, dtype=np.float64).reshape(-1, 2),
                        tuple(_polyline(lattice, points[v], start, goal) for v in values), "supported", searches)
