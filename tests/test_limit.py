"""The exact length-clearance limit (hybridplan/seeding/limit.py): hand-worked shortest paths that keep a
level, a bracket by polygons computed independently with shapely, and the seeding source built from it."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import shapely
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from hybridplan.io.maps import load_map
from hybridplan.model.grid import Grid
from hybridplan.seeding import limit as limit_module
from hybridplan.seeding.limit import (
    convex_corners,
    limit_plans,
    shortest_keeping,
    widest_level,
)

DATA = Path(__file__).resolve().parent / "data"


def _grid(rows: list[str]) -> Grid:
    """A Grid of text rows, the top row first ('@' an obstacle)."""
    return Grid(np.array([[c == "@" for c in row] for row in rows[::-1]], dtype=bool))


def _two_squares() -> Grid:
    """A 10 x 12 map with two obstacle cells, [4, 5] x [2, 3] and [4, 5] x [5, 6]: a gap two cells wide
    between them, one to the map's edge below, six above."""
    rows = ["." * 10] * 12
    rows = [list(r) for r in rows]
    for j in (2, 5):
        rows[11 - j][4] = "@"
    return _grid(["".join(r) for r in rows])


def test_two_squares_by_hand():
    grid = _two_squares()
    start, goal = (2.5, 4.0), (6.5, 4.0)
    # Below 1, the straight line between the squares keeps the level (1 from both, for x in [4, 5]).
    for relaxed in (False, True):
        assert shortest_keeping(grid, start, goal, 0.9, relaxed=relaxed).length == pytest.approx(4.0, abs=1e-6)
    # At 1.5 the gap (2 wide) and the way below (2 to the edge) are shut: over the upper square. From the
    # start straight up to (2.5, 6) (tangent to the circle of 1.5 about its corner (4, 6), length 2), a
    # quarter circle to (4, 7.5), along the grown top edge to (5, 7.5), and the mirror image down to the
    # goal: 2 x (2 + 1.5 pi / 2) + 1.
    path = shortest_keeping(grid, start, goal, 1.5)
    assert path.length == pytest.approx(5.0 + 1.5 * math.pi, abs=1e-6)
    assert shortest_keeping(grid, start, goal, 1.5, relaxed=True).length == pytest.approx(5.0 + 1.5 * math.pi, abs=1e-6)
    assert path.polyline[:, 1].max() == pytest.approx(7.5, abs=1e-6)
    # The path as written keeps the level (its arcs' chords lie within 1.5 (1 - cos(pi / 64)) of them).
    squares = shapely.union_all([shapely.box(4, 2, 5, 3), shapely.box(4, 5, 5, 6)])
    assert shapely.distance(shapely.linestrings(path.polyline), squares) >= 1.5 * math.cos(math.pi / 64) - 1e-9
    # No path keeps more than the ends do: each is sqrt(1.5^2 + 1) from two squares' corners.
    lo, hi = widest_level(grid, start, goal)
    assert hi == pytest.approx(math.sqrt(3.25)) and lo == pytest.approx(hi, rel=2e-5)
    assert shortest_keeping(grid, start, goal, hi + 1e-3) is None


def test_one_square_by_hand():
    """Round one obstacle cell [4, 5]^2 from (2, 4.5) to (7, 4.5) keeping 0.5: a tangent of length 2 from the
    start to the circle of 0.5 about the corner (4, 4), an arc of pi / 2 + atan(1 / 4) - acos(1 / sqrt(17))
    radians to the grown bottom edge, along it, and the same to the goal."""
    grid = _grid(["." * 10] * 5 + ["....@....."] + ["." * 10] * 4)
    arc = 0.5 * (math.pi / 2 + math.atan(0.25) - math.acos(1.0 / math.sqrt(17.0)))
    path = shortest_keeping(grid, (2.0, 4.5), (7.0, 4.5), 0.5)
    assert path.length == pytest.approx(2 * (2.0 + arc) + 1.0, abs=1e-6)


