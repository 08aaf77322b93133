"""The lattice fronts against brute force: every simple path of 16-connected moves on small maps, each
move checked and costed by fine sampling alone (no project code), with the no-squeeze rule."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from hybridplan.io.scenario_file import scenario_from_dict
from hybridplan.model.grid import Grid
from hybridplan.seeding.lattice import MOVES, build_lattice, exact_front, supported_front
from hybridplan.seeding.lattice_seeds import reference_front


def _rows_to_occ(rows: list[str]) -> np.ndarray:
    return np.array([[c == "@" for c in row] for row in reversed(rows)], dtype=bool)


def _potential(occ: np.ndarray) -> np.ndarray:
    """The contract's field, by hand: 1 on obstacles, 0.15 per obstacle among the 8 neighbours."""
    h, w = occ.shape
    field = np.zeros((h, w))
    for j, i in itertools.product(range(h), range(w)):
        if occ[j, i]:
            field[j, i] = 1.0
            continue
        near = [(i + a, j + b) for a in (-1, 0, 1) for b in (-1, 0, 1) if (a, b) != (0, 0)]
        field[j, i] = 0.15 * sum(1 for x, y in near if 0 <= x < w and 0 <= y < h and occ[y, x])
    return field


def _brute_moves(occ: np.ndarray, field: np.ndarray, step: float = 1e-4):
    """Allowed moves {(cell, cell): (length, cost)} by fine sampling: a move is allowed if no sample
    lies in an obstacle cell and, for a diagonal, the two cells beside its corner are not both
    obstacles; its cost is the midpoint-rule integral of the field over the samples."""
    h, w = occ.shape
    moves = {}
    for j, i in itertools.product(range(h), range(w)):
        if occ[j, i]:
            continue
        for di, dj in MOVES:
            ni, nj = i + di, j + dj
            if not (0 <= ni < w and 0 <= nj < h) or occ[nj, ni]:
                continue
            if abs(di) == abs(dj) == 1 and occ[j, ni] and occ[nj, i]:
                continue
            a, b = np.array([i + 0.5, j + 0.5]), np.array([ni + 0.5, nj + 0.5])
            length = float(np.hypot(di, dj))
            n = int(np.ceil(length / step))
            n += n % 2  # no sample exactly at the middle: a diagonal's corner point visits no cell
            pts = a + ((np.arange(n) + 0.5) / n)[:, None] * (b - a)
            cells = np.floor(pts).astype(int)
            if occ[cells[:, 1], cells[:, 0]].any():
                continue
            moves[(j * w + i, nj * w + ni)] = (length, float(field[cells[:, 1], cells[:, 0]].sum() * length / n))
    return moves


def _brute_front(occ: np.ndarray, start: int, goal: int) -> np.ndarray:
    """The Pareto front of (length, potential) over every simple path from start to goal (a path with a
    cycle is longer and no cheaper, so it is never on the front)."""
    moves = _brute_moves(occ, _potential(occ))
    out: dict[int, list] = {}
    for (a, b), v in moves.items():
        out.setdefault(a, []).append((b, v))
    values = []

    def walk(cell, seen, length, cost):
        if cell == goal:
            values.append((length, cost))
            return
        for nxt, (dl, dc) in out.get(cell, []):
            if nxt not in seen:
                seen.add(nxt)
                walk(nxt, seen, length + dl, cost + dc)
                seen.remove(nxt)

    walk(start, {start}, 0.0, 0.0)
    values = np.array(values)
    keep = [k for k, v in enumerate(values)
            if not np.any((values[:, 0] <= v[0] + 1e-9) & (values[:, 1] <= v[1] + 1e-9)
                          & ((values[:, 0] < v[0] - 1e-9) | (values[:, 1] < v[1] - 1e-9)))]
    front = np.unique(np.round(values[keep], 6), axis=0)
    return front[np.argsort(front[:, 0])]


SMALL_MAPS = [
    (["..@.", ".@..", "...."], (0, 0), (3, 2)),
    (["...", ".@.", "..@", "..."], (0, 0), (2, 3)),
    (["..@", ".@.", "...", "@.."], (1, 0), (0, 3)),
    (["....", ".@@.", "...."], (0, 1), (3, 1)),
]


