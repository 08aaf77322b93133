"""`hybridplan replan`: a front repaired from the previous one after the map changed (the module is
named replanning so that `hybridplan.replan` stays the API function).

The previous run folder holds everything a run needs: the map, the task, the representation and the
search's settings are in front.json's scenario and run. The repair, in order:

1. rescore: every previous member, rebuilt from its control points, is scored on the new map. Those still
   feasible as written are kept as they are (source `seed:previous`), with their homotopy labels.
2. seed where a route may have changed: when cells were freed (a corridor may have opened), the start or
   goal moved, or members broke, the lattice front of the new map is searched, and its paths that no kept
   member dominates (the gaps the change left or opened: `gaps`) are fitted, REPLAN_LATTICE_MEMBERS of
   them spread along the front (when nothing is kept, along the whole lattice front); when every member is
   kept and no cell was freed, no seeding.
3. search: NSGA-II at the count the previous run searched at (its coarse B-spline, of which the front's
   is a subdivision: cheaper paths and fewer genes, as in a fresh run), from the seeds and the broken
   members projected onto that count (`project`; their penalty grows with how far they cross the new
   obstacles, so the search moves them out: the repair), and perturbed copies of both (`_population`: the
   kept members stay out of it). Its generations: REPLAN_SHARE of the full run's, and SHORTFALL_SHARE more
   for each unit of the new front the kept members miss (`shortfall_share`), at least MIN_GENERATIONS
   (after a chain of replans, still of the run the chain started from). Seeds of a class that the search's
   front lost search again among themselves (half the population, half the generations), and both
   searches' members make its front.
4. refine: the search's members that no kept one dominates, subdivided exactly into the front's count
   (and, where the search's points lie more than COARSE_SEARCH_SPACING cells apart along the lattice paths,
   fits of some of them at the front's count, `fine_seeds`: NOTHING_KEPT_FINE_MEMBERS of the whole lattice
   front where nothing is kept, NEW_CLASS_FINE_MEMBERS of the classes no kept member has; for the paper's
   potential, fits of the refined lattice's paths in corridors round the new lattice paths: `_with_fine_lattice`;
   these depend on the new lattice paths alone, and a process beside makes them, and the seeding's last fits,
   while the seeding and the search run: replan_ahead.py), descend on the exact objectives as in the pipeline, with
   REPLAN_REFINE_SHARE of the full run's budget, and may fill the front to the full run's size; a kept member
   was already refined on a map that, near it, has not changed, and joins as it was.
The final front is the non-dominated set of all of them, feasible on the new map as written, thinned to the
full run's size (the previous front's, or after a chain of replans the front's the chain started from) by
hypervolume contribution at the front's reference point: the previous one, moved beyond the new map's lattice
paths where they reach past it and it was derived (`reference_over`).
`hybridplan.Planner` (planner.py) runs the same repair on grids it keeps warm.
"""

from __future__ import annotations

import math
import time
import tomllib
from dataclasses import asdict, dataclass, replace
from functools import partial
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

from hybridplan.errors import InputError
from hybridplan.front import Front, Solution, read_front, scenario_summary
from hybridplan.io.frames import MapFrame
from hybridplan.io.maps import load_map, rows_to_occupancy
from hybridplan.io.scenario import Operators, Scenario, check_headings, check_radius, check_task
from hybridplan.io.shapes import parse_obstacles, rasterise
from hybridplan.model.curves import Representation
from hybridplan.model.grid import FieldConstants, Grid
from hybridplan.model.metrics import (
    REFERENCE_MARGIN,
    natural_hypervolume,
    non_dominated,
    thin_front,
    to_minimised,
    weakly_dominated,
)
from hybridplan.model.objectives import ObjectiveModel, natural_worst
from hybridplan.pipeline import PipelineOptions, final_front, initial_population, refine_front
from hybridplan.progress import Progress
from hybridplan.refine.options import RefineOptions
from hybridplan.replan_ahead import FINE_SEEDS, WorkAhead
from hybridplan.search.optimize import run_nsga2
from hybridplan.seeding.fine_lattice import TOO_LARGE, gains_order, undominated, uses_fine_lattice
from hybridplan.seeding.homotopy import ClassRegistry, representative_points, signature
from hybridplan.seeding.lattice_seeds import LatticePlans, lattice_plans
from hybridplan.seeding.stage import LatticeFitter, RefitSteps, SeedOptions, fit_lattice, polyline_length

# The budget. From a front that is nearly right the exact-gradient descent gains more hypervolume per second
# than more generations: over the replan benchmark's changes, 100 generations and the descent at the replan's
# own share gave 0.988 of a fresh run's hypervolume in 0.44 of its time, 25 generations and half the full run's
# descent 0.995 in 0.36 (benchmarks/README.md, "Replanning"). A change that leaves the kept members far from
# the new front needs more: on a room map whose every member a block broke, 20 generations gave 0.846 of a
# fresh run's hypervolume, 150 gave 0.978 ("Replanning on any map").
REPLAN_SHARE = 0.04  # of the full run's generations, at least MIN_GENERATIONS (500 -> 20)
MIN_GENERATIONS = 20
SHORTFALL_SHARE = 0.26  # and this share more for each unit of the new front the kept members miss (500 -> 150)
REPLAN_REFINE_SHARE = 0.5  # of the full run's refinement budget (RefineOptions.work_share of its search's work)
# The descent's iterations: at most REPLAN_DESCENT_ITERATIONS within that budget, where a fresh run stops at five
# (RefineOptions.iterations). A fresh run descends a front 500 generations converged; a replan's search runs
# 20-150, and where members are kept its new ones stopped at five iterations with budget left (the maze below:
# 29% of it). A door opened on a 32 x 32 maze: 0.969 and 0.972 of a fresh run's hypervolume at five, 0.975
# and 0.979 where the budget ends the descent (6 and 7 iterations); a corridor closed on a 64 x 64 map of
# scattered cells: 0.969 at 5, 0.974 at 10, 0.980 at 20 (+0.1 and +0.3 s); its door: 0.988, 0.994, 0.995. Where
# nothing is kept the budget still ends it at four or five (benchmarks/README.md, "Faster refits, the short
# end, the descent's iterations").
REPLAN_DESCENT_ITERATIONS = 10
# Lattice paths fitted, spread over the kept front's gaps (`gaps`), and each fit's tangent-distance rounds: the
# fits were the largest part of a replan (0.05-0.1 s each); 8 gave the hypervolume of 24 (0.988 and 0.986 of
# the fresh run's), and past the fourth round a fit's error falls by a few hundredths of a cell
REPLAN_LATTICE_MEMBERS = 8
REPLAN_FIT_ROUNDS = 4
# The fits' refits (seeding.stage.RefitSteps) take Gauss-Newton steps solved on the band of J'J
# (model/trust_region.py), where scipy's trf took an SVD of the whole Jacobian each step (4 ms at 600 x 96;
# at the front's count on rooms-256, hundreds of LSMR iterations): the eight fits of a 64 x 64 replan took
# 0.5-0.75 s with trf, 0.25-0.35 s banded. The fits at the front's count stop only when a step moves the genes
# by less than 0.03 cell: trf's xtol of 1e-3 of the genes' norm stopped them there after a step of 2.8 cells
# (the norm grows with the map and the count), three to five evaluations in, and 4 of rooms-256's 12 fits
# held; converged, 9 (12 fits 3.5 s with trf, 2.0 s banded). At the search's count the same stopping rule
# made the 64 x 64 maps' fits slower for no gain (benchmarks/README.md, session 26).
REPLAN_REFITS = RefitSteps("banded")
FINE_REFITS = RefitSteps("banded", step_cells=0.03)
# the seeding's lattice fits (`_seeds`), which the process beside (replan_ahead.py) makes as the seeding does
REPLAN_SEEDING = SeedOptions(lattice_members=REPLAN_LATTICE_MEMBERS, fit_rounds=REPLAN_FIT_ROUNDS, tighten=True,
                             refit=REPLAN_REFITS)
