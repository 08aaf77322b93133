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
    turning_corners,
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


def test_one_square_turning_no_tighter_than_rho_by_hand():
    """The same square at level 0.2, turning no tighter than rho = 0.8: the bottom corners' circles of 0.8
    sit a = (0.8 - 0.2) / sqrt 2 into the cell along its diagonals, at (4 + a, 4 + a) and (5 - a, 4 + a). A
    tangent from the start to the first, its arc to its lowest point, the straight line y = 4 + a - 0.8
    between the two lowest points (1 - 2a long, 0.8 - a = 0.38 below the cell), and the mirror image."""
    grid = _grid(["." * 10] * 5 + ["....@....."] + ["." * 10] * 4)
    level, rho = 0.2, 0.8
    a = (rho - level) / math.sqrt(2.0)
    dx, dy = 2.0 - (4.0 + a), 4.5 - (4.0 + a)  # the start from the first circle's centre
    d = math.hypot(dx, dy)
    tangent_angle = math.atan2(dy, dx) + math.acos(rho / d)  # the lower tangent point, past pi
    arc = rho * (1.5 * math.pi - tangent_angle)
    path = shortest_keeping(grid, (2.0, 4.5), (7.0, 4.5), level, turning_radius=rho)
    assert path.length == pytest.approx(2 * (math.sqrt(d * d - rho * rho) + arc) + 1.0 - 2 * a, abs=1e-6)
    assert path.polyline[:, 1].min() == pytest.approx(4.0 + a - rho, abs=1e-6)
    # the circles hold the corners' circles of the level, touching them on the diagonals
    corners = turning_corners(convex_corners(grid.occupancy), level, rho)
    assert np.all(corners[:, 4] == -1)
    original = convex_corners(grid.occupancy)
    assert np.allclose(np.hypot(*(corners[:, :2] - original[:, :2]).T), rho - level)


def _turns_no_tighter(polyline: np.ndarray, rho: float) -> bool:
    """Whether the polyline's heading turns at most its length / rho at every vertex, against half the
    adjacent pieces' length (a written arc of radius rho, chords pi / 32 apart, turns 1 + 4e-4 times that).
    Not test_curvature's Menger curvature: three points of a path that runs up a segment and back are nearly
    in line, so a cusp has almost none."""
    pieces = np.diff(polyline, axis=0)
    lengths = np.hypot(pieces[:, 0], pieces[:, 1])
    heading = np.arctan2(pieces[:, 1], pieces[:, 0])
    turn = np.abs(np.mod(np.diff(heading) + np.pi, 2 * np.pi) - np.pi)
    return bool(np.all(turn <= 0.5 * (lengths[:-1] + lengths[1:]) / rho * (1 + 1e-3) + 1e-12))


def test_turning_limit_paths_keep_their_level_and_turn_no_tighter():
    """On a Moving AI random map: at levels below rho the turning graph's paths keep the level (shapely,
    as written: chords within rho (1 - cos(pi / 64)) of the arcs), turn no tighter than rho, and are at
    least the relaxed graph's lower bound, and longer than the plain limit's path (whose arcs are tighter)
    by little; at and above rho the two graphs' paths are the same."""
    occ = load_map(DATA / "movingai" / "random-32-32-20.map").occupancy
    grid = Grid(occ)
    start, goal = (3.5, 0.5), (25.5, 23.5)
    jj, ii = np.nonzero(occ)
    squares = shapely.union_all(shapely.box(ii, jj, ii + 1.0, jj + 1.0))
    rho = 0.55
    chord = rho * (1.0 - math.cos(limit_module.ARC_STEP / 2))
    for level in (0.05, 0.2, 0.35):
        path = shortest_keeping(grid, start, goal, level, turning_radius=rho)
        plain = shortest_keeping(grid, start, goal, level)
        low = shortest_keeping(grid, start, goal, level, relaxed=True)
        assert shapely.distance(shapely.linestrings(path.polyline), squares) >= level - chord - 1e-9
        assert _turns_no_tighter(path.polyline, rho) and not _turns_no_tighter(plain.polyline, rho)
        assert low.length - 1e-9 <= plain.length < path.length < 1.01 * plain.length
    assert shortest_keeping(grid, start, goal, 0.3, turning_radius=0.3 - 1e-9).length == pytest.approx(
        shortest_keeping(grid, start, goal, 0.3).length, abs=1e-12)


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
    assert not plans.why and len(plans.levels) == limit_module.LIMIT_LEVELS + 1 + (plans.levels[0] ==
                                                                                 limit_module.SHORT_LEVEL)
    assert np.all(np.diff(plans.levels) > 0) and plans.levels[-1] == pytest.approx(plans.widest[0])
    assert np.all(np.diff(plans.lengths) >= -1e-9)
    jj, ii = np.nonzero(occ)
    squares = shapely.union_all(shapely.box(ii, jj, ii + 1.0, jj + 1.0))
    corners = convex_corners(occ)
    for level, length, polyline in zip(plans.levels, plans.lengths, plans.polylines):
        assert shapely.distance(shapely.linestrings(polyline), squares) >= level * math.cos(math.pi / 64) - 1e-9
        assert polyline[0] == pytest.approx(start) and polyline[-1] == pytest.approx(goal)
        assert length == pytest.approx(shortest_keeping(grid, start, goal, level, corners=corners).length, abs=1e-9)