def _polygon_bracket(occ: np.ndarray, start, goal, level: float, q: int = 8) -> tuple[float, float]:
    """Independently of limit.py: the shortest path that keeps `level` from the obstacle squares and the
    map's edge, bracketed on visibility graphs of polygons (benchmarks/disc_shortest.py's argument): nodes on
    every convex corner's arc (q + 1, across its outward quarter), edges kept where shapely finds them at
    least level cos(pi / 4q) from every square (a lower bound: the inscribed polygons' domain holds the true
    one), or nodes just outside the arcs and edges keeping the level (an upper bound: a path that keeps it)."""
    h, w = occ.shape
    jj, ii = np.nonzero(occ)
    squares = shapely.union_all(shapely.box(ii, jj, ii + 1.0, jj + 1.0))
    theta = 0.5 * math.pi / q
    bounds = []
    for upper in (False, True):
        radius = level / math.cos(theta / 2) * (1 + 1e-9) if upper else level
        keep = level if upper else level * math.cos(theta / 2) * (1 - 1e-9)
        nodes = [start, goal]
        for x, y, sx, sy, _ in convex_corners(occ):
            a = math.atan2(sy, sx) - math.pi / 4
            angles = a + theta * np.arange(q + 1)
            nodes += list(zip(x + radius * np.cos(angles), y + radius * np.sin(angles)))
        nodes = np.array(nodes)
        inside = (nodes[:, 0] >= keep) & (nodes[:, 0] <= w - keep) & (nodes[:, 1] >= keep) & (nodes[:, 1] <= h - keep)
        inside &= shapely.distance(shapely.points(nodes), squares) >= keep
        inside[:2] = True
        nodes = nodes[inside]
        i, j = np.triu_indices(len(nodes), k=1)
        lines = shapely.linestrings(np.stack([nodes[i], nodes[j]], axis=1))
        ok = shapely.distance(lines, squares) >= keep
        ok &= np.minimum(nodes[i], nodes[j]).min(axis=1) >= keep
        ok &= (w - np.maximum(nodes[i, 0], nodes[j, 0]) >= keep) & (h - np.maximum(nodes[i, 1], nodes[j, 1]) >= keep)
        lengths = np.linalg.norm(nodes[i] - nodes[j], axis=1)
        graph = coo_matrix((lengths[ok], (i[ok], j[ok])), shape=(len(nodes), len(nodes))).tocsr()
        bounds.append(float(dijkstra(graph, directed=False, indices=0)[1]))
    return bounds[0], bounds[1]


def test_the_tangent_graph_lies_inside_an_independent_polygon_bracket():
    """On a corner of a Moving AI random map, at three levels: the relaxed tangent graph's length is at least
    the inscribed polygons' and the upper one's at most the circumscribed polygons' (each the true shortest
    length to within the tolerance), and the two tangent graphs agree to 1e-5."""
    occ = load_map(DATA / "movingai" / "random-32-32-20.map").occupancy[:14, :14]
    grid = Grid(occ)
    start, goal = (2.5, 0.5), (12.5, 13.5)
    assert grid.connected(start, goal)
    for level in (0.1, 0.3, 0.45):
        low, up = _polygon_bracket(occ, start, goal, level)
        relaxed = shortest_keeping(grid, start, goal, level, relaxed=True)
        exact = shortest_keeping(grid, start, goal, level)
        assert low - 1e-9 <= relaxed.length <= exact.length <= up + 1e-9
        assert exact.length - relaxed.length < 1e-5
        assert up - low < 0.01 * low  # the bracket is tight enough to mean something


def test_limit_plans_levels_lengths_and_their_paths():
    """The source's levels climb from just above R to the widest, their lengths never fall, every path keeps
    its level (shapely, as written), and measuring only the corner pairs a lower level joined gives the
    lengths measuring every pair does."""
    occ = load_map(DATA / "movingai" / "room-32-32-4.map").occupancy
    grid = Grid(occ)
    start, goal = (2.5, 0.5), (19.5, 24.5)
    plans = limit_plans(grid, start, goal)
    assert not plans.why and len(plans.levels) == limit_module.LIMIT_LEVELS + 1
    assert np.all(np.diff(plans.levels) > 0) and plans.levels[-1] == pytest.approx(plans.widest[0])
    assert np.all(np.diff(plans.lengths) >= -1e-9)
    jj, ii = np.nonzero(occ)
    squares = shapely.union_all(shapely.box(ii, jj, ii + 1.0, jj + 1.0))
    corners = convex_corners(occ)
    for level, length, polyline in zip(plans.levels, plans.lengths, plans.polylines):
        assert shapely.distance(shapely.linestrings(polyline), squares) >= level * math.cos(math.pi / 64) - 1e-9
        assert polyline[0] == pytest.approx(start) and polyline[-1] == pytest.approx(goal)
        assert length == pytest.approx(shortest_keeping(grid, start, goal, level, corners=corners).length, abs=1e-9)


def test_too_many_corners_say_so_and_leave_no_plans(monkeypatch):
    monkeypatch.setattr(limit_module, "MAX_CORNERS", 10)
    occ = load_map(DATA / "movingai" / "random-32-32-20.map").occupancy
    plans = limit_plans(Grid(occ), (3.5, 0.5), (25.5, 23.5))
    assert len(plans.polylines) == 0 and "corners keep the level" in plans.why
