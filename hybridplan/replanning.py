"""`hybridplan replan`: a front repaired from the previous one after the map changed (the module is
named replanning so that `hybridplan.replan` stays the API function).

The previous run folder holds everything a run needs: the map, the task, the representation and the
search's settings are in front.json's scenario and run. The repair, in order:

1. rescore: every previous member, rebuilt from its control points, is scored on the new map. Those still
   feasible as written are kept as they are (source `seed:previous`), with their homotopy labels.
2. seed where a route may have changed: when cells were freed (a corridor may have opened), the start or
   goal moved, or members broke, the lattice's seeds on the new map join; when no previous member is
   feasible any more, OMPL's too (on a short budget); when every member is kept, no seeding. Seeds are
   fitted at the previous run's search count and subdivided exactly into the front's.
3. search: NSGA-II from the kept members, the broken ones (the penalty grows with how far they cross the
   new obstacles, so the search moves them out: the repair), the seeds, and perturbed copies of the kept
   ones, for REPLAN_SHARE of the full run's generations (at least MIN_GENERATIONS; after a chain of
   replans, still of the run the chain started from).
4. refine: the members that are new (not kept unchanged) descend on the exact objectives, as in the
   pipeline; a kept member was already refined on a map that, near it, has not changed.
The final front is the non-dominated set of all of them, feasible on the new map as written.
"""

from __future__ import annotations

import math
import time
import tomllib
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

from hybridplan.errors import InputError
from hybridplan.front import Front, Solution, read_front, scenario_summary
from hybridplan.io.frames import MapFrame
from hybridplan.io.maps import load_map, rows_to_occupancy
from hybridplan.io.scenario import Operators, Scenario, check_radius, check_task
from hybridplan.io.shapes import parse_obstacles, rasterise
from hybridplan.model.grid import FieldConstants, Grid
from hybridplan.model.metrics import non_dominated, to_minimised
from hybridplan.model.objectives import stacked
from hybridplan.pipeline import (
    PipelineOptions,
    _feasible_if_any,
    _solutions,
    front_rows,
    initial_population,
    refine_front,
)
from hybridplan.progress import Progress
from hybridplan.refine.options import RefineOptions
from hybridplan.search.optimize import run_nsga2
from hybridplan.seeding.homotopy import ClassRegistry, representative_points, signature
from hybridplan.seeding.lattice_seeds import lattice_plans
from hybridplan.seeding.stage import SeedOptions

REPLAN_SHARE = 0.2  # of the full run's generations: the search starts from a front, not from nothing
MIN_GENERATIONS = 20
# OMPL's budget when nothing is kept (the lattice is exact): plans and planner iterations (about 2 s on a 1024 x
# 1024 map; on 64 x 64 maps 12 plans take a few thousand), counts so that a replan repeats
REPLAN_SEED_TRIES, REPLAN_SEED_ITERATIONS = 12, 100_000
PERTURBATION = 0.02  # of the map's size: the spread of the perturbed copies that fill the population


@dataclass(frozen=True)
class ReplanOptions:
    generations: int | None = None  # None: REPLAN_SHARE of the full run's
    seed: int = 1
    refine: bool = True
    quiet: bool = True


def scenario_of(front: Front, where: str) -> Scenario:
    """The scenario a front was planned on, rebuilt from front.json alone (map, task, representation at the
    front's own control-point count, search settings, reference point, vehicle)."""
    s, run = front.scenario, front.run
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


def changed_scenario(previous: Scenario, occupancy: np.ndarray, start=None, goal=None) -> Scenario:
    """The previous scenario on the new map (and task), checked as a scenario file is: a start or goal in an
    obstacle, within the vehicle's radius of one, or a goal no route reaches is an InputError."""
    grid = Grid(occupancy, previous.grid.constants)
    start = previous.start if start is None else start
    goal = previous.goal if goal is None else goal
    check_task(grid, start, goal, "replan")
    metres = previous.map_frame.resolution if previous.map_frame is not None else None
    check_radius(grid, start, goal, previous.radius, "replan", "the vehicle's radius", metres)
    return replace(previous, grid=grid, start=tuple(start), goal=tuple(goal))