def test_limit_plans_under_a_turning_bound():
    """With a turning radius the source's paths still keep their levels (shapely, as written), the turning
    graph's paths turn no tighter than it, the widest level's plain path is kept for sizing (the plain
    limit's path there), and the levels the bisection adds lie between the evenly spread ones' top two."""
    occ = load_map(DATA / "movingai" / "room-32-32-4.map").occupancy
    grid = Grid(occ)
    start, goal = (2.5, 0.5), (19.5, 24.5)
    rho = 0.51
    plain = limit_plans(grid, start, goal)
    plans = limit_plans(grid, start, goal, turning_radius=rho)
    assert plans.widest == plain.widest and plans.turning_radius == rho
    assert np.all(np.diff(plans.levels) > 0) and plans.levels[-1] == pytest.approx(plain.levels[-1])
    assert set(np.round(plain.levels, 12)) <= set(np.round(plans.levels, 12))
    added = sorted(set(np.round(plans.levels, 12)) - set(np.round(plain.levels, 12)))
    assert all(plain.levels[-2] < c < plain.levels[-1] for c in added)
    jj, ii = np.nonzero(occ)
    squares = shapely.union_all(shapely.box(ii, jj, ii + 1.0, jj + 1.0))
    chord = rho * (1.0 - math.cos(limit_module.ARC_STEP / 2))
    for level, polyline in zip(plans.levels, plans.polylines):
        assert shapely.distance(shapely.linestrings(polyline), squares) >= level - chord - 1e-9
    turning = sum(_turns_no_tighter(p, rho) for p in plans.polylines)
    assert turning >= plans.turned >= len(plain.levels) - 1  # all but perhaps the widest level's
    assert np.array_equal(plans.plain_widest, plain.polylines[-1])
    # each level's path is no shorter than the plain limit's there (a lower bound on any path keeping it)
    for level, length in zip(plans.levels, plans.lengths):
        assert length >= shortest_keeping(grid, start, goal, level, relaxed=True).length - 1e-9


def test_too_many_corners_say_so_and_leave_no_plans(monkeypatch):
    monkeypatch.setattr(limit_module, "MAX_CORNERS", 10)
    occ = load_map(DATA / "movingai" / "random-32-32-20.map").occupancy
    plans = limit_plans(Grid(occ), (3.5, 0.5), (25.5, 23.5))
    assert len(plans.polylines) == 0 and "corners keep the level" in plans.why


def test_a_wide_map_gets_the_shortest_paths_level_just_above_the_radius():
    """Where the lowest evenly spread level is more than 2 SHORT_LEVEL above R, limit_plans adds one at
    SHORT_LEVEL: its path keeps it (shapely), is no longer than the next level's, and is within the relaxed
    graph's lower bound of the Euclidean shortest path plus what keeping 0.05 from a block's corners costs."""
    occ = np.zeros((12, 24), dtype=bool)
    occ[4:8, 10:14] = True  # a 4 x 4 block between start and goal
    grid = Grid(occ)
    start, goal = (4.0, 6.0), (20.0, 6.0)  # the widest level is 2 (the gaps beside the block are 4 cells)
    radius = 0.1
    plans = limit_plans(grid, start, goal, radius)
    assert plans.widest[0] == pytest.approx(2.0, abs=0.02)  # bisection: a level kept, within its steps
    assert plans.levels[1] > radius + 2 * limit_module.SHORT_LEVEL  # the premise: the evenly spread lowest
    assert plans.levels[0] == pytest.approx(radius + limit_module.SHORT_LEVEL)
    assert len(plans.levels) == limit_module.LIMIT_LEVELS + 2 and plans.lengths[0] <= plans.lengths[1] + 1e-9
    squares = shapely.box(10, 4, 14, 8)
    assert shapely.distance(shapely.linestrings(plans.polylines[0]), squares) >= plans.levels[0] * \
        math.cos(math.pi / 64) - 1e-9
    shortest = shortest_keeping(grid, start, goal, radius + limit_module.CANDIDATE_LEVEL, relaxed=True).length
    assert shortest <= plans.lengths[0] <= shortest + 0.1
