"""The 16-connected lattice of free cell centres and its Pareto fronts of grid paths.

A move joins two free cell centres by one of the 16 steps (1, 0), (1, 1), (1, 2), ... and is a straight
segment scored by the shared objective module, so its length and potential are exact under the
contract. A move is allowed only if the objective module finds it feasible: it passes through no
obstacle cell and does not squeeze through the corner point shared by two diagonally opposite
obstacle cells (CONTRACT section 1; only the diagonal steps pass through corner points at all: a
knight step crosses grid lines mid-edge).

Moves are not stored: each is checked and costed when a search reaches it, from a stencil of the cells
it passes through (the same from every cell), so a search needs a few bytes a cell. Two fronts are
searched here, both in numba:
- `exact_front`: every Pareto-optimal (length, cost) pair for an additive per-move cost, by BOA*
  (Hernandez et al. 2020). Labels leave a heap in lexicographic order of (length + distance to goal,
  cost); a label is kept only if its cost is below every cost already settled at its node and at the
  goal, which for two objectives is exactly Pareto dominance. For the potential this is the exact
  front of the contract's objectives over lattice paths.
- `supported_front`: the supported points only (those on the lower convex hull), by the dichotomic
  weighted-sum search of Aneja and Nair (1979): one A* search towards the goal per weight, each weight
  the normal of the hull edge between two points already found. This is the stand-in
  for measures that are not sums along a path (hindrance, visibility), searched over an additive per-cell
  proxy, and for maps where an exact front would need too many labels.
"""

from __future__ import annotations

import heapq
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
from numba import njit

from hybridplan.model.cell_walk import integrate_field
from hybridplan.model.clearance import SQRT2, segment_clearance
from hybridplan.model.grid import Grid, ray_cells, ray_corners, read_only
from hybridplan.model.threads import thread_count

MOVES = ((1, 0), (0, 1), (-1, 0), (0, -1), (1, 1), (-1, 1), (-1, -1), (1, -1),
         (1, 2), (2, 1), (-1, 2), (-2, 1), (-1, -2), (-2, -1), (1, -2), (2, -1))
# supported_front guides its searches by each cell's exact length to the goal (a search of the whole map) once its
# first search, guided by the lattice length without obstacles, has settled more than this share of the free cells,
# and by its exact cost to the goal too (one more) once the cheapest path's search has.
GUIDE_SHARE = 0.25
# Costs within this of each other are equal: sums of the same moves in another order differ by
# rounding, and without it BOA* keeps thousands of tied labels (and tied front points) apart.
TIE = 1e-9
_SQRT5 = np.sqrt(5.0)


def _move_stencils() -> dict[str, np.ndarray]:
    """The cells each move passes through and the corner point it may pass, the same from every cell:
    a move joins two cell centres, so it is a ray from a centre (grid.ray_cells, grid.ray_corners).
    Per move m: the offsets of the cells it visits with the length inside each (the start cell's
    included), and for the diagonal steps the corner point they pass through (a pinch there blocks them)."""
    count = len(MOVES)
    most = 8  # cells a move may visit: 2 for the short steps, 4 for the knight steps
    cell_di, cell_dj = np.zeros((count, most), np.int64), np.zeros((count, most), np.int64)
    cell_length = np.zeros((count, most))
    cells = np.zeros(count, np.int64)
    corner = np.full((count, 2), -1, np.int64)  # (di, dj) of the corner point, -1 for none
    for m, (di, dj) in enumerate(MOVES):
        total = float(np.hypot(di, dj))
        angle = float(np.arctan2(dj, di))
        entered = ray_cells(angle, total)
        offsets = [(0, 0)] + [(a, b) for a, b, _ in entered]
        bounds = [0.0] + [d for _, _, d in entered] + [total]
        for k, (a, b) in enumerate(offsets):
            cell_di[m, k], cell_dj[m, k], cell_length[m, k] = a, b, bounds[k + 1] - bounds[k]
        cells[m] = len(offsets)
        for a, b, _ in ray_corners(angle, total):
            corner[m] = a, b
    return {"cell_di": cell_di, "cell_dj": cell_dj, "cell_length": cell_length, "cells": cells, "corner": corner,
            "di": np.array([d[0] for d in MOVES], np.int64), "dj": np.array([d[1] for d in MOVES], np.int64),
            "length": np.array([np.hypot(*d) for d in MOVES])}


