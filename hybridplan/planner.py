"""`hybridplan.Planner`: a planner that stays warm, as a robot's planner node runs one.

    planner = hybridplan.Planner(scenario, seed=1)    # options: PipelineOptions' fields, as hybridplan.plan's
    front = planner.plan()                            # a fresh front
    planner.update(occupancy=new_occupancy)           # the map changed (and/or start=..., goal=...)
    front = planner.replan()                          # the last front repaired for the change

What it holds between calls is what a plan computes once per map and vehicle: the grid's fields (distance
transforms, potential, signed distance, neighbour counts, the obstacle cells near each sub-cell for the
vehicle's radius) and the lattice's moves that radius bars, which an update recomputes only in windows
around the changed cells (model/field_update.py, seeding/lattice.py), and the kernels the first plan
compiled or loaded. A
replan repairs the last front exactly as the one-shot `hybridplan.replan(front, new_map)` does
(replanning.py): the same front for the same seed, its fields equal bit for bit, only sooner.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from hybridplan.errors import InputError
from hybridplan.front import Front
from hybridplan.io.scenario import Scenario, check_headings
from hybridplan.model.field_update import changed_grid
from hybridplan.pipeline import pipeline_options, run_pipeline, seed_sources, with_turning_bound
from hybridplan.replanning import ReplanOptions, changed_scenario, replan, scenario_of
from hybridplan.seeding.lattice import carry_barred_moves


class Planner:
    """A scenario's planner that keeps its map's fields warm across plans, updates and replans."""

    def __init__(self, scenario: Scenario | str, **options: Any):
        if not isinstance(scenario, Scenario):
            from hybridplan.io.scenario_file import load_scenario

            scenario = load_scenario(scenario)
        self._options = pipeline_options(**options)
        seed_sources(self._options.seed_with)  # a bad seeding is refused now, not at the first plan
        self._scenario = scenario  # the user's scenario on the current map and task: what plan() plans
        self.front: Front | None = None  # the last front, planned or replanned
        self._front_scenario: Scenario | None = None  # the scenario `front` was made on, rebuilt from it

    @property
    def scenario(self) -> Scenario:
        """The scenario on the current map and task."""
        return self._scenario

    def plan(self) -> Front:
        """A fresh front for the current map and task (the pipeline, as `hybridplan.plan`)."""
        self._settle(run_pipeline(self._scenario, self._options))
        return self.front

    def update(self, occupancy: np.ndarray | None = None, start: tuple[float, float] | None = None,
               goal: tuple[float, float] | None = None) -> None:
        """Apply a change: the new occupancy (H, W) of the same map (True = obstacle, as
        `scenario_from_array`'s), and/or a new start or goal (cells). Checked as a scenario is: a start or
        goal in an obstacle or within the vehicle's radius of one, a goal no route reaches, or a start or goal
        heading that the turning bound cannot meet there, is an InputError, and the planner keeps its state."""
        current = self._scenario
        grid = current.grid
        if occupancy is not None:
            occ = np.array(occupancy, dtype=bool)  # a copy: the grid makes its array read-only, not the caller's
            if occ.shape != grid.occupancy.shape:
                given = " x ".join(str(n) for n in occ.shape[::-1]) or "a scalar"
                raise InputError(f"update: the new map is {given} cells, the planner's {grid.width} x {grid.height}: "
                                 "an update keeps the map's size")
            grid = changed_grid(grid, occ)
            carry_barred_moves(current.grid, grid)
        start = None if start is None else tuple(float(v) for v in start)
        goal = None if goal is None else tuple(float(v) for v in goal)
        # checks the headings against the scenario's own bound; with none, the pipeline's default is the one a
        # plan will hold
        changed = changed_scenario(current, grid.occupancy, start, goal, grid=grid, where="update")
        if changed.turning_radius is None:
            check_headings(with_turning_bound(changed, self._options.default_turning_bound), "update")
        self._scenario = changed

    def replan(self, **options: Any) -> Front:
        """The last front repaired for the changes since it was made (a fresh plan when there is none yet).
        `options`: ReplanOptions' fields (generations, refine); the seed and quiet are the planner's."""
        if self.front is None:
            return self.plan()
        before = self._front_scenario
        now = replace(before, grid=self._scenario.grid, start=self._scenario.start, goal=self._scenario.goal)
        settings = ReplanOptions(**{"seed": self._options.seed, "quiet": self._options.quiet, **options})
        self._settle(replan(self.front, now, settings, before))
        return self.front

    def _settle(self, front: Front) -> None:
        """Hold `front` as the last one, with the scenario it was made on on the current (warm) grid."""
        self.front = front
        self._front_scenario = scenario_of(front, f"front of {self._scenario.name}", grid=self._scenario.grid)
