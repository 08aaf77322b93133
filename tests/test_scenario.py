"""Scenario files, validation, and the facts of the built-in paper cases."""

from __future__ import annotations

from collections import deque

import numpy as np
import pytest

from hybridplan.errors import InputError
from hybridplan.io.builtins import builtin_names
from hybridplan.io.scenario_file import load_scenario

GOOD = """
name = "t"
[map]
rows = ["....", ".@..", "...."]
[task]
start = [0.5, 0.5]
goal = [3.5, 2.5]
"""


def write(tmp_path, text):
    path = tmp_path / "s.toml"
    path.write_text(text)
    return path


def test_a_small_inline_scenario_loads_with_defaults(tmp_path):
    s = load_scenario(write(tmp_path, GOOD))
    assert (s.width, s.height, s.grid.obstacle_count) == (4, 3, 1)
    assert s.safety == "potential" and s.kind == "bspline" and s.control_points == "auto"
    assert not s.monotone  # a task that does not say monotone is not
    assert (s.pop_size, s.generations) == (100, 500)


@pytest.mark.parametrize("edit, fragment", [
    ("colour = 1\n" + GOOD, "unknown key 'colour'"),
    (GOOD + "[objectives]\nsafety = 'fear'\n", "objectives.safety"),
    (GOOD + "[objectives]\nsafty = 'potential'\n", "unknown key 'objectives.safty'"),
    (GOOD + "[nsga2]\npop_size = 2\n", "nsga2.pop_size"),
    (GOOD + "[nsga2]\ngenerations = 0\n", "nsga2.generations"),
    (GOOD + "[nsga2]\ngenerations = 'ten'\n", "nsga2.generations"),
    (GOOD + "[representation]\ncontrol_points = 0\n", "representation.control_points"),
    (GOOD + "[representation]\nkind = 'nurbs'\n", "representation.kind"),
    (GOOD + "[objectives]\nneighbour_potential = -1\n", "objectives.neighbour_potential"),
    (GOOD.replace("goal = [3.5, 2.5]", "goal = [9.5, 2.5]"), "outside the map"),
    (GOOD.replace("goal = [3.5, 2.5]", "goal = [1.5, 1.5]"), "obstacle cell"),
    (GOOD.replace("goal = [3.5, 2.5]", "goal = [0.5, 0.5]"), "equals the start"),
    (GOOD.replace("goal = [3.5, 2.5]\n", ""), "'task.goal' is missing"),
    (GOOD.replace('rows = ["....", ".@..", "...."]', 'rows = ["..@.", "@@@.", "...."]').replace(
        "start = [0.5, 0.5]", "start = [0.5, 2.5]"), "cannot be reached"),
    ("", "empty"),
    ("this is = not toml [", "not valid TOML"),
    ("[map]\nfile = 'nothing.map'\n[task]\nstart=[0.5,0.5]\ngoal=[1.5,0.5]\n", "not found"),
])
def test_bad_scenarios_name_file_key_and_what_is_allowed(tmp_path, edit, fragment):
    with pytest.raises(InputError) as err:
        load_scenario(write(tmp_path, edit))
    message = str(err.value)
    assert fragment in message
    assert "s.toml" in message or "nothing.map" in message
    assert "\n" not in message


def test_builtin_cases_have_the_papers_facts():
    facts = {  # name: (width, height, obstacles or None, safety, kind, free points, monotone, pop, generations)
        "case_a": (16, 16, 88, "potential", "ppspline", 4, True, 60, 200),
        "case_b": (64, 64, 388, "potential", "bspline", 8, True, 100, 500),
        "case_c": (32, 32, 245, "hindrance", "bspline", 5, True, 200, 300),
        "case_d": (32, 32, None, "visibility", "bspline", 5, True, 200, 300),
        "case_e": (64, 64, 887, "potential", "bspline", 8, False, 200, 500),
        "case_e_clutter": (64, 64, 887, "potential", "bspline", 8, False, 200, 500),
    }
    assert set(facts) <= set(builtin_names())
    for name, (w, h, obstacles, safety, kind, n, mono, pop, gens) in facts.items():
        s = load_scenario(name)
        assert (s.width, s.height, s.safety, s.kind, s.control_points, s.monotone, s.pop_size, s.generations) == \
            (w, h, safety, kind, n, mono, pop, gens), name
        if obstacles is not None:
            assert s.grid.obstacle_count == obstacles, name
        assert s.description


def _monotone_reachable(occ: np.ndarray, start: tuple[int, int], goal: tuple[int, int], axis: int, sign: int) -> bool:
    """Is there a cell path from start to goal whose coordinate on `axis` never moves against `sign`?

    Moves go to any of the 8 neighbours, diagonal ones even between two obstacles (a continuous path
    may touch a corner), so 'no' here means no monotone continuous path exists at all.
    """
    h, w = occ.shape
    seen = {start}
    todo = deque([start])
    while todo:
        i, j = todo.popleft()
        if (i, j) == goal:
            return True
        for di in (-1, 0, 1):
            for dj in (-1, 0, 1):
                step = (di, dj)[axis]
                if (di, dj) == (0, 0) or step * sign < 0:
                    continue
                ni, nj = i + di, j + dj
                if 0 <= ni < w and 0 <= nj < h and not occ[nj, ni] and (ni, nj) not in seen:
                    seen.add((ni, nj))
                    todo.append((ni, nj))
    return False


@pytest.mark.parametrize("name", ["case_e", "case_e_clutter"])
def test_case_e_has_a_path_but_no_x_monotone_and_no_y_monotone_one(name):
    s = load_scenario(name)
    occ = s.grid.occupancy
    start, goal = s.grid.cell_of(s.start), s.grid.cell_of(s.goal)
    assert s.grid.connected(s.start, s.goal)
    for axis in (0, 1):
        for sign in (1, -1):
            assert not _monotone_reachable(occ, start, goal, axis, sign), (axis, sign)
    # The same search finds monotone paths where they exist, so its 'no' means something.
    b = load_scenario("case_b")
    assert _monotone_reachable(b.grid.occupancy, b.grid.cell_of(b.start), b.grid.cell_of(b.goal), 0, 1)


def test_case_c_has_a_one_cell_gap_on_the_diagonal():
    occ = load_scenario("case_c").grid.occupancy
    assert not occ[15, 15]
    assert occ[15, 14] and occ[15, 16]  # blocks on both sides of the gap cell in its row