def _registry(previous: Front, scenario: Scenario, kept: list[int]) -> ClassRegistry:
    """Homotopy labels that survive: each kept member's class on the new map takes its previous label, and
    new classes are numbered after the previous ones."""
    registry = ClassRegistry()
    centres = representative_points(scenario.grid)
    for k in kept:
        sol = previous.solutions[k]
        sig = signature(sol.path, centres)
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
    classes = _registry(previous, scenario, kept)
    seconds["rescore"] = time.perf_counter() - t0

    before = previous_scenario.grid.occupancy if previous_scenario is not None else None
    added = int((scenario.grid.occupancy & ~before).sum()) if before is not None else None
    removed = int((before & ~scenario.grid.occupancy).sum()) if before is not None else None
    previous_classes = {s.homotopy for s in previous.solutions if s.homotopy}
    kept_classes = {previous.solutions[k].homotopy for k in kept}
    # Seeds only where a route may have changed: the lattice's (exact, and cheap at the search's count) when
    # cells were freed (a corridor may have opened), the start or goal moved, or members broke (their route
    # narrowed or closed); OMPL's too when no previous member is feasible any more. A kept member is
    # feasible, so the new front has a feasible path whenever a member was kept.
    reasons = ([f"{removed} cell(s) freed"] if removed else []) + (["the start or goal moved"] if moved_ends else [])
    if broken:  # the routes those members used are narrowed or closed: another class may now be better
        reasons.append(f"{len(broken)} previous member(s) not feasible on the new map")
    pop_size = scenario.pop_size
    rng = np.random.default_rng(options.seed)
    # the share is of the full budget: the previous run's, or the full run's that a chain of replans started from
    full = previous.run.get("replan", {}).get("budget", {}).get("full_generations", previous.run["generations"])
    generations = options.generations or max(MIN_GENERATIONS, math.ceil(REPLAN_SHARE * full))
    reference = scenario.hv_reference()
    search_model = scenario.objective_model(search=True)
    t0 = time.perf_counter()
    coarse_count = search_count(previous, scenario)
    seeds, seed_sources, seeding_report = (
        _seeds(scenario, coarse_count, "rrt" if not kept else "lattice", pop_size, rng, options, reasons) if reasons
        else (np.zeros((0, genes.shape[1])), [], None))
    seconds["seeding"] = time.perf_counter() - t0

    # The initial population: kept members, broken ones, seeds, then perturbed copies of the kept ones.
    population, start_sources = _population(rep, genes, kept, broken, seeds, seed_sources, pop_size, rng,
                                            PERTURBATION * max(scenario.width, scenario.height))
    result = run_nsga2(rep, search_model, scenario.operators, len(population), generations, options.seed, reference,
                       initial=population, quiet=options.quiet)
    seconds["nsga2"] = result.seconds
    t0 = time.perf_counter()
    pool = np.vstack([genes[kept], result.genes])
    origin = {row.tobytes(): src for row, src in zip(population, start_sources)}
    pool_sources = ["seed:previous"] * len(kept) + [origin.get(row.tobytes(), "nsga2") for row in result.genes]
    pool_metrics = stacked(metrics.rows(kept), model.measure_genes(rep, result.genes))  # kept: measured above
    solutions = _front_of(scenario, pool, pool_metrics, pool_sources, classes,
                          {genes[k].tobytes(): previous.solutions[k] for k in kept})
    seconds["scoring"] = time.perf_counter() - t0

    refinement = None
    if options.refine and solutions and all(s.feasible for s in solutions):
        t0 = time.perf_counter()
        fresh = tuple(s for s in solutions if s.source != "seed:previous")
        if fresh:
            Progress("refine", 1, quiet=options.quiet).message(f"refining the {len(fresh)} new members")
            # at the front's own control-point count, which the kept members have
            _, refined, refinement = refine_front(scenario, fresh, classes, RefineOptions(), result.evaluations,
                                                  subdivide=False)
            merged = [s for s in solutions if s.source == "seed:previous"] + [s for s in refined if s.feasible]
            values = to_minimised(np.array([s.objectives for s in merged]), model.senses)
            solutions = tuple(sorted((merged[k] for k in non_dominated(values)), key=lambda s: s.objectives[0]))
        seconds["refine"] = time.perf_counter() - t0

    on_front = {s.homotopy for s in solutions}
    kept_on_front = sum(s.source == "seed:previous" for s in solutions)
    run = {
        **{k: v for k, v in previous.run.items() if k not in ("seeding", "refinement", "seconds", "replan")},
        "seed": options.seed, "generations": generations, "evaluations": result.evaluations,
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
            "budget": {"generations": generations, "full_generations": full, "search_control_points": coarse_count,
                       "rule": f"{REPLAN_SHARE:g} x the full run's generations ({full}), at least {MIN_GENERATIONS}"},
        },
    }
    return Front(scenario_summary(scenario), dict(zip(model.names, model.senses)), solutions, run, reference,
                 result.history)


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


