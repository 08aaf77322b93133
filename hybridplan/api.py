"""The public Python API (re-exported by `hybridplan/__init__.py`; only those names are public).

    import numpy as np
    import hybridplan

    occupancy = np.zeros((40, 60), dtype=bool)    # occupancy[j, i], row j = 0 at the BOTTOM
    occupancy[10:30, 25:35] = True
    scenario = hybridplan.scenario_from_array(occupancy, start=(0.5, 0.5), goal=(59.5, 39.5),
                                              representation={"monotone": False})
    front = hybridplan.plan(scenario, seed_with="rrt", seed=1)
    front.values        # (K, 2): length and potential of every front path
    front.paths         # K arrays (M, 2), cell coordinates
    front.write("out")  # front.json, front.csv, front.png, front.html and report.pdf
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from hybridplan.front import Front, write_front_files
from hybridplan.io.maps import occupancy_to_rows
from hybridplan.io.scenario import Scenario
from hybridplan.io.scenario_file import load_scenario, map_task, scenario_from_dict
from hybridplan.pipeline import PipelineOptions, pipeline_options, run_pipeline
from hybridplan.planner import Planner

__all__ = ["Front", "PipelineOptions", "Planner", "Scenario", "load_scenario", "map_task", "plan", "replan",
           "scenario_from_array", "write_front_files"]


def scenario_from_array(occupancy: np.ndarray, start: tuple[float, float], goal: tuple[float, float],
                        name: str = "array", **tables: dict[str, Any]) -> Scenario:
    """A scenario from an occupancy array `occupancy (H, W)` (True = obstacle, indexed [j, i] with j
    from the bottom, CONTRACT section 1) and start and goal in cells. `tables` are the scenario file's
    other tables by name (objectives, representation, nsga2, vehicle), validated as a file's are."""
    occ = np.asarray(occupancy, dtype=bool)
    if occ.ndim != 2 or occ.size == 0:
        from hybridplan.errors import InputError

        raise InputError(f"occupancy: expected a non-empty 2-D array, got shape {occ.shape}")
    data = {"name": name, "map": {"rows": occupancy_to_rows(occ)},
            "task": {"start": [float(v) for v in start], "goal": [float(v) for v in goal]}, **tables}
    return scenario_from_dict(data, f"scenario {name!r}", Path.cwd())


def plan(scenario: Scenario | str, **options: Any) -> Front:
    """Plan a front: `options` are PipelineOptions' fields (seed_with, refine, seed, pop_size,
    generations, pipeline, ...), as on the command line: with neither `seed_with` nor `pipeline`, the
    hybrid (pipelines/hybrid.toml); `pipeline="paper"`, the paper's method. `scenario` may also be a
    built-in name or a scenario file's path."""
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    return run_pipeline(scenario, pipeline_options(**options))


def replan(front: Front, scenario: Scenario | np.ndarray, **options: Any) -> Front:
    """The front repaired after the map changed (hybridplan/replanning.py says how). `scenario` gives the new
    map and task: a Scenario (its occupancy, start and goal; e.g. from `scenario_from_array`), or the new
    occupancy array alone with the task unchanged. The representation, search settings, vehicle and
    reference point stay the front's (a derived reference point moves beyond the new map's lattice paths
    where they reach past it: replanning.reference_over). `options` are ReplanOptions' fields (generations,
    seed, refine, quiet)."""
    from hybridplan.errors import InputError
    from hybridplan.replanning import ReplanOptions, changed_scenario, scenario_of
    from hybridplan.replanning import replan as repair

    before = scenario_of(front, f"front of {front.scenario.get('name', 'a run')}")
    occupancy = np.asarray(scenario.grid.occupancy if isinstance(scenario, Scenario) else scenario, dtype=bool)
    if occupancy.shape != before.grid.occupancy.shape:
        raise InputError(f"replan: the new map is {occupancy.shape[1]} x {occupancy.shape[0]} cells, the front's "
                         f"{before.grid.width} x {before.grid.height}: a replan needs the same map size")
    task = (scenario.start, scenario.goal) if isinstance(scenario, Scenario) else (None, None)
    return repair(front, changed_scenario(before, occupancy, *task), ReplanOptions(**options), before)


