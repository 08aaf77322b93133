"""`hybridplan.Planner`, the planner that stays warm: its windowed updates of the fields, the near-obstacle
lists and the lattice's barred moves against those of the changed map computed from scratch (bit for bit),
its replan against the one-shot `hybridplan.replan` of the same change, and a loop of changes, every front
checked on its own map independently (fine sampling of the written paths, and exact distances from them
to the obstacle cells for the vehicle's radius)."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import independent_crossings

import hybridplan
from hybridplan.errors import InputError
from hybridplan.model.field_update import changed_grid, updated_transform
from hybridplan.model.grid import FieldConstants, Grid
from hybridplan.seeding.lattice import barred_moves, carry_barred_moves

FIELDS = ("centre_distance", "free_distance", "obstacle_neighbours", "potential", "signed_distance")


RADII = (0.4, 2.3)  # the vehicle radii whose near-obstacle lists and barred lattice moves are compared


def _fields(grid: Grid) -> None:
    for name in FIELDS:
        getattr(grid, name)
    for radius in RADII:
        grid.near_obstacles(radius)
        barred_moves(grid, radius)


@pytest.mark.parametrize("model", ["paper", "inflation"])
def test_the_windowed_fields_equal_the_changed_maps_own_bit_for_bit(model):
    constants = (FieldConstants(potential_model="inflation", inflation_radius=4.0, cost_scaling_factor=0.7)
                 if model == "inflation" else FieldConstants())
    rng = np.random.default_rng(11)
    windows = 0
    for trial in range(60):
        h, w = (int(v) for v in rng.integers(3, 70, 2))
        occ = rng.random((h, w)) < rng.uniform(0.02, 0.45)
        old = Grid(occ, constants)
        _fields(old)
        new = occ.copy()
        j, i = int(rng.integers(0, h)), int(rng.integers(0, w))
        a, b = (int(v) for v in rng.integers(1, 7, 2))
        new[j:j + a, i:i + b] = bool(trial % 2)  # a block added, or one cleared
        if trial % 5 == 0:
            new[rng.random((h, w)) < 0.01] ^= True  # and scattered cells both ways
        updated = changed_grid(old, new)
        carry_barred_moves(old, updated)
        windows += all(name in updated.__dict__ for name in FIELDS)
        scratch = Grid(new, constants)
        for name in FIELDS:
            got, want = getattr(updated, name), getattr(scratch, name)
            assert got.dtype == want.dtype and got.tobytes() == want.tobytes(), (trial, name)
        for radius in RADII:
            assert radius in updated.__dict__["_near_obstacles"] and radius in updated.__dict__["_barred_moves"]
            for got, want in zip(updated.near_obstacles(radius), scratch.near_obstacles(radius)):
                assert np.array_equal(got, want), (trial, radius)
            assert np.array_equal(barred_moves(updated, radius), barred_moves(scratch, radius)), (trial, radius)
    assert windows >= 50  # nearly every case went through the windows, not a recomputation


def test_a_transforms_window_leaves_the_cells_far_from_the_change_alone():
    """A cell nearer its obstacle than the change keeps its old value: a stale value there (here, one made
    wrong on purpose) stays, so the window did not recompute it; near the change the values are the map's."""
    from scipy import ndimage

    occ = np.zeros((60, 80), dtype=bool)
    occ[::6, ::7] = True  # obstacles everywhere: every distance is small
    old = ndimage.distance_transform_edt(~occ)
    stale = old.copy()
    stale[5, 5] += 0.25  # far from the change
    new = occ.copy()
    new[40:43, 60:63] = True
    changed = occ != new
    got = updated_transform(stale, new, changed)
    assert got[5, 5] == stale[5, 5]
    want = ndimage.distance_transform_edt(~new)
    assert np.array_equal(got[30:55, 50:75], want[30:55, 50:75])


SMALL = {"representation": {"monotone": False, "control_points": 6}, "nsga2": {"pop_size": 16, "generations": 12}}


def _occupancy() -> np.ndarray:
    occ = np.zeros((24, 36), dtype=bool)
    occ[6:18, 14:20] = True
    occ[0:4, 26:28] = True
    return occ


def _independently_feasible(front, occupancy: np.ndarray, radius: float) -> bool:
    """Every written path crosses no obstacle cell (sampled every 0.002 cell) and keeps `radius` from every
    obstacle square (exact point-to-square distances at its vertices and chord midpoints)."""
    cells = np.argwhere(occupancy)  # (j, i)
    for s in front.solutions:
        if not s.feasible or independent_crossings(s.path, occupancy):
            return False
        points = np.vstack([s.path, 0.5 * (s.path[1:] + s.path[:-1])])
        i, j = cells[None, :, 1], cells[None, :, 0]
        dx = np.maximum(np.maximum(i - points[:, None, 0], 0.0), points[:, None, 0] - i - 1)
        dy = np.maximum(np.maximum(j - points[:, None, 1], 0.0), points[:, None, 1] - j - 1)
        if np.hypot(dx, dy).min() < radius - 1e-6:
            return False
    return True