_STENCILS = _move_stencils()
# The stencils as module globals, which numba compiles into the kernels as constants. Passed as arguments
# instead, every call of the inlined _move paid for the arrays' reference counts: its 16 moves from every cell
# of a 1024 x 1024 map took 3.0 s so, 0.3 s as globals (a supported front at 4096 x 4096: 49 -> 35 s).
_DI, _DJ, _LENGTH = _STENCILS["di"], _STENCILS["dj"], _STENCILS["length"]
_CELL_DI, _CELL_DJ, _CELL_LENGTH = _STENCILS["cell_di"], _STENCILS["cell_dj"], _STENCILS["cell_length"]
_CELLS, _CORNER = _STENCILS["cells"], _STENCILS["corner"]
# The move that undoes each move: the same segment walked back, so the same length, cost and freedom.
REVERSE = np.array([MOVES.index((-di, -dj)) for di, dj in MOVES], dtype=np.int64)


@dataclass(frozen=True, eq=False)
class Lattice:
    """The 16-connected lattice of a grid's free cell centres, its moves costed by a per-cell field.

    Moves are not stored: from every cell they pass through the same few cells (`_STENCILS`), so each
    is checked and costed when a search reaches it. Memory stays a few bytes a cell, which a building
    floor's millions of cells need (stored, 16 moves a cell took 8 GB on a 2048 x 2048 map)."""

    occupancy: np.ndarray  # (H, W) bool
    pinches: np.ndarray  # (H + 1, W + 1) bool, Grid.pinches
    cost_field: np.ndarray  # (H, W) float
    allowed: np.ndarray  # (16,) bool: which MOVES may be taken (monotone: none turning back in x)
    # (H * W,) uint16, bit m of a cell set when move m from it comes nearer than a vehicle's radius to an
    # obstacle cell or the map's edge; (0,) when there is no radius
    barred: np.ndarray

    @property
    def width(self) -> int:
        return self.occupancy.shape[1]

    @property
    def height(self) -> int:
        return self.occupancy.shape[0]

    @property
    def reversed_allowed(self) -> np.ndarray:
        """The moves of a search backwards from the goal: the reverses of the allowed ones."""
        out = np.zeros(len(MOVES), dtype=np.bool_)
        out[REVERSE[self.allowed]] = True
        return out

    def grid_arrays(self) -> tuple:
        """What every search kernel reads of the grid, in their order: occupancy, pinches, the moves a
        radius bars, cost field."""
        return self.occupancy, self.pinches, self.barred, self.cost_field

    def centre(self, cells: np.ndarray) -> np.ndarray:
        """(K, 2) the centres of cell indices `cells (K,)`."""
        cells = np.asarray(cells)
        return np.column_stack([cells % self.width, cells // self.width]) + 0.5

    def cell(self, point: tuple[float, float]) -> int:
        i = min(max(int(np.floor(point[0])), 0), self.width - 1)
        j = min(max(int(np.floor(point[1])), 0), self.height - 1)
        return j * self.width + i

    def moves(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Every allowed move as arrays (source cell, destination cell, length, cost): for tests and
        small maps (a search never needs them all)."""
        return _all_moves(*self.grid_arrays(), self.allowed)


def build_lattice(grid: Grid, cost_field: np.ndarray, monotone: int = 0, radius: float = 0.0) -> Lattice:
    """The lattice of `grid` with moves costed by `cost_field (H, W)`. `monotone` 1 (or True) keeps only the
    moves that do not go left, -1 only those that do not go right: the lattice of x-monotone paths from a
    start to a goal on that side of it; 0 keeps every move. With a vehicle `radius` (cells), a move is
    allowed only if its segment keeps that radius from every obstacle cell and the map's edge, exactly."""
    allowed = np.array([di * monotone >= 0 for di, _ in MOVES], dtype=np.bool_)
    # read-only either way: a kernel compiles once per argument type, and a writable array is another type
    barred = barred_moves(grid, float(radius)) if radius > 0.0 else read_only(np.zeros(0, np.uint16), np.uint16)
    return Lattice(grid.occupancy, grid.pinches, read_only(cost_field), allowed, barred)


def barred_moves(grid: Grid, radius: float) -> np.ndarray:
    """(H * W,) uint16: the moves `radius` bars from each cell (_barred_moves), computed once per grid and
    radius (a Planner's changed grids carry them over: carry_barred_moves)."""
    cache = grid.__dict__.setdefault("_barred_moves", {})  # a frozen dataclass keeps its __dict__ open
    if radius not in cache:
        h, w = grid.occupancy.shape
        cache[radius] = read_only(_barred_moves(grid.occupancy, grid.centre_distance, radius, 0, h, 0, w,
                                                np.zeros(h * w, np.uint16)), np.uint16)
    return cache[radius]


def carry_barred_moves(old: Grid, new: Grid) -> None:
    """Give `new` (the grid of a changed map) the barred moves `old` holds, recomputed only for the cells
    whose moves can reach a changed cell: those within the radius and the longest move's length of one."""
    changed = old.occupancy != new.occupancy
    rows, cols = np.flatnonzero(changed.any(axis=1)), np.flatnonzero(changed.any(axis=0))
    cache = new.__dict__.setdefault("_barred_moves", {})
    h, w = new.occupancy.shape
    longest = max(np.hypot(di, dj) for di, dj in MOVES)
    for radius, barred in old.__dict__.get("_barred_moves", {}).items():
        if not len(rows):
            cache[radius] = barred
            continue
        reach = int(np.ceil(radius + longest)) + 1
        j0, j1 = max(rows[0] - reach, 0), min(rows[-1] + 1 + reach, h)
        i0, i1 = max(cols[0] - reach, 0), min(cols[-1] + 1 + reach, w)
        cache[radius] = read_only(_barred_moves(new.occupancy, new.centre_distance, radius, j0, j1, i0, i1,
                                                barred.copy()), np.uint16)


@njit(cache=True)
def _barred_moves(occ, distance, radius, row0, row1, col0, col1, barred):
    """(H * W,) uint16 `barred` with its cells in rows [row0, row1) and columns [col0, col1) set anew: bit m
    set where move m from a free cell's centre comes nearer than `radius` to an obstacle cell or the map's
    edge (clearance.segment_clearance, exact). Each point of a move is within half its length of an end, and
    an end's centre within sqrt(2)/2 of its cell's, so a move whose ends are far from every obstacle is
    passed over on Grid.centre_distance alone."""
    h, w = occ.shape
    for j in range(row0, row1):
        for i in range(col0, col1):
            v = j * w + i
            barred[v] = 0
            if occ[j, i]:
                continue
            for m in range(len(_DI)):
                ti, tj = i + _DI[m], j + _DJ[m]
                if ti < 0 or ti >= w or tj < 0 or tj >= h:
                    continue
                near = min(distance[j, i], distance[tj, ti]) - 0.5 * SQRT2 - 0.5 * np.hypot(_DI[m], _DJ[m])
                edge = min(i + 0.5, w - i - 0.5, j + 0.5, h - j - 0.5, ti + 0.5, w - ti - 0.5, tj + 0.5,
                           h - tj - 0.5)
                if (near < radius or edge < radius) and segment_clearance(
                        occ, distance, i + 0.5, j + 0.5, ti + 0.5, tj + 0.5, radius) < radius:
                    barred[v] |= np.uint16(1 << m)
    return barred


@njit(cache=True, inline="always")
def _move(occ, pinches, barred, field, v, m):
    """(destination cell, cost) of move m from cell v, or (-1, 0) when it leaves the map, visits an
    obstacle cell or passes through a pinch (CONTRACT section 1). The cells a move visits lie between
    its two ends, so inside the map once its destination is."""
    h, w = occ.shape
    i, j = v % w, v // w
    ti, tj = i + _DI[m], j + _DJ[m]
    if ti < 0 or ti >= w or tj < 0 or tj >= h:
        return -1, 0.0
    cost = 0.0
    for k in range(_CELLS[m]):
        ci, cj = i + _CELL_DI[m, k], j + _CELL_DJ[m, k]
        if occ[cj, ci]:
            return -1, 0.0
        cost += _CELL_LENGTH[m, k] * field[cj, ci]
    if _CORNER[m, 0] >= 0:
        if pinches[j + _CORNER[m, 1], i + _CORNER[m, 0]]:
            return -1, 0.0
    if len(barred) and (barred[v] >> m) & 1:  # it comes nearer than the vehicle's radius to an obstacle
        return -1, 0.0
    return tj * w + ti, cost


@njit(cache=True)
def _all_moves(occ, pinches, barred, field, allowed):
    h, w = occ.shape
    size = h * w * len(_DI)
    src, dst = np.empty(size, np.int64), np.empty(size, np.int64)
    lengths, costs = np.empty(size), np.empty(size)
    k = 0
    for v in range(h * w):
        if occ[v // w, v % w]:
            continue
        for m in range(len(_DI)):
            if not allowed[m]:
                continue
            u, cost = _move(occ, pinches, barred, field, v, m)
            if u >= 0:
                src[k], dst[k], lengths[k], costs[k] = v, u, _LENGTH[m], cost
                k += 1
    return src[:k], dst[:k], lengths[:k], costs[:k]


@dataclass(frozen=True)
class LatticeFront:
    """Non-dominated lattice paths from start to goal, sorted by length."""

    values: np.ndarray  # (K, 2) (length, cost) of each path, start and goal segments included
    paths: tuple[np.ndarray, ...]  # K polylines (M, 2): start, the cell centres, goal
    method: str  # "exact" (BOA*) or "supported" (dichotomic weighted sums)
    labels: int  # labels expanded (exact) or weighted searches run (supported; not the guide's whole-map one)


def _ends(lattice: Lattice, start, goal):
    """Start and goal cells, and the exact (length, cost) of the segments joining start and goal to
    their cells' centres (they need not be centres)."""
    s, g = lattice.cell(start), lattice.cell(goal)
    segs = np.array([[start, lattice.centre([s])[0]], [lattice.centre([g])[0], goal]], dtype=np.float64)
    length, cost, _ = integrate_field(lattice.occupancy, lattice.cost_field, segs)
    return s, g, length, cost


def _polyline(lattice: Lattice, cells: list[int], start, goal) -> np.ndarray:
    inner = lattice.centre(np.array(cells, dtype=np.int64))
    path = np.vstack([np.asarray(start, dtype=np.float64)[None], inner, np.asarray(goal, dtype=np.float64)[None]])
    keep = np.ones(len(path), dtype=bool)
    keep[1:] = np.abs(np.diff(path, axis=0)).sum(axis=1) > 0.0  # start or goal at its centre: one point
    return path[keep]


class _Workspace:
    """A search's per-cell arrays, kept clean between the searches of one front: allocating them took 0.2 s a
    search on a 4096 x 4096 map, a third of a search that settles 2% of its cells. After each search only the
    cells it reached are reset."""

    def __init__(self, cells: int):
        self.dist = np.full(cells, np.inf)
        self.came = np.full(cells, -1, np.int64)
        self.done = np.zeros(cells, np.bool_)

    def reset(self, reached: np.ndarray) -> None:
        self.dist[reached] = np.inf
        self.came[reached] = -1
        self.done[reached] = False


def _search(lattice: Lattice, source: int, target: int, weight: float, allowed: np.ndarray, guided: bool = False,
            to_target: tuple[np.ndarray, np.ndarray] | None = None, work: _Workspace | None = None):
    """Shortest paths in length + weight x cost from `source`: (distance (N,), the cell each cell is
    reached from (N,), -1 for none, the number of cells settled, the cells reached); it stops once `target`
    is settled. A target of -1 settles every cell (Dijkstra). With `guided`, A* towards `target`, guided by
    `to_target`, each cell's exact lattice length and cost to `target` ((N,) each; the cost empty for none):
    length + weight x cost of them is a lower bound on its weighted cost to `target` that no move breaks (each
    is one for its own term of a move's length + weight x cost); without it, by the lattice length without
    obstacles (`_free_length`; costs are not negative). The distances and predecessors are `work`'s arrays when
    it is given (reset them with `work.reset(reached)` before the next search), new ones otherwise."""
    length_to, cost_to = (np.zeros(0), np.zeros(0)) if to_target is None else to_target
    work = work or _Workspace(lattice.width * lattice.height)
    settled, reached = _shortest(*lattice.grid_arrays(), allowed, weight, source, target, guided, length_to, cost_to,
                                 work.dist, work.came, work.done)
    return work.dist, work.came, settled, reached


def exact_front(lattice: Lattice, start, goal, max_labels: int = 5_000_000,
                beyond: np.ndarray | None = None) -> LatticeFront | None:
    """The exact (length, cost) front by BOA*, or None when it would take more than `max_labels` labels.

    Both heuristics are exact: the shortest lattice length and the smallest lattice cost from each
    cell to the goal (a search each over the reversed moves), so BOA* expands few labels that cannot
    reach the front. With `beyond (K, 2)`, (length, cost) points of paths known already (a replan's kept
    members), only the paths none of them dominates: a label whose bounds one of them dominates is pruned
    as one the goal's own labels dominate is."""
    s, g, end_len, end_cost = _ends(lattice, start, goal)
    back = lattice.reversed_allowed
    to_goal_length = _length_to_go(lattice, g, back)
    to_goal_cost = _cost_to_go(lattice, g, back)
    if not np.isfinite(to_goal_length[s]):
        return LatticeFront(np.zeros((0, 2)), (), "exact", 0)
    known = np.zeros((0, 2)) if beyond is None else np.asarray(beyond, dtype=np.float64).reshape(-1, 2)
    known = known[np.argsort(known[:, 0], kind="stable")] - [end_len[1], end_cost[1]]  # at the goal cell
    found, node, parent, g1, g2, expanded = _boa_star(
        *lattice.grid_arrays(), lattice.allowed, to_goal_length, to_goal_cost,
        s, g, end_len[0], end_cost[0], max_labels, np.ascontiguousarray(known[:, 0]),
        np.ascontiguousarray(known[:, 1]))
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


def _length_to_go(lattice: Lattice, goal: int, back: np.ndarray) -> np.ndarray:
    """(N,) the shortest lattice length from each cell to `goal` (length + 0 x cost, over the reversed moves
    `back`): BOA*'s first heuristic and the supported front's guide."""
    return _search(lattice, goal, -1, 0.0, back)[0]


def _cost_to_go(lattice: Lattice, goal: int, back: np.ndarray) -> np.ndarray:
    """(N,) the smallest lattice cost from each cell to `goal` (BOA*'s second heuristic)."""
    return _search(lattice, goal, -1, np.inf, back)[0]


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


@njit(cache=True, inline="always")
def _free_length(di, dj):
    """The length of the shortest lattice path over (di, dj) cells on a map without obstacles: the step
    splits into the two moves whose directions enclose it, (2, 1) with (1, 0) or with (1, 1) up to symmetry.
    A lower bound on the lattice length with obstacles that no move breaks (it is a norm and each move's own
    length), and tighter than the straight line: off a move's direction the straight line grows with the
    square of the angle, this with the angle, so an A* it guides settles a thinner band around the route."""
    a, b = abs(di), abs(dj)
    if a < b:
        a, b = b, a
    if 2 * b <= a:
        return b * _SQRT5 + (a - 2 * b)
    return (a - b) * _SQRT5 + (2 * b - a) * SQRT2


@njit(cache=True, nogil=True)
def _shortest(occ, pinches, barred, field, allowed, weight, source, target, guided, length_to, cost_to, dist, came,
              done):
    """Dijkstra (or A* with `guided`: by length_to + weight x cost_to (N,) each, the length alone where cost_to
    is empty, or the free lattice length to `target` where both are) from `source` over the allowed moves, each
    weighing length + weight x cost; weight = inf weighs cost alone (not guided). Fills `dist (N,)` (inf where not
    reached), `came (N,)` (each cell's predecessor, -1 for none) and `done (N,)` (settled), which it is given
    clean; returns (cells settled, the cells reached)."""
    w = occ.shape[1]
    cost_only = weight == np.inf
    free_guide = len(length_to) == 0  # guided by _free_length
    by_cost = len(cost_to) > 0  # the guide has a cost term
    ti, tj = target % w, target // w
    dist[source] = 0.0
    reached = np.empty(1 << 12, np.int64)
    reached[0] = source
    count = 1
    settled = 0
    heap = [(0.0, source)]
    while len(heap) > 0:
        _, v = heapq.heappop(heap)
        if done[v]:
            continue
        done[v] = True
        settled += 1
        if v == target:
            break
        d = dist[v]
        for m in range(len(_DI)):
            if not allowed[m]:
                continue
            u, cost = _move(occ, pinches, barred, field, v, m)
            if u < 0 or done[u]:
                continue
            nd = d + (cost if cost_only else _LENGTH[m] + weight * cost)
            if nd < dist[u]:
                if dist[u] == np.inf:
                    if count == len(reached):
                        reached = _grow(reached, count)
                    reached[count] = u
                    count += 1
                dist[u] = nd
                came[u] = v
                key = nd
                if guided:
                    if free_guide:
                        key += _free_length(u % w - ti, u // w - tj)
                    else:
                        key += length_to[u] + weight * cost_to[u] if by_cost else length_to[u]
                heapq.heappush(heap, (key, u))
    return settled, reached[:count]


@njit(cache=True)
def _grow(a, size):
    out = np.empty(2 * len(a), a.dtype)
    out[:size] = a[:size]
    return out


@njit(cache=True)
def _boa_star(occ, pinches, barred, field, allowed, h1, h2, start, goal, g1_start, g2_start, max_labels,
              known_length, known_cost):
    """BOA* labels: (goal labels in the order found, node, parent, g1, g2 of every label, expanded);
    expanded is -1 when the label budget ran out. (An open list of arrays instead of heapq's tuples
    measured 1.2-2.3 times slower on case_e.) Known points (`known_length` ascending, `known_cost`) prune
    too: labels leave the heap by their length bound, so the known points at most that long are the ones
    that can dominate every completion, and the least cost among them bounds the cost, as the goal's does."""
    n = occ.shape[0] * occ.shape[1]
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
    known, known_least = 0, np.inf
    while len(heap) > 0:
        bound, cost, label = heapq.heappop(heap)
        while known < len(known_length) and known_length[known] <= bound:
            known_least = min(known_least, known_cost[known])
            known += 1
        limit = min(best[goal], known_least)  # children's length bounds are no smaller: it holds for them
        v = node[label]
        if cost >= best[v] - TIE or cost + h2[v] >= limit - TIE:
            continue
        best[v] = cost
        expanded += 1
        if v == goal:
            found.append(label)
            continue
        for e in range(len(_DI)):
            if not allowed[e]:
                continue
            m, step_cost = _move(occ, pinches, barred, field, v, e)
            if m < 0:
                continue
            c = cost + step_cost
            if c >= best[m] - TIE or c + h2[m] >= limit - TIE:
                continue
            if size == max_labels:
                return found, node[:size], parent[:size], g1[:size], g2[:size], -1
            if size == len(node):
                node, parent, g1, g2 = _grow(node, size), _grow(parent, size), _grow(g1, size), _grow(g2, size)
            d = g1[label] + _LENGTH[e]
            node[size], parent[size], g1[size], g2[size] = m, label, d, c
            heapq.heappush(heap, (d + h1[m], c, size))
            size += 1
    return found, node[:size], parent[:size], g1[:size], g2[:size], expanded


def _path_totals(lattice: Lattice, cells: list[int]) -> tuple[float, float]:
    """(length, cost) of the moves joining consecutive `cells`, each move's own (as a search adds them)."""
    return _sum_moves(*lattice.grid_arrays(), np.array(cells, dtype=np.int64))


@njit(cache=True)
def _sum_moves(occ, pinches, barred, field, path):
    w = occ.shape[1]
    total_length, total_cost = 0.0, 0.0
    for k in range(len(path) - 1):
        a, b = path[k], path[k + 1]
        for m in range(len(_DI)):
            if b % w - a % w == _DI[m] and b // w - a // w == _DJ[m]:
                total_length += _LENGTH[m]
                total_cost += _move(occ, pinches, barred, field, a, m)[1]
                break
    return total_length, total_cost


def _traced(lattice: Lattice, came: np.ndarray, s: int, g: int, end_len: np.ndarray, end_cost: np.ndarray
            ) -> tuple[tuple[float, float], list[int]]:
    """The path a search reached cell `g` by, traced back through `came` to `s`: ((length, cost) with the
    ends' segments `end_len`, `end_cost` (_ends), its cells from s to g)."""
    cells = [g]
    while cells[-1] != s:
        cells.append(int(came[cells[-1]]))
    cells = cells[::-1]
    length, cost = _path_totals(lattice, cells)
    return (length + float(end_len.sum()), cost + float(end_cost.sum())), cells


def cheapest_path(lattice: Lattice, start, goal, weight: float) -> tuple[tuple[float, float], np.ndarray] | None:
    """The path minimising length + weight x cost from `start` to `goal` (an A* guided by the lattice
    length without obstacles), as ((length, cost), polyline), or None when the goal cannot be reached."""
    s, g, end_len, end_cost = _ends(lattice, start, goal)
    dist, came, _, _ = _search(lattice, s, g, weight, lattice.allowed, True)
    if not np.isfinite(dist[g]):
        return None
    totals, cells = _traced(lattice, came, s, g, end_len, end_cost)
    return totals, _polyline(lattice, cells, start, goal)


def supported_front(lattice: Lattice, start, goal, max_searches: int = 64) -> LatticeFront:
    """The supported (length, cost) points: the shortest and the cheapest paths, then, for each pair
    of neighbours on the hull found so far, the path minimising the weighted sum whose weight is that
    edge's normal; a new point strictly below the edge splits it (Aneja and Nair 1979). Each search is
    an A* towards the goal, so on a large map it settles the cells near the route, not the whole map.

    The edges wait on a stack; while the top one is searched, the search of the edge beneath it, which comes
    next once the top's own splits are done, runs ahead on a second thread (the search kernel releases the
    GIL) where there are two. A search depends on its edge alone and the edges are taken in the stack's order
    either way: the same points and paths, about twice as soon (a 256 x 256 map of rooms: 56 searches)."""
    s, g, end_len, end_cost = _ends(lattice, start, goal)
    searches, last_settled = 0, 0  # cells the latest search settled
    to_goal: tuple[np.ndarray, np.ndarray] | None = None  # the guide: None for the lattice length without obstacles
    free_cells = np.count_nonzero(~lattice.occupancy)
    work = _Workspace(lattice.width * lattice.height)

    def search(weight: float, work: _Workspace) -> tuple[tuple[tuple[float, float], list[int]], int]:
        """(the path minimising length + weight x cost, as ((length, cost), cells), no cells if none; the cells
        the search settled), in `work`, left clean for the next."""
        dist, came, settled, reached = _search(lattice, s, g, weight, lattice.allowed, True, to_goal, work)
        found = _traced(lattice, came, s, g, end_len, end_cost) if np.isfinite(dist[g]) else ((np.inf, np.inf), [])
        work.reset(reached)
        return found, settled

    def solve(weight: float) -> tuple[tuple[float, float], list[int]]:
        nonlocal searches, last_settled
        searches += 1
        found, last_settled = search(weight, work)
        return found

    def guide_if_spread(with_cost: bool) -> None:
        """Where the latest search settled more than GUIDE_SHARE of the free cells, guide the searches to come by
        each cell's exact lattice length to the goal, and `with_cost` its exact cost to the goal too (a search of
        the whole map each, over the reversed moves). Walls make the free length a poor guide (detours through
        doors); the cost, which the searches with more weight on it follow round obstacles, the length alone does
        not see. The cost is added only where the cheapest path's search spread, guided by the length: on a 1024 x
        1024 map of rooms it settles little so (the cheapest path is one of no cost) and the cost's whole-map
        search would be lost time; on a 256 x 256 map of rooms it settled most of the map, as the searches
        between the two did (1.77 M cells in 43 searches; 0.51 M guided by both, their own two searches counted)."""
        nonlocal to_goal
        if last_settled <= GUIDE_SHARE * free_cells:
            return
        back = lattice.reversed_allowed
        if to_goal is None:
            to_goal = (_length_to_go(lattice, g, back), np.zeros(0))
        if with_cost:
            to_goal = (to_goal[0], _cost_to_go(lattice, g, back))

    short = solve(1e-9)  # the shortest path, ties broken by cost
    if not short[1]:  # the goal cannot be reached on this lattice
        return LatticeFront(np.zeros((0, 2)), (), "supported", searches)
    guide_if_spread(with_cost=False)
    positive = lattice.cost_field[lattice.cost_field > 0]
    total_length = float(_STENCILS["length"].max()) * lattice.width * lattice.height
    cheap = solve(1e3 * total_length / max(float(positive.min(initial=1.0)), 1e-9))
    guide_if_spread(with_cost=True)  # fixed before the searches that may run ahead on a second thread
    points = {short[0]: short[1], cheap[0]: cheap[1]}
    pending = [(short[0], cheap[0])] if cheap[0][1] < short[0][1] else []

    def normal(edge) -> float:
        (a_length, a_cost), (b_length, b_cost) = edge
        return (b_length - a_length) / (a_cost - b_cost)

    ahead: dict = {}  # edge -> the Future of its search, run ahead on the second thread
    spare = _Workspace(lattice.width * lattice.height) if thread_count() >= 2 and pending else None
    pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="hybridplan-lattice") if spare is not None else None
    try:
        while pending and searches < max_searches:
            a, b = pending.pop()
            weight = normal((a, b))
            spare_free = all(f.done() for f in ahead.values())
            if pool is not None and spare_free and pending and pending[-1] not in ahead and searches + 1 < max_searches:
                ahead[pending[-1]] = pool.submit(search, normal(pending[-1]), spare)
            if (a, b) in ahead:
                searches += 1
                (value, cells), last_settled = ahead.pop((a, b)).result()
            else:
                value, cells = solve(weight)
            # strictly below the edge: a new supported point between a and b
            if value[0] + weight * value[1] < a[0] + weight * a[1] - 1e-9 * (1.0 + abs(a[0])):
                points.setdefault(value, cells)
                pending.extend([(a, value), (value, b)])
    finally:
        if pool is not None:
            pool.shutdown(wait=True)  # a search ahead still running writes in `spare`: let it end
    values = sorted(points)
    return LatticeFront(np.array(values, dtype=np.float64).reshape(-1, 2),
                        tuple(_polyline(lattice, points[v], start, goal) for v in values), "supported", searches)