# Where the search's points lie more than COARSE_SEARCH_SPACING cells apart along the lattice paths, some of
# them are fitted at the front's count too (fine_fit_plans) and the feasible ones join the search's front
# before the descent: where nothing is kept, NOTHING_KEPT_FINE_MEMBERS spread along the whole lattice front
# (a route through doors too narrow for the search's control points: on a 256 x 256 map of rooms, 96 points
# for 400 cells, 4.1 cells a point, every plain fit cut a door's corner; with trf's steps 4 fits gave
# 0.928-0.965 of a fresh run's hypervolume, 8 0.935-1.002, 12 0.987-0.995, of which a third held; with the
# banded, converged ones three quarters hold, and 6 of them gave 0.92 on a closed corridor, 12 1.01-1.05).
# Where members are kept, NEW_CLASS_FINE_MEMBERS of the lattice paths of a class none of them has (a door
# opened a new route): on rooms-256 the search's members of the new class ended 6% longer than its lattice
# path and the replan at 0.95 of a fresh run's hypervolume; with the fits 1.03 (+1 s). On the 64 x 64 maps
# (1.6-1.9 cells a point) the same fits cost 0.2-1.2 s and changed nothing. (Until session 26 the nothing-kept
# fits fired when fewer than a quarter of the search's fits held; the banded fits hold more there, and
# rooms-256's blocks then lost the fine fits: 0.93.)
NOTHING_KEPT_FINE_MEMBERS = 12
# The refined lattice's paths (fine_lattice.py) a replan fits: its corridors round the new map's lattice
# paths, at most this many of them, those that add the most hypervolume to the front so far. A fresh run's
# refinement fits them all; without them a replan of random-64-64-20 kept 0.935-0.991 of a fresh run's
# hypervolume (benchmarks/README.md, "The refined lattice's paths").
REPLAN_FINE_LATTICE_PLANS = 8
COARSE_SEARCH_SPACING = 3.0
NEW_CLASS_FINE_MEMBERS = 4  # of the new classes' lattice paths
# Where members are kept, the search's points are close enough and the change took the front's short end (a
# block on the shortest path, a corridor closed), the shortest lattice path no kept member dominates is fitted
# at the front's count too (short_end_plan): at the search's count its fit on a 64 x 64 map of scattered cells
# turned too tight, the refit that holds the bound was 78.6 cells long against the path's 75.3, the 28
# generations did not pull it back, and the replan's front started at 77.6 where a fresh one's starts at 75.1
# (0.958 of its hypervolume; benchmarks/README.md, "Faster refits, the short end, the descent's iterations").
# what a replan's reference_source gains when reference_over moved it
REFERENCE_EXTENDED = "; moved by a replan to 10% beyond the lattice paths of the map it changed to"
PERTURBATION = 0.02  # of the map's size: the spread of the perturbed copies that fill the population


@dataclass(frozen=True)
class ReplanOptions:
    generations: int | None = None  # None: the module's rule (REPLAN_SHARE, SHORTFALL_SHARE)
    seed: int = 1
    refine: bool = True
    quiet: bool = True


def scenario_of(front: Front, where: str, grid: Grid | None = None) -> Scenario:
    """The scenario a front was planned on, rebuilt from front.json alone (map, task, representation at the
    front's own control-point count, search settings, reference point, vehicle); `grid`: that map's grid,
    already built (a Planner's, with its fields computed), in place of one from front.json's rows."""
    s, run = front.scenario, front.run
    if grid is None:
        grid = Grid(rows_to_occupancy(s["rows"], f"{where} scenario.rows"), FieldConstants(**s.get("constants", {})))
    rep = s["representation"]
    ops = run.get("operators", {})
    operators = Operators(crossover=ops.get("crossover", "sbx"), mutation=ops.get("mutation", "pm"),
                          mutation_rate=ops.get("mutation_rate"),
                          eliminate_duplicates=ops.get("eliminate_duplicates", False),
                          algorithm=run.get("algorithm", "nsga2"))
    return Scenario(name=s["name"], description=s.get("description", ""), source=where, grid=grid,
                    start=tuple(s["start"]), goal=tuple(s["goal"]), measures=tuple(front.names[1:]),
                    kind=rep["kind"], control_points=int(rep["control_points"]), monotone=bool(rep["monotone"]),
                    pop_size=int(run["pop_size"]), generations=int(run["generations"]), operators=operators,
                    penalty_mode=run.get("penalty_mode", "penalty"), reference_point=tuple(front.reference_point),
                    reference_source=s.get("hv_reference", {}).get("source", "the previous run"),
                    max_curvature=s.get("max_curvature"), radius=float(s.get("vehicle", {}).get("radius", 0.0)),
                    # the previous run's bound in force (none before bounds were recorded): a replan keeps it
                    turning_radius=1.0 / s["max_curvature"] if s.get("max_curvature") else 0.0,
                    turning_source="the previous run", start_yaw=s.get("start_yaw"), goal_yaw=s.get("goal_yaw"),
                    resolution=float(s.get("resolution", 1.0)),
                    map_frame=MapFrame.from_dict(s["map_frame"]) if "map_frame" in s else None)