def _seeds(scenario: Scenario, coarse_count: int, seed_with: str, pop_size: int, rng: np.random.Generator,
           options: ReplanOptions, reasons: list[str]) -> tuple[np.ndarray, list[str], dict]:
    """The seeding stage's seeds on the new map (`seed_with` lattice, or rrt: OMPL with the lattice, on a
    short budget), without its perturbed copies and random fill. They are fitted at `coarse_count` (the
    search's count: fits cost with the points they fit) and subdivided, exactly, into the front's count."""
    Progress("seeding", 1, quiet=options.quiet).message(f"seeding the new map ({'; '.join(reasons)})")
    coarse = replace(scenario, control_points=coarse_count)
    with threadpool_limits(limits=1, user_api="blas"):
        seeding = PipelineOptions(seed_with=seed_with, seed=options.seed, quiet=options.quiet,
                                  seeding=SeedOptions(tries=REPLAN_SEED_TRIES, iterations=REPLAN_SEED_ITERATIONS))
        initial = initial_population(coarse, seeding, max(pop_size // 2, 1), rng, lattice_plans(scenario))
    chosen = [k for k, src in enumerate(initial.sources) if src.startswith("seed:")]
    rep = coarse.representation()
    ctrl = rep.control_points(initial.genes[chosen])
    while rep.n_free < scenario.control_points:  # knot insertion: the same curves at twice the points
        rep, matrix = rep.subdivided()
        ctrl = matrix[None] @ ctrl
    return ctrl[:, 1:-1].reshape(len(ctrl), -1), [initial.sources[k] for k in chosen], initial.report


def _population(rep, genes: np.ndarray, kept: list[int], broken: list[int], seeds: np.ndarray, seed_sources: list[str],
                pop_size: int, rng: np.random.Generator, spread: float) -> tuple[np.ndarray, list[str]]:
    """NSGA-II's start, `pop_size` rows: up to half of it kept members (spread along the front: every kept
    member joins the final front's candidates anyway), the seeds, broken members (spread likewise), then
    copies of the kept members (of all, if none is kept) perturbed by `spread` cells."""

    def spread_out(members: list[int], room: int) -> list[int]:
        if len(members) <= room:
            return members
        return [members[k] for k in np.linspace(0, len(members) - 1, max(room, 0)).round().astype(int)]

    room = pop_size
    kept_rows = spread_out(kept, pop_size // 2) if broken or len(seeds) else spread_out(kept, pop_size)
    room -= len(kept_rows)
    seeds, seed_sources = seeds[:room], seed_sources[:room]
    room -= len(seeds)
    broken_rows = spread_out(broken, room)
    room -= len(broken_rows)
    rows = [genes[kept_rows], seeds, genes[broken_rows]]
    sources = ["seed:previous"] * len(kept_rows) + list(seed_sources) + ["perturbed:previous"] * len(broken_rows)
    if room > 0:
        parents = genes[kept] if kept else genes
        extra = parents[rng.integers(0, len(parents), room)]
        rows.append(np.clip(extra + rng.normal(0, spread, extra.shape), rep.lower, rep.upper))
        sources += ["perturbed:previous"] * room
    return np.vstack(rows), sources


def _front_of(scenario: Scenario, genes: np.ndarray, metrics, sources: list[str], classes: ClassRegistry,
              kept: dict[bytes, Solution]):
    """The exactly scored non-dominated set of `genes` (feasible ones, when any is), sorted by length. A row
    that is a kept member (`kept`, by its genes' bytes) reuses that member's written path, already certified
    on the new map: only its objectives and clearance are new."""
    model = scenario.objective_model()
    natural = model.natural(metrics)
    chosen = front_rows(model, metrics)
    # one of each identical row: a kept member is also in the search's final population
    _, first = np.unique(genes[chosen], axis=0, return_index=True)
    chosen = chosen[np.sort(first)]
    reused = [k for k in chosen if genes[k].tobytes() in kept]
    new = np.array([k for k in chosen if genes[k].tobytes() not in kept], dtype=np.int64)
    centres = representative_points(scenario.grid)
    solutions = [replace(kept[genes[k].tobytes()], objectives=tuple(float(v) for v in natural[k]),
                         source="seed:previous", refined_from=None,
                         clearance=model.clearance(kept[genes[k].tobytes()].path),
                         homotopy=classes.label(signature(kept[genes[k].tobytes()].path, centres)))
                 for k in reused]
    if len(new):
        solutions += _solutions(scenario, genes[new], metrics.rows(new), [sources[k] for k in new], classes,
                                [None] * len(new))
    return _feasible_if_any(tuple(sorted(solutions, key=lambda s: s.objectives[0])))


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