@pytest.mark.parametrize("rows,start,goal", SMALL_MAPS)
def test_exact_front_equals_brute_force(rows, start, goal):
    occ = _rows_to_occ(rows)
    grid = Grid(occ)
    w = occ.shape[1]
    expected = _brute_front(occ, start[1] * w + start[0], goal[1] * w + goal[0])
    lattice = build_lattice(grid, grid.potential)
    points = (start[0] + 0.5, start[1] + 0.5), (goal[0] + 0.5, goal[1] + 0.5)
    front = exact_front(lattice, *points)
    assert front.values.shape == expected.shape
    np.testing.assert_allclose(front.values, expected, atol=1e-3)
    # every path it returns is made of allowed moves and has the value it claims
    moves = _brute_moves(occ, _potential(occ))
    for path, value in zip(front.paths, front.values):
        cells = [int(j) * w + int(i) for i, j in np.floor(path)]
        steps = [moves[a, b] for a, b in zip(cells[:-1], cells[1:])]
        np.testing.assert_allclose(np.sum(steps, axis=0), value, atol=1e-3)
    # the reference front of the same task is the same front
    data = {"map": {"rows": rows}, "task": {"start": list(points[0]), "goal": list(points[1])}}
    np.testing.assert_allclose(reference_front(scenario_from_dict(data, "t", None)).values, expected, atol=1e-3)


def _squeezes(path: np.ndarray, occ: np.ndarray) -> bool:
    """Whether a diagonal step of the polyline passes through the corner of two opposite obstacle cells."""
    for a, b in zip(path[:-1], path[1:]):
        d = np.round(b - a).astype(int)
        if abs(d[0]) == abs(d[1]) == 1:
            i, j = np.floor(a).astype(int)
            if occ[j, i + d[0]] and occ[j + d[1], i]:
                return True
    return False


def test_no_move_squeezes_through_a_corner_pinch():
    # Start (1, 2) and goal (2, 1) are one diagonal step apart, through the pinch between the obstacle
    # cells (2, 2) and (1, 1); the route around them is three diagonal steps (each touching only one
    # obstacle's corner): 3 sqrt(2).
    rows = ["..@", ".@.", "..."]
    occ = _rows_to_occ(rows)
    grid = Grid(occ)
    lattice = build_lattice(grid, grid.potential)
    front = exact_front(lattice, (1.5, 2.5), (2.5, 1.5))
    assert front.values[0, 0] == pytest.approx(3.0 * np.sqrt(2.0))
    assert not any(_squeezes(p, occ) for p in front.paths)
    # and where the pinch is the only way through, there is no lattice path at all
    grid = Grid(_rows_to_occ([".@", "@."]))
    lattice = build_lattice(grid, grid.potential)
    assert len(exact_front(lattice, (0.5, 0.5), (1.5, 1.5)).values) == 0