def _point(text: str | None, frame: MapFrame | None, flag: str) -> tuple[float, float] | None:
    """A --start/--goal value: cells, or map-frame metres on a map with a resolution (as the scenario's)."""
    if text is None:
        return None
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        raise InputError(f"{flag} {text}: expected X,Y (two numbers)") from None
    if frame is not None:
        x, y = frame.to_cells(np.array([x, y]))
    return float(x), float(y)


def new_occupancy(previous: Scenario, map_file: str | None, obstacles_file: str | None) -> np.ndarray:
    """The changed map: a whole new map file of the same size and frame, or the previous map plus the
    obstacles of a TOML file (`cells = [[i, j], ...]` and/or `[[obstacles]]` shapes; `frame = "map"` for
    map-frame metres on a map with a resolution, else cells)."""
    occ = previous.grid.occupancy
    if (map_file is None) == (obstacles_file is None):
        raise InputError("replan: give exactly one of --map FILE and --add-obstacles FILE")
    if map_file is not None:
        data = load_map(map_file)
        if data.occupancy.shape != occ.shape:
            raise InputError(f"--map {map_file}: {data.occupancy.shape[1]} x {data.occupancy.shape[0]} cells, but the "
                             f"previous map is {occ.shape[1]} x {occ.shape[0]}: a replan needs the same map size")
        frame = previous.map_frame
        if data.resolution is not None and (frame is None or not math.isclose(data.resolution, frame.resolution)
                                            or not np.allclose(data.origin, frame.origin)):
            raise InputError(f"--map {map_file}: its frame (resolution {data.resolution}, origin {list(data.origin)}) "
                             "differs from the previous map's "
                             f"({'none' if frame is None else f'{frame.resolution}, {list(frame.origin)}'})")
        return data.occupancy.copy()
    where = f"--add-obstacles {obstacles_file}"
    try:
        data = tomllib.loads(Path(obstacles_file).read_text())
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as e:
        raise InputError(f"{where}: not a readable TOML file ({e})") from None
    unknown = sorted(set(data) - {"frame", "cells", "obstacles"})
    if unknown:
        raise InputError(f"{where}: unknown key '{unknown[0]}' (known: frame, cells, obstacles)")
    frame_name = data.get("frame", "cells")
    if frame_name not in ("cells", "map"):
        raise InputError(f"{where}: key 'frame' = {frame_name!r} (allowed: cells, map)")
    if frame_name == "map" and previous.map_frame is None:
        raise InputError(f"{where}: frame = \"map\", but the map has no resolution; give cells")
    new = occ.copy()
    h, w = occ.shape
    cells = data.get("cells", [])
    if not isinstance(cells, list) or not all(isinstance(c, list) and len(c) == 2 for c in cells):
        raise InputError(f"{where}: key 'cells' must be a list of [x, y] points")
    for c in cells:
        point = np.array(c, dtype=np.float64)
        if frame_name == "map":
            point = previous.map_frame.to_cells(point)
        i, j = int(math.floor(point[0])), int(math.floor(point[1]))
        if not (0 <= i < w and 0 <= j < h):
            raise InputError(f"{where}: cell {c} is outside the map ({w} x {h} cells)")
        new[j, i] = True
    shapes = parse_obstacles(data.get("obstacles"), where)
    if shapes is not None:
        if frame_name == "map":  # map-frame metres to cells, the frame's affine map
            import shapely

            frame = previous.map_frame
            shapes = shapely.transform(shapes, lambda xy: frame.to_cells(xy))
        new |= rasterise(shapes, w, h)
    return new


def changed_scenario(previous: Scenario, occupancy: np.ndarray, start=None, goal=None, grid: Grid | None = None,
                     where: str = "replan") -> Scenario:
    """The previous scenario on the new map (and task), checked as a scenario file is: a start or goal in an
    obstacle, within the vehicle's radius of one, a goal no route reaches, or a heading the scenario's turning
    bound cannot meet (check_headings) is an InputError (its message begins with `where`). `grid`: the new
    map's grid, already built (field_update.changed_grid), in place of a new one."""
    grid = Grid(occupancy, previous.grid.constants) if grid is None else grid
    start = previous.start if start is None else start
    goal = previous.goal if goal is None else goal
    check_task(grid, start, goal, where)
    metres = previous.map_frame.resolution if previous.map_frame is not None else None
    check_radius(grid, start, goal, previous.radius, where, "the vehicle's radius", metres)
    changed = replace(previous, grid=grid, start=tuple(start), goal=tuple(goal))
    check_headings(changed, where)
    return changed


def _registry(previous: Front, kept: list[int], kept_signatures: list[tuple]) -> ClassRegistry:
    """Homotopy labels that survive: each kept member's class on the new map (`kept_signatures`, in the order
    of `kept`) takes its previous label, and new classes are numbered after the previous ones."""
    registry = ClassRegistry()
    for k, sig in zip(kept, kept_signatures):
        sol = previous.solutions[k]
        if sol.homotopy and sig not in registry.labels and sol.homotopy not in registry.labels.values():
            registry.labels[sig] = sol.homotopy
    registry.numbered_after = max((int(s.homotopy[1:]) for s in previous.solutions if s.homotopy), default=0)
    return registry