def test_update_then_replan_equals_the_one_shot_replan_of_the_same_change():
    scenario = hybridplan.scenario_from_array(_occupancy(), (1.5, 12.0), (34.5, 12.0), **SMALL)
    planner = hybridplan.Planner(scenario, seed=3)
    base = planner.plan()
    changed = _occupancy()
    point = base.solutions[0].path[len(base.solutions[0].path) // 2]  # a block on the shortest path
    i, j = int(point[0]), int(point[1])
    changed[j - 1:j + 2, i - 1:i + 2] = True
    planner.update(occupancy=changed)
    warm = planner.replan()
    one_shot = hybridplan.replan(base, changed, seed=3)
    assert len(warm.solutions) == len(one_shot.solutions) > 0
    for a, b in zip(warm.solutions, one_shot.solutions):
        assert np.array_equal(a.control_points, b.control_points) and a.objectives == b.objectives
    assert warm.run["replan"]["change"]["cells_added"] == int((changed & ~_occupancy()).sum())
    assert _independently_feasible(warm, changed, 0.0)


def test_a_loop_of_five_changes_keeps_every_front_feasible_and_repeats():
    """A robot's callback: the map changes five times (blocks dropped on the current shortest path, a
    corridor opened, the start moved along the path); each replanned front is feasible on its own map with
    the vehicle's radius, and a second planner with the same seed gives the same fronts."""
    scenario = hybridplan.scenario_from_array(_occupancy(), (1.5, 12.0), (34.5, 12.0), vehicle={"radius": 0.3},
                                              **SMALL)

    def loop() -> list:
        planner = hybridplan.Planner(scenario, seed=2)
        fronts = [planner.plan()]
        occ = _occupancy()
        for step in range(5):
            path = fronts[-1].solutions[0].path
            if step == 2:  # the corridor through the big block opened
                occ[11:13, 14:20] = False
                planner.update(occupancy=occ)
            elif step == 4:  # the robot drove a fifth of the way
                planner.update(start=tuple(path[len(path) // 5]))
            else:
                x, y = path[int(len(path) * (0.4 + 0.1 * step))]
                occ[max(int(y) - 1, 0):int(y) + 1, int(x):int(x) + 2] = True
                planner.update(occupancy=occ)
            fronts.append(planner.replan())
            assert _independently_feasible(fronts[-1], occ, 0.3), step
            assert np.allclose(fronts[-1].solutions[0].path[0], planner.scenario.start)
        return fronts

    first, second = loop(), loop()
    for a, b in zip(first, second):
        assert [s.objectives for s in a.solutions] == [s.objectives for s in b.solutions]


def test_a_bad_update_is_refused_and_leaves_the_planner_as_it_was():
    scenario = hybridplan.scenario_from_array(_occupancy(), (1.5, 12.0), (34.5, 12.0), **SMALL)
    planner = hybridplan.Planner(scenario, seed=1)
    before = planner.scenario
    with pytest.raises(InputError, match="map's size"):
        planner.update(occupancy=np.zeros((5, 5), dtype=bool))
    with pytest.raises(InputError, match="start"):
        planner.update(start=(16.5, 12.0))  # inside the block
    walled = _occupancy()
    walled[:, 30] = True
    with pytest.raises(InputError, match="cannot be reached"):
        planner.update(occupancy=walled)
    assert planner.scenario is before
    with pytest.raises(InputError, match="seed-with"):
        hybridplan.Planner(scenario, seed_with="nope")


def test_the_readmes_planner_example_runs_and_its_fronts_are_feasible(capsys):
    """The README's loop of map updates, as written: every front it prints is feasible on its map."""
    from pathlib import Path

    readme = (Path(__file__).resolve().parent.parent / "README.md").read_text()
    block = readme.split("<!-- planner example")[1].split("```python\n")[1].split("```")[0]
    scope: dict = {}
    exec(compile(block, "README.md (planner example)", "exec"), scope)
    printed = capsys.readouterr().out.strip().splitlines()
    assert len(printed) == 3 and all("paths; the shortest" in line for line in printed)
    planner, front = scope["planner"], scope["front"]
    occupancy = scope["occupancy"]
    assert all(occupancy[j, i] for i, j in [(7, 8), (8, 8), (3, 12), (12, 4), (12, 5)])
    assert np.array_equal(planner.scenario.grid.occupancy, occupancy)
    assert front.run["replan"]["change"]["start_moved"]
    assert _independently_feasible(front, occupancy, 0.0)