def _turn(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> float:
    """The z component of (b - a) x (c - a): positive for a left turn."""
    return float((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))


def test_supported_front_is_the_lower_convex_hull_of_the_exact_front():
    rows = ["........", "..@@..@.", ".@....@.", "....@...", ".@@.....", "......@.", "........"]
    occ = _rows_to_occ(rows)
    grid = Grid(occ)
    lattice = build_lattice(grid, grid.potential)
    ends = (0.5, 0.5), (7.5, 6.5)
    exact = exact_front(lattice, *ends).values
    supported = supported_front(lattice, *ends).values
    # every supported point is an exact front point
    assert all(np.isclose(exact, v, atol=1e-9).all(axis=1).any() for v in supported)
    # and every vertex of the exact front's lower convex hull is found (monotone chain over the points)
    hull: list[np.ndarray] = []
    for p in exact:
        while len(hull) >= 2 and _turn(hull[-2], hull[-1], p) <= 1e-12:
            hull.pop()
        hull.append(p)
    assert len(hull) >= 2
    for v in hull:
        assert np.isclose(supported, v, atol=1e-9).all(axis=1).any()


@pytest.mark.parametrize("seed", [2, 3, 5])  # maps whose start and goal are joined, with fronts of 17-26 points
def test_known_points_leave_exactly_the_front_points_none_of_them_dominates(seed):
    # A replan prunes BOA* by its kept members' values: the result must be the whole front's points that
    # no known point dominates (checked on the whole front, computed without them), and only the search
    # work shrinks.
    rng = np.random.default_rng(seed)
    occ = rng.random((16, 20)) < 0.2
    occ[0, 0] = occ[15, 19] = False
    grid = Grid(occ)
    lattice = build_lattice(grid, grid.potential)
    ends = (0.5, 0.5), (19.5, 15.5)
    whole = exact_front(lattice, *ends)
    assert len(whole.values) >= 10
    # known points: front points made 1% better (dominating themselves and maybe neighbours), kept as they
    # are (dominating themselves, weakly) and 2% worse (dominating none)
    pick = whole.values[rng.choice(len(whole.values), 3, replace=False)]
    known = pick * np.array([[0.99], [1.0], [1.02]])
    pruned = exact_front(lattice, *ends, beyond=known)
    left = [v for v in whole.values if not any((k[0] <= v[0]) & (k[1] <= v[1]) for k in known)]
    assert len(left) < len(whole.values) and np.allclose(pruned.values, np.array(left).reshape(-1, 2), atol=1e-9)
    assert pruned.labels <= whole.labels


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("monotone", [False, True])
def test_the_lattices_moves_are_the_sampled_moves_and_the_objective_modules(seed, monotone):
    """Moves are checked and costed from a stencil when a search reaches them: every one must be the
    move fine sampling allows (with its length and cost), and the objective module's walk of the same
    segment must agree to rounding."""
    from hybridplan.model.cell_walk import integrate_field

    occ = np.random.default_rng(seed).random((7, 8)) < 0.3
    grid = Grid(occ)
    src, dst, length, cost = build_lattice(grid, grid.potential, monotone=monotone).moves()
    w = occ.shape[1]
    expected = {k: v for k, v in _brute_moves(occ, _potential(occ)).items()
                if not (monotone and k[1] % w < k[0] % w)}
    assert set(zip(src.tolist(), dst.tolist())) == set(expected)
    for a, b, move_length, move_cost in zip(src, dst, length, cost):
        np.testing.assert_allclose((move_length, move_cost), expected[(a, b)], atol=1e-3)
    segments = np.stack([np.column_stack([src % w, src // w]), np.column_stack([dst % w, dst // w])], axis=1) + 0.5
    walk_length, walk_cost, free = integrate_field(occ, grid.potential, segments.astype(np.float64))
    assert free.all()
    np.testing.assert_allclose(walk_length, length, rtol=1e-12)
    np.testing.assert_allclose(walk_cost, cost, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("seed", range(3))
def test_the_guided_weighted_searches_find_the_distances_dijkstra_finds(seed):
    """supported_front's A* is guided by the lattice length without obstacles or, on maps of detours, by each
    cell's exact lattice length and cost to the goal (length + weight x cost of them): both bounds no move
    breaks, so every weighted search must reach the goal at Dijkstra's own distance."""
    from hybridplan.seeding.lattice import _search

    rng = np.random.default_rng(seed)
    occ = rng.random((30, 40)) < 0.3
    occ[0, 0] = occ[29, 39] = False
    grid = Grid(occ)
    lattice = build_lattice(grid, grid.potential)
    s, g = lattice.cell((0.5, 0.5)), lattice.cell((39.5, 29.5))
    back = lattice.reversed_allowed
    to_length = _search(lattice, g, -1, 0.0, back)[0]
    to_cost = _search(lattice, g, -1, np.inf, back)[0]
    assert np.isfinite(to_length[s])  # these seeds' maps join start and goal
    for weight in (1e-9, 0.3, 2.0, 40.0, 1e6):
        plain = _search(lattice, s, -1, weight, lattice.allowed)[0]
        by_line, _, settled_line, _ = _search(lattice, s, g, weight, lattice.allowed, True)
        by_to_go, _, settled_to_go, _ = _search(lattice, s, g, weight, lattice.allowed, True, (to_length, to_cost))
        assert by_line[g] == pytest.approx(plain[g], rel=1e-12)
        assert by_to_go[g] == pytest.approx(plain[g], rel=1e-12)
        assert settled_to_go <= settled_line  # the tighter guide settles no more cells
        # the guide is a lower bound on every cell's own weighted distance to the goal, and with nearly no
        # weight on the cost nearly that distance (the length's alone)
        to_goal = _search(lattice, g, -1, weight, back)[0]
        reached = np.isfinite(to_goal)
        guide = to_length[reached] + weight * to_cost[reached]
        assert np.all(guide <= to_goal[reached] * (1 + 1e-12) + 1e-12)
        if weight == 1e-9:
            assert guide == pytest.approx(to_goal[reached], rel=1e-9)


def test_the_free_lattice_length_is_the_shortest_lattice_path_on_an_empty_map():
    """The A* guide `_free_length` is the exact lattice length without obstacles (Dijkstra over the 16 moves,
    from the centre of an empty 41 x 41 map to every cell), never below the straight line."""
    from hybridplan.seeding.lattice import _free_length, _search

    side = 41
    lattice = build_lattice(Grid(np.zeros((side, side), dtype=bool)), np.zeros((side, side)))
    centre = lattice.cell((20.5, 20.5))
    dist = _search(lattice, centre, -1, 0.0, lattice.allowed)[0].reshape(side, side)
    for j, i in itertools.product(range(side), range(side)):
        assert _free_length(i - 20, j - 20) == pytest.approx(dist[j, i], rel=1e-12, abs=1e-12)
        assert _free_length(i - 20, j - 20) >= np.hypot(i - 20, j - 20) - 1e-12


@pytest.mark.parametrize("seed", range(2))
def test_searches_sharing_a_workspace_find_what_searches_with_new_arrays_find(seed):
    """supported_front runs its searches in one workspace, resetting the cells each reached: each search must
    return the distances and predecessors of a search in new arrays, and leave the workspace clean."""
    from hybridplan.seeding.lattice import _search, _Workspace

    rng = np.random.default_rng(10 + seed)
    occ = rng.random((30, 40)) < 0.3
    occ[0, 0] = occ[29, 39] = False
    grid = Grid(occ)
    lattice = build_lattice(grid, grid.potential)
    s, g = lattice.cell((0.5, 0.5)), lattice.cell((39.5, 29.5))
    work = _Workspace(lattice.width * lattice.height)
    for weight in (1e-9, 2.0, 40.0, 0.3):
        fresh_dist, fresh_came, fresh_settled, _ = _search(lattice, s, g, weight, lattice.allowed, True)
        dist, came, settled, reached = _search(lattice, s, g, weight, lattice.allowed, True, None, work)
        np.testing.assert_array_equal(dist, fresh_dist)
        np.testing.assert_array_equal(came, fresh_came)
        assert settled == fresh_settled
        np.testing.assert_array_equal(np.sort(reached), np.flatnonzero(np.isfinite(fresh_dist)))
        work.reset(reached)
        assert np.all(work.dist == np.inf) and np.all(work.came == -1) and not work.done.any()


@pytest.mark.parametrize("max_searches", [64, 7])
def test_the_supported_front_with_searches_run_ahead_is_the_one_searched_in_turn(monkeypatch, max_searches):
    """supported_front searches the edge beneath the stack's top on a second thread while the top is searched:
    the same points, the same paths, the same count of searches as on one thread, with the search cap reached
    (7) or not (64)."""
    from hybridplan.seeding import lattice as lattice_module

    rng = np.random.default_rng(7)
    occ = rng.random((40, 60)) < 0.25
    occ[:2, :2] = occ[-2:, -2:] = False
    grid = Grid(occ)
    lattice = build_lattice(grid, grid.potential)
    ends = (0.5, 0.5), (59.5, 39.5)
    fronts = {}
    for threads in (1, 2):
        monkeypatch.setattr(lattice_module, "thread_count", lambda threads=threads: threads)
        fronts[threads] = supported_front(lattice, *ends, max_searches)
    one, two = fronts[1], fronts[2]
    assert one.labels == 7 if max_searches == 7 else 8 < one.labels < 64  # the premise: the cap reached, or not
    assert two.labels == one.labels
    np.testing.assert_array_equal(two.values, one.values)
    assert len(two.paths) == len(one.paths) and all(np.array_equal(a, b) for a, b in zip(two.paths, one.paths))


def _rooms(side: int, room: int, door: int) -> np.ndarray:
    """(side, side) bool: walls one cell thick every `room` cells, a door of `door` cells in each wall of each
    room, placed off its middle by a fixed pattern."""
    occ = np.zeros((side, side), dtype=bool)
    for k in range(room, side, room):
        occ[k, :] = occ[:, k] = True
    for a in range(0, side, room):
        for b in range(room, side, room):
            at = a + 1 + (3 * (a // room) + b // room) % max(room - door - 1, 1)
            occ[b, at:at + door] = False  # a door in the horizontal wall at row b
            occ[at:at + door, b] = False  # and in the vertical wall at column b
    return occ


def test_the_guide_by_length_and_cost_to_go_finds_the_unguided_points_settling_less(monkeypatch):
    """On a map of rooms, where the searches spread through the doors, supported_front guides them by each cell's
    exact length and cost to the goal: the same supported points as searches guided by the free lattice length
    alone (GUIDE_SHARE beyond any share), in fewer settled cells, the guide's own two searches of the whole map
    counted."""
    from hybridplan.seeding import lattice as lattice_module

    grid = Grid(_rooms(48, 8, 2))
    lattice = build_lattice(grid, grid.potential)
    ends = (1.5, 1.5), (46.5, 46.5)
    settled, costs_to_go = [0], []
    real_search, real_cost_to_go = lattice_module._search, lattice_module._cost_to_go

    def counted(*args, **kwargs):
        found = real_search(*args, **kwargs)
        settled[0] += found[2]
        return found

    def recorded(*args):
        costs_to_go.append(args)
        return real_cost_to_go(*args)

    monkeypatch.setattr(lattice_module, "_search", counted)
    monkeypatch.setattr(lattice_module, "_cost_to_go", recorded)
    fronts, work, default = {}, {}, lattice_module.GUIDE_SHARE
    for share in (default, np.inf):
        monkeypatch.setattr(lattice_module, "GUIDE_SHARE", share)
        settled[0] = 0
        fronts[share] = supported_front(lattice, *ends)
        work[share] = settled[0]
    assert len(costs_to_go) == 1  # the premise: the guided run built the cost to go
    guided, unguided = fronts[default], fronts[np.inf]
    assert len(guided.values) >= 10
    np.testing.assert_allclose(guided.values, unguided.values, rtol=1e-12, atol=1e-9)
    assert work[default] < 0.6 * work[np.inf]