def replan(previous: Front, scenario: Scenario, options: ReplanOptions = ReplanOptions(),
           previous_scenario: Scenario | None = None) -> Front:
    """The front repaired for `scenario` (the previous one's, on a changed map: `changed_scenario`) from the
    `previous` front, as the module's docstring says."""
    seconds: dict[str, float] = {}
    t0 = time.perf_counter()
    rep, model = scenario.representation(), scenario.objective_model()
    ctrl = np.array([s.control_points for s in previous.solutions])
    if ctrl.shape[1] != rep.n_free + 2:
        raise InputError(f"replan: the previous front's members have {ctrl.shape[1] - 2} free control points, but "
                         f"its scenario says {rep.n_free}")
    genes = ctrl[:, 1:-1].reshape(len(ctrl), -1)
    metrics = model.measure_genes(rep, genes)
    moved_ends = not (np.allclose(scenario.start, ctrl[0, 0]) and np.allclose(scenario.goal, ctrl[0, -1]))
    kept = [k for k in range(len(genes)) if metrics.feasible[k] and not moved_ends
            and model.certify(previous.solutions[k].path)]
    broken = [k for k in range(len(genes)) if k not in kept]
    # each kept member's class on the new map: its label's, and the classes a lattice path may be new to
    centres = representative_points(scenario.grid)
    kept_signatures = [signature(previous.solutions[k].path, centres) for k in kept]
    classes = _registry(previous, kept, kept_signatures)
    seconds["rescore"] = time.perf_counter() - t0

    before = previous_scenario.grid.occupancy if previous_scenario is not None else None
    added = int((scenario.grid.occupancy & ~before).sum()) if before is not None else None
    removed = int((before & ~scenario.grid.occupancy).sum()) if before is not None else None
    previous_classes = {s.homotopy for s in previous.solutions if s.homotopy}
    kept_classes = {previous.solutions[k].homotopy for k in kept}
    # Seeds only where a route may have changed: the lattice's (exact, and cheap at the search's count) when
    # cells were freed (a corridor may have opened), the start or goal moved, or members broke (their route
    # narrowed or closed). A kept member is feasible, so the new front has a feasible path whenever a member
    # was kept. OMPL's seeds, when nothing was kept, cost a room map 0.7 s of a 1.4 s replan and gained nothing
    # the lattice's new front did not (benchmarks/README.md, "Replanning on any map").
    reasons = ([f"{removed} cell(s) freed"] if removed else []) + (["the start or goal moved"] if moved_ends else [])
    if broken:  # the routes those members used are narrowed or closed: another class may now be better
        reasons.append(f"{len(broken)} previous member(s) not feasible on the new map")
    pop_size = scenario.pop_size
    rng = np.random.default_rng(options.seed)
    # the share is of the full budget: the previous run's, or the full run's that a chain of replans started from
    full = previous.run.get("replan", {}).get("budget", {}).get("full_generations", previous.run["generations"])
    # The front's size, too, is the run's that a chain started from: a change can shrink a front (a corridor
    # opened onto a path that dominates every other: one member), and the next change, which breaks that path,
    # must be free to grow it back (capped at the previous front's size, case_e's chain kept one member: 0.36
    # of a fresh run's hypervolume).
    full_size = previous.run.get("replan", {}).get("budget", {}).get("full_size", len(previous.solutions))
    # the descent's budget, in the search evaluations it is a share of (RefineOptions.work_share): the full run's
    refine_evaluations = round(REPLAN_REFINE_SHARE * full * pop_size)
    # The search runs at the count the previous run searched at (as a fresh run does, then subdivides and
    # descends): cheaper per path, and fewer genes to move. The previous members join it projected onto
    # that count; the kept ones also join the final front exactly as they were.
    coarse = replace(scenario, control_points=search_count(previous, scenario))
    coarse_rep = coarse.representation()
    projected = project(rep, coarse_rep, genes)
    t0 = time.perf_counter()
    known = model.natural(metrics.rows(kept)) if kept else None
    # the lattice search itself skips what the kept members dominate, where it can (two objectives, exact BOA*)
    previous_lattice = (previous.run.get("seeding") or {}).get("lattice") or {}
    plans = lattice_plans(coarse, beyond=known if known is not None and known.shape[1] == 2 else None,
                          exact="labels" not in previous_lattice.get("why", "")) if reasons else None
    if plans is not None:
        scenario = reference_over(scenario, plans)
        coarse = replace(coarse, reference_point=scenario.reference_point, reference_source=scenario.reference_source)
    reference = scenario.hv_reference()
    if plans is not None and kept:
        plans = gaps(plans, known, model.senses)
        if not plans.polylines:
            reasons.append("(the kept members dominate every lattice path: nothing to fit)")
    # the fine work (the fits at the front's count, the refined lattice's paths) and the seeding's last fits start
    # now, beside the seeding and the search (replan_ahead.py): they need the new map's lattice paths alone
    fine_job = _fine_fit_job(plans, kept, kept_signatures, known, coarse_rep.n_free, rep.n_free, centres)
    refined_lattice = plans is not None and bool(plans.polylines) and uses_fine_lattice(scenario)
    corridor_fits = REPLAN_FINE_LATTICE_PLANS if refined_lattice else 0
    seeding = plans is not None and bool(plans.polylines)
    ahead = WorkAhead(scenario, plans,
                      LatticeFitter(coarse, plans, REPLAN_SEEDING.lattice_members, REPLAN_SEEDING.fit_rounds,
                                    REPLAN_SEEDING.tighten, REPLAN_SEEDING.refit) if seeding else None,
                      None if fine_job is None else partial(fine_seeds, scenario, *fine_job[:2]),
                      corridor_fits, known, reference, FINE_REFITS)
    try:
        seeds, seed_sources, seeding_report = (_seeds(coarse, plans, pop_size, rng, options, reasons, ahead)
                                               if seeding else (np.zeros((0, coarse_rep.n_var)), [], None))
        seconds["seeding"] = time.perf_counter() - t0
        # the search's budget grows with what the kept members miss of the new front
        shortfall = shortfall_share(known, plans, reference, model.senses)
        generations = options.generations or max(MIN_GENERATIONS,
                                                 math.ceil((REPLAN_SHARE + SHORTFALL_SHARE * shortfall) * full))
        result, found, lost_search = _searched(coarse, projected, kept, broken, seeds, seed_sources, generations,
                                               centres, classes, reference, rng, options, seconds)
        t0 = time.perf_counter()
        if found:  # the same curves at the front's count
            fine_ctrl = subdivided_to(coarse_rep, np.array([s.control_points for s in found]), rep.n_free)
            found = tuple(replace(s, control_points=c) for s, c in zip(found, fine_ctrl))
        seconds["scoring"] = time.perf_counter() - t0
        fine_fits = fine_lattice = None
        fitted = ((seeding_report or {}).get("lattice") or {}).get("members_fitted", 0)
        if found and fitted and fine_job is not None:
            t0 = time.perf_counter()
            found, fine_fits = _with_fine_seeds(scenario, ahead, fine_job, found, classes)
            seconds["fine_fits"] = time.perf_counter() - t0
        if found and corridor_fits:
            t0 = time.perf_counter()
            found, fine_lattice = _with_fine_lattice(scenario, ahead, known, found, classes, reference)
            seconds["fine_lattice"] = time.perf_counter() - t0
    finally:
        ahead.close()

    refinement = None
    if kept and found and all(s.feasible for s in found):
        # only what the kept members leave open descends: a search member a kept one dominates (most are
        # coarse projections of kept ones) would cost the descent and leave the front anyway
        covered = weakly_dominated(to_minimised(np.array([s.objectives for s in found]), model.senses),
                                   to_minimised(known, model.senses))
        found = tuple(s for s, c in zip(found, covered) if not c) if not covered.all() else found
    if options.refine and found and all(s.feasible for s in found):
        t0 = time.perf_counter()
        Progress("refine", 1, quiet=options.quiet).message(f"refining the {len(found)} new members")
        # at the front's own control-point count, which the kept members have
        descent = RefineOptions(iterations=REPLAN_DESCENT_ITERATIONS)
        _, found, refinement = refine_front(scenario, found, classes, descent, refine_evaluations,
                                            subdivide=False, size=full_size)
        seconds["refine"] = time.perf_counter() - t0
    solutions = _merged(model, previous, kept, kept_signatures, metrics, found, classes, reference, full_size)

    on_front = {s.homotopy for s in solutions}
    kept_on_front = sum(s.source == "seed:previous" for s in solutions)
    run = {
        **{k: v for k, v in previous.run.items() if k not in ("seeding", "refinement", "seconds", "replan")},
        "seed": options.seed, "generations": generations,
        "evaluations": result.evaluations + (lost_search["evaluations"] if lost_search else 0),
        "seeding": seeding_report, "refinement": refinement,
        "homotopy_classes_on_front": sorted(on_front, key=lambda h: int(h[1:])),
        "seconds": {k: round(v, 4) for k, v in seconds.items()},
        "replan": {
            "change": {"cells_added": added, "cells_removed": removed, "start_moved": bool(moved_ends),
                       "start": list(scenario.start), "goal": list(scenario.goal)},
            "previous": {"members": len(previous.solutions), "classes": sorted(previous_classes,
                                                                                key=lambda h: int(h[1:]))},
            "members": {"kept": len(kept), "kept_on_front": kept_on_front, "broken": len(broken)},
            "classes": {h: ("kept" if h in kept_classes else "repaired" if h in on_front else "dropped")
                        for h in sorted(previous_classes, key=lambda h: int(h[1:]))},
            "dropped_reason": {h: "no member of this class is feasible on the new map within the budget"
                               for h in sorted(previous_classes - kept_classes - on_front, key=lambda h: int(h[1:]))},
            "seeded_because": reasons,
            "budget": {"generations": generations, "full_generations": full, "full_size": full_size,
                       "search_control_points": coarse.control_points,
                       "refine_evaluations": refine_evaluations,
                       "shortfall": round(shortfall, 4), "lost_class_search": lost_search, "fine_fits": fine_fits,
                       "fine_lattice": fine_lattice,
                       "rule": f"({REPLAN_SHARE:g} + {SHORTFALL_SHARE:g} x the shortfall) x the full run's generations "
                               f"({full}), at least {MIN_GENERATIONS}; the shortfall: the share of the hypervolume of "
                               "the kept members and the new lattice front together that the kept members miss; the "
                               f"descent's budget {REPLAN_REFINE_SHARE:g} x the full run's"},
        },
    }
    return Front(scenario_summary(scenario), dict(zip(model.names, model.senses)), solutions, run, reference,
                 result.history)


def _searched(coarse: Scenario, projected: np.ndarray, kept: list[int], broken: list[int], seeds: np.ndarray,
              seed_sources: list[str], generations: int, centres: np.ndarray, classes: ClassRegistry,
              reference: tuple[float, ...], rng: np.random.Generator, options: ReplanOptions,
              seconds: dict[str, float]) -> tuple:
    """(NSGA-II's result, the front of its members and, where it ran, the lost classes' search's, that search's
    report or None): the search at `coarse`'s count from the `seeds` and the `projected` previous members
    (`kept`, `broken`: their rows), as the module's docstring says; its seconds go into `seconds`."""
    coarse_rep, pop_size = coarse.representation(), coarse.pop_size
    # The initial population: the seeds and the broken members (with neither, the kept ones), perturbed
    # copies of them.
    population, start_sources = _population(coarse_rep, projected, kept, broken, seeds, seed_sources, pop_size, rng,
                                            PERTURBATION * max(coarse.width, coarse.height))
    result = run_nsga2(coarse_rep, coarse.objective_model(search=True), coarse.operators, len(population),
                       generations, options.seed, reference, initial=population, quiet=options.quiet)
    seconds["nsga2"] = result.seconds
    origin = {row.tobytes(): src for row, src in zip(population, start_sources)}
    found = final_front(coarse, result.genes, [origin.get(row.tobytes(), "nsga2") for row in result.genes], classes)
    # Seeds of a class the search's front lost (dominated from the first generation by another class's members)
    # search again among themselves, and the two searches' members make the front together: on its own a lost
    # class's seed is not dominated by another class's converged members (a room map whose every member a block
    # broke: 1.02 of a fresh run's hypervolume with both, 0.95-0.98 with one; benchmarks/README.md, "Replanning
    # on any map"). Their start: the seeds and perturbed copies of them (_population with no members).
    lost = _lost_class_seeds(coarse_rep, centres, seeds, found)
    lost_search = None
    if len(lost):
        second_start, second_sources = _population(
            coarse_rep, seeds[lost], [], [], seeds[lost], [seed_sources[k] for k in lost],
            max(pop_size // 2, len(lost)), rng, PERTURBATION * max(coarse.width, coarse.height))
        lost_generations = max(MIN_GENERATIONS, generations // 2)
        second = run_nsga2(coarse_rep, coarse.objective_model(search=True), coarse.operators, len(second_start),
                           lost_generations, options.seed + 1, reference, initial=second_start, quiet=options.quiet)
        seconds["nsga2_lost_classes"] = second.seconds
        origin.update({row.tobytes(): src for row, src in zip(second_start, second_sources)})
        candidates = np.vstack([result.genes, second.genes])
        found = final_front(coarse, candidates, [origin.get(row.tobytes(), "nsga2") for row in candidates], classes)
        lost_search = {"seeds": len(lost), "pop_size": len(second_start), "generations": lost_generations,
                       "evaluations": second.evaluations}
    return result, found, lost_search


def fine_seeds(scenario: Scenario, plans: LatticePlans, members: int) -> np.ndarray:
    """Genes (K, 2n) at `scenario`'s own count of the feasible fits (tightened where only their turn was too
    tight) of `members` of the lattice `plans`, spread along their front."""
    with threadpool_limits(limits=1, user_api="blas"):
        _, fits = fit_lattice(scenario, plans, members, REPLAN_FIT_ROUNDS, tighten=True,
                              refit_steps=FINE_REFITS)
    genes = [f.genes if f.feasible else f.tightened for f in fits
             if f.same_class and (f.feasible or f.tightened is not None)]
    return np.array(genes).reshape(len(genes), scenario.representation().n_var)


def _fine_fit_job(plans: LatticePlans | None, kept: list[int], kept_signatures: list[tuple], known: np.ndarray | None,
                  search_free: int, front_free: int, centres: np.ndarray) -> tuple[LatticePlans, int, str] | None:
    """(the lattice plans to fit at the front's count as well, how many of them, why) or None: where the search
    runs at a coarser count than the front's, `fine_fit_plans`, NOTHING_KEPT_FINE_MEMBERS of them where nothing
    is kept (`kept`, their signatures and natural objectives `known`), NEW_CLASS_FINE_MEMBERS where members are;
    where those are None and members are kept, the `short_end_plan`."""
    if plans is None or not plans.polylines or front_free <= search_free:
        return None
    fine_plans = fine_fit_plans(plans, set(kept_signatures), search_free, centres)
    if fine_plans is not None:
        members = NEW_CLASS_FINE_MEMBERS if kept else NOTHING_KEPT_FINE_MEMBERS
        return fine_plans, members, "the search's points are sparse"
    short_end = short_end_plan(plans, known) if kept else None
    return None if short_end is None else (short_end, 1, "the kept members lost the short end")


def _with_fine_seeds(scenario: Scenario, ahead: WorkAhead, job: tuple[LatticePlans, int, str],
                     found: tuple[Solution, ...], classes: ClassRegistry) -> tuple[tuple[Solution, ...], dict]:
    """The front of the search's members `found` (at `scenario`'s count) and the `fine_seeds` of the `job`
    (`_fine_fit_job`, made by `ahead`) together, and what the fits did (run.replan.budget.fine_fits)."""
    plans, members, why = job
    fine = ahead.fine_seeds()
    found = _joined(scenario, found, fine, "seed:lattice", classes)
    return found, {"fitted": min(members, len(plans.polylines)), "feasible": len(fine),
                   "control_points": scenario.control_points, "refits": asdict(FINE_REFITS), "why": why,
                   "beside": FINE_SEEDS in ahead.beside}


def _joined(scenario: Scenario, found: tuple[Solution, ...], genes: np.ndarray, source: str,
            classes: ClassRegistry) -> tuple[Solution, ...]:
    """The front of the members `found` (at `scenario`'s count) and the rows of `genes` (their `source`)."""
    if not len(genes):
        return found
    rows = np.vstack([np.array([s.control_points[1:-1].reshape(-1) for s in found]), genes])
    return final_front(scenario, rows, [s.source for s in found] + [source] * len(genes), classes)


def _with_fine_lattice(scenario: Scenario, ahead: WorkAhead, known: np.ndarray | None,
                       found: tuple[Solution, ...], classes: ClassRegistry, reference: tuple[float, ...]
                       ) -> tuple[tuple[Solution, ...], dict]:
    """The front of the search's members `found` and fits at `scenario`'s count of the refined lattice's
    paths in corridors round the new map's lattice paths (fine_lattice.py, as a fresh run's refinement
    adds them, without its supported points, which search the whole refined map; made by `ahead`): of those
    the front would not dominate were they a little shorter, the REPLAN_FINE_LATTICE_PLANS that add the most
    hypervolume to the `known` kept members and `found`; and what it did (run.replan.budget.fine_lattice)."""
    t0 = time.perf_counter()
    held = np.array([s.objectives for s in found])
    if known is not None:
        held = np.vstack([known, held])
    paths = ahead.corridor_paths()
    if paths is None:
        return found, {"skipped": TOO_LARGE}
    open_paths = undominated(paths, held)
    chosen = sorted(gains_order(paths.subset(open_paths), held, np.asarray(reference), REPLAN_FINE_LATTICE_PLANS))
    members = ahead.members([open_paths[j] for j in chosen])
    found = _joined(scenario, found, members, "seed:fine_lattice", classes)
    return found, {"paths": len(open_paths), "searches": paths.searches, "fitted": len(chosen),
                   "feasible": len(members), "fitted_beside": ahead.beside_count("member"),
                   "seconds": round(time.perf_counter() - t0, 4)}


def reference_over(scenario: Scenario, plans: LatticePlans) -> Scenario:
    """The scenario with its reference point moved to REFERENCE_MARGIN beyond the new map's lattice paths
    (`plans`) in each objective where one of them lies beyond it. A derived point was derived on the previous
    map: after a change that lengthens every route, the new front's long and safe end lay outside it, where
    it adds no hypervolume, and the thinning dropped it (the TurtleBot3 map after an obstacle on the knee:
    0.85 of a fresh run's hypervolume at the new map's own reference, 0.98 with it). A point the scenario file
    gave stays as given; a measure's known worst (the clearance's: the vehicle's radius) stays too."""
    if not len(plans.values) or scenario.reference_source == "the scenario file":
        return scenario
    model = scenario.objective_model()
    point = []
    for column, sense, old, measure in zip(plans.values.T, model.senses, scenario.hv_reference(),
                                           (None, *model.measures)):
        if measure is not None and natural_worst(measure, scenario.radius) is not None:
            point.append(old)
        elif sense == "min":
            point.append(old if column.max() <= old else (1.0 + REFERENCE_MARGIN) * float(column.max()))
        else:
            point.append(old if column.min() >= old else (1.0 - REFERENCE_MARGIN) * float(column.min()))
    if tuple(point) == tuple(scenario.hv_reference()):
        return scenario
    source = scenario.reference_source.split(REFERENCE_EXTENDED)[0] + REFERENCE_EXTENDED
    return replace(scenario, reference_point=tuple(point), reference_source=source)


def fine_fit_plans(plans: LatticePlans, kept_classes: set[tuple], search_free: int,
                   centres: np.ndarray) -> LatticePlans | None:
    """The lattice `plans` to fit at the front's count as well (`fine_seeds`), or None: those whose class
    (signature at `centres`) is none of `kept_classes` (all of them where nothing is kept), when the search's
    `search_free` points lie more than COARSE_SEARCH_SPACING cells apart along the shortest of them."""
    spacing = np.array([polyline_length(p) for p in plans.polylines]) / (search_free + 1)
    if not (spacing > COARSE_SEARCH_SPACING).any():
        return None  # no path is long enough, whatever its class: its signature need not be taken (0.3 s)
    new = [k for k, polyline in enumerate(plans.polylines)
           if not kept_classes or signature(polyline, centres) not in kept_classes]
    return plans.subset(new) if new and spacing[new].min() > COARSE_SEARCH_SPACING else None


def short_end_plan(plans: LatticePlans, kept: np.ndarray) -> LatticePlans | None:
    """The shortest of the lattice `plans` (those no kept member dominates), to fit at the front's count as
    well (`fine_seeds`), when it is shorter than every kept member (`kept (K, M)`: their natural objectives),
    that is when the change took the front's short end; else None."""
    if not len(plans.polylines) or plans.values[0, 0] >= kept[:, 0].min():
        return None
    return plans.subset([0])


def _lost_class_seeds(rep: Representation, centres: np.ndarray, seeds: np.ndarray,
                      found: tuple[Solution, ...]) -> list[int]:
    """The rows of `seeds` whose homotopy class (signature at the new map's `centres`) no member of the
    search's front `found` has."""
    if not len(seeds):
        return []
    on_front = {signature(s.path, centres) for s in found}
    return [k for k, genes in enumerate(seeds) if signature(rep.polyline(genes), centres) not in on_front]


def shortfall_share(kept: np.ndarray | None, plans: LatticePlans | None, reference: tuple[float, ...],
                    senses: tuple[str, ...]) -> float:
    """How much of the new map's front the kept members (`kept (K, M)`: their natural objectives there) miss:
    1 - their hypervolume over that of them and the new lattice front's paths (`plans`: those no kept member
    dominates) together, at `reference`. 0 when the change broke nothing that counts and opened nothing
    better; 1 when nothing is kept."""
    if kept is None or not len(kept):
        return 1.0
    held = natural_hypervolume(kept, senses, reference)
    if plans is None or not len(plans.values):
        return 0.0
    both = natural_hypervolume(np.vstack([kept, plans.values]), senses, reference)
    return float(min(max(1.0 - held / both, 0.0), 1.0)) if both > 0.0 else 0.0


def project(fine: Representation, coarse: Representation, genes: np.ndarray) -> np.ndarray:
    """Genes (B, 2n) of `fine` as genes of the `coarse` representation whose curves, subdivided, are `fine`'s:
    each curve's least-squares projection (over dense parameters, start and goal fixed), clipped to the
    bounds. A linear map, so a whole front costs one product; the curves it gives are close, not equal (a
    search's start, not a member)."""
    if coarse.n_free == fine.n_free:
        return genes.copy()
    u = np.linspace(0.0, 1.0, 8 * fine.n_points)
    basis_fine, basis_coarse = fine.basis_at(u), coarse.basis_at(u)
    # Both curves start and end at the same points: the coarse one's inner control points are one matrix of
    # the fine one's control points, from the normal equations (a B-spline basis's Gram matrix is well
    # conditioned), for the whole front at once.
    inner = basis_coarse[:, 1:-1]
    target = basis_fine.copy()
    target[:, 0] -= basis_coarse[:, 0]
    target[:, -1] -= basis_coarse[:, -1]
    mapping = np.linalg.solve(inner.T @ inner, inner.T @ target)
    free = (mapping[None] @ fine.control_points(genes)).reshape(len(genes), -1)
    return np.clip(free, coarse.lower, coarse.upper)


def subdivided_to(rep: Representation, ctrl: np.ndarray, n_free: int) -> np.ndarray:
    """Control points (B, N, 2) of `rep` at `n_free` free points by knot insertion: the same curves."""
    while rep.n_free < n_free:
        rep, matrix = rep.subdivided()
        ctrl = matrix[None] @ ctrl
    return ctrl


def _merged(model: ObjectiveModel, previous: Front, kept: list[int], kept_signatures: list[tuple], metrics,
            found: tuple[Solution, ...], classes: ClassRegistry, reference: tuple[float, ...],
            size: int) -> tuple[Solution, ...]:
    """The new front: the non-dominated set of the kept members (as they were written, rescored: their
    objectives, clearance and class on the new map) and the search's members (`found`), sorted by length,
    thinned to `size` (the front's that the chain of replans started from) by hypervolume contribution at
    `reference` (metrics.thin_front; the descent fills the front to that size, and the kept members would
    otherwise add theirs to it, replan after replan). Only the feasible ones when any is. `model`: the new
    map's; `kept_signatures`: the kept members' classes there (in the order of `kept`); `metrics`: the
    previous members' on it."""
    natural = model.natural(metrics)
    # a search member identical to a kept one (where the search's count is the front's) is that member
    written = {previous.solutions[k].control_points.tobytes() for k in kept}
    feasible_found = [s for s in found if s.feasible and s.control_points.tobytes() not in written]
    if not kept and not feasible_found:
        return found  # nothing feasible: the search's own front, as a run without a feasible path writes it
    values = np.array([tuple(natural[k]) for k in kept] + [s.objectives for s in feasible_found])
    minimised = to_minimised(values, model.senses)
    chosen = non_dominated(minimised)
    chosen = chosen[thin_front(minimised[chosen], size,
                               to_minimised(np.array([reference]), model.senses)[0])]
    solutions = []
    for k in chosen:
        if k < len(kept):
            old = previous.solutions[kept[k]]
            solutions.append(replace(old, objectives=tuple(float(v) for v in natural[kept[k]]),
                                     source="seed:previous", refined_from=None,
                                     clearance=model.clearance(old.path),
                                     homotopy=classes.label(kept_signatures[k])))
        else:
            solutions.append(feasible_found[k - len(kept)])
    return tuple(sorted(solutions, key=lambda s: s.objectives[0]))


def search_count(previous: Front, scenario: Scenario) -> int:
    """The control-point count the run behind `previous` searched at (front.json's run.refinement, or a
    replan's record of it), where it subdivides into the front's own count; else the front's count."""
    record = previous.run.get("replan", {}).get("budget", {}).get("search_control_points")
    if record is None:
        record = ((previous.run.get("refinement") or {}).get("control_points") or {}).get("search")
    n = record if isinstance(record, int) and record > 0 else scenario.control_points
    fine = n
    while fine < scenario.control_points:
        fine = 2 * fine - 1
    return n if scenario.kind == "bspline" and fine == scenario.control_points else scenario.control_points


def gaps(plans: LatticePlans, kept: np.ndarray, senses: tuple[str, ...]) -> LatticePlans:
    """The lattice paths that no kept member dominates (`kept (K, M)`: their natural objectives): where the
    kept front has a gap, which the broken members left or a new route opens. Elsewhere a kept member
    (smooth, refined) is already better than the grid path would become, and fitting it is the seeding's
    main cost."""
    dominated = weakly_dominated(to_minimised(plans.values, senses), to_minimised(kept, senses))
    return plans.subset(np.flatnonzero(~dominated))


def _seeds(coarse: Scenario, plans: LatticePlans, pop_size: int, rng: np.random.Generator,
           options: ReplanOptions, reasons: list[str], ahead: WorkAhead) -> tuple[np.ndarray, list[str], dict]:
    """The seeding stage's seeds on the new map from the lattice `plans`, without its perturbed copies and
    random fill, fitted at the search's count (`coarse`'s: fits cost with the points they fit), the last of
    them by the process beside (`ahead`) where it made them."""
    Progress("seeding", 1, quiet=options.quiet).message(f"seeding the new map ({'; '.join(reasons)})")
    with threadpool_limits(limits=1, user_api="blas"):
        seeding = PipelineOptions(seed_with="lattice", seed=options.seed, quiet=options.quiet, seeding=REPLAN_SEEDING)
        initial = initial_population(coarse, seeding, max(pop_size // 2, 1), rng, plans, lattice_fits=ahead.seed_fit)
    chosen = [k for k, src in enumerate(initial.sources) if src.startswith("seed:")]
    if initial.report and initial.report.get("lattice"):
        initial.report["lattice"]["refits"] = asdict(REPLAN_REFITS)
        initial.report["lattice"]["fitted_beside"] = ahead.beside_count("seed fit")
    return initial.genes[chosen], [initial.sources[k] for k in chosen], initial.report


def _population(rep, genes: np.ndarray, kept: list[int], broken: list[int], seeds: np.ndarray, seed_sources: list[str],
                pop_size: int, rng: np.random.Generator, spread: float) -> tuple[np.ndarray, list[str]]:
    """NSGA-II's start, `pop_size` rows: the seeds, the broken members of `genes` (the previous members at the
    search's count; spread along the front), then copies of both perturbed by `spread` cells; with neither
    (nothing broke, nothing to seed), the kept members. Kept members stay out of a search that repairs or
    explores: they join the final front as they are, and in the search they dominated the broken members and
    the seeds of a new or lost class before these could move (the TurtleBot3 map: 0.40 of a fresh run's
    hypervolume with them, 0.61 without; a door opened on a 64 x 64 map of scattered cells, 0.961 with them,
    0.974 without; benchmarks/README.md, "Replanning on any map")."""
    members = broken if broken else kept if not len(seeds) else []
    seeds, seed_sources = seeds[:pop_size], list(seed_sources[:pop_size])
    room = pop_size - len(seeds)
    if len(members) > room:  # spread along the front (sorted by length)
        members = [members[k] for k in np.linspace(0, len(members) - 1, max(room, 0)).round().astype(int)]
    rows = [seeds, genes[members]]
    # the previous members are projections here (the search's count): perturbed, not the members themselves
    sources = seed_sources + ["perturbed:previous"] * len(members)
    room -= len(members)
    if room > 0:
        parents = np.vstack([genes[members], seeds])
        parent_sources = ["previous"] * len(members) + [src.partition(":")[2] for src in seed_sources]
        picked = rng.integers(0, len(parents), room)
        rows.append(np.clip(parents[picked] + rng.normal(0, spread, (room, parents.shape[1])), rep.lower, rep.upper))
        sources += [f"perturbed:{parent_sources[k]}" for k in picked]
    return np.vstack(rows), sources


def replan_folder(folder: str | Path, map_file: str | None = None, obstacles_file: str | None = None,
                  start: str | None = None, goal: str | None = None,
                  options: ReplanOptions = ReplanOptions()) -> Front:
    """`hybridplan replan DIR ...`: the previous folder's front repaired for the changed map and task."""
    folder = Path(folder)
    if not (folder / "front.json").is_file():
        raise InputError(f"{folder}: not a run folder (no front.json)")
    previous = read_front(folder / "front.json")
    before = scenario_of(previous, str(folder / "front.json"))
    occupancy = new_occupancy(before, map_file, obstacles_file)
    scenario = changed_scenario(before, occupancy, _point(start, before.map_frame, "--start"),
                                _point(goal, before.map_frame, "--goal"))
    front = replan(previous, scenario, options, previous_scenario=before)
    front.run["replan"]["previous"]["folder"] = str(folder)
    return front
