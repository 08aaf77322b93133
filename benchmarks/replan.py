"""Replanning when the map changes: `replan` against a fresh run of the full budget on the same new map.

    python benchmarks/replan.py [--seeds 1 2] [--maps case_e heldout-64-s10 ...] [--out benchmarks/results/replan.json]
    python benchmarks/replan.py --figure docs/replan.png

Maps: case_e (the paper's, as built in), two held-out cluttered maps (benchmarks/lattice.py's heldout-64-s10
and heldout-56-b16, never tuned on), a room map (benchmarks/refinement.py's rooms-48: walls with doors) and
the TurtleBot3 pillar task (benchmarks/footprint.py: R = 0.105 m, nav2's inflation model). Each map gets a
fresh default run (the previous front), then a sequence of five changes, each on the map the one before
left, each planned twice, side by side (one a core): `replan` from the previous replan's front, and a
fresh default pipeline run on the new map. The changes, placed on the current front's paths:
  1. an obstacle (a disc of cells, 4% of the map's side across) dropped on the shortest path, halfway;
  2. one dropped on the knee path;
  3. a wall across the shortest path (15% of the side long, one cell thick): its corridor closed;
  4. obstacle cells cleared in a disc (6% of the side) around the obstacle cell nearest to the middle of
     the straight line from start to goal: a corridor opened;
  5. an obstacle dropped on the safest path.
Cells within the vehicle's radius plus two cells of the start and goal are never changed. Both runs are
timed in-process (run_pipeline / replan; no files written); hypervolume of both at one common reference
per change, the new map's own (10% beyond the worst of its lattice front, as a run derives it; the
previous map's can lie inside every path of the new map once a wall closes its routes). Reported per map
and overall: median hypervolume ratio (replan / fresh), median wall-time ratio, and whether every
replanned path is feasible on the new map.
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
import footprint  # noqa: E402
import refinement  # noqa: E402

from hybridplan._version import __version__  # noqa: E402

DATA = Path(__file__).resolve().parents[1] / "tests" / "data"
MAPS = ("case_e", "heldout-64-s10", "heldout-56-b16", "rooms-48", "turtlebot3")
CHANGES = ("drop on the shortest", "drop on the knee", "wall across the shortest", "open a corridor",
           "drop on the safest")


def base_scenario(name: str):
    from hybridplan.pipeline import with_reference

    scen = footprint.scenario("turtlebot3", 0.105) if name == "turtlebot3" else refinement.scenario(name)
    return with_reference(scen)


def _protected(scen) -> np.ndarray:
    """Cells near the start and goal, which no change touches."""
    jj, ii = np.mgrid[0:scen.height, 0:scen.width]
    centres = np.stack([ii + 0.5, jj + 0.5], axis=-1)
    keep = scen.radius + 2.0 + 0.71
    return ((np.linalg.norm(centres - np.array(scen.start), axis=-1) < keep)
            | (np.linalg.norm(centres - np.array(scen.goal), axis=-1) < keep))


def _at_fraction(path: np.ndarray, fraction: float) -> tuple[np.ndarray, np.ndarray]:
    """The point `fraction` of the way along a polyline, and the unit direction there."""
    seg = np.diff(path, axis=0)
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(seg, axis=1))])
    k = min(int(np.searchsorted(arc, fraction * arc[-1])), len(seg)) - 1
    k = max(k, 0)
    t = (fraction * arc[-1] - arc[k]) / max(arc[k + 1] - arc[k], 1e-12)
    return path[k] + t * seg[k], seg[k] / max(np.linalg.norm(seg[k]), 1e-12)


def changed_map(scen, front, change: int) -> np.ndarray:
    """The occupancy after change `change` (0-based, CHANGES) to `scen`'s map, placed on `front`'s paths."""
    from hybridplan.model.metrics import representatives

    occ = scen.grid.occupancy.copy()
    side = max(scen.width, scen.height)
    jj, ii = np.mgrid[0:scen.height, 0:scen.width]
    centres = np.stack([ii + 0.5, jj + 0.5], axis=-1)
    reps = representatives(front.values, front.senses)
    chosen = {0: reps.shortest, 1: reps.knee, 2: reps.shortest, 4: reps.safest}
    protected = _protected(scen)
    if change in (0, 1, 4):
        point, _ = _at_fraction(front.solutions[chosen[change]].path, 0.5)
        mask = np.linalg.norm(centres - point, axis=-1) <= max(1.0, 0.02 * side)
        occ |= mask & ~protected
    elif change == 2:
        point, direction = _at_fraction(front.solutions[chosen[change]].path, 0.6)
        normal = np.array([-direction[1], direction[0]])
        rel = centres - point
        mask = (np.abs(rel @ normal) <= 0.075 * side) & (np.abs(rel @ direction) <= 0.5)
        occ |= mask & ~protected
    else:
        middle = 0.5 * (np.array(scen.start) + np.array(scen.goal))
        blocked = np.argwhere(occ)
        if len(blocked):
            nearest = blocked[np.argmin(np.linalg.norm(blocked[:, ::-1] + 0.5 - middle, axis=1))]
            mask = np.linalg.norm(centres - (nearest[::-1] + 0.5), axis=-1) <= 0.06 * side
            occ &= ~(mask & ~protected)
    return occ


def warm() -> None:
    """Each worker loads (or compiles) the kernels before anything is timed: a tiny run and replan of each
    kind, one with a vehicle radius (its clearance kernels)."""
    from hybridplan.io.scenario_file import load_scenario
    from hybridplan.pipeline import pipeline_options, run_pipeline
    from hybridplan.replanning import ReplanOptions, changed_scenario, replan, scenario_of

    for scen in (load_scenario("case_e"), replace(load_scenario("case_e"), radius=0.3)):
        front = run_pipeline(scen, pipeline_options(seed=1, pop_size=12, generations=3))
        before = scenario_of(front, "warm-up")
        occ = before.grid.occupancy.copy()
        occ[30:32, 5:7] = True
        replan(front, changed_scenario(before, occ), ReplanOptions(generations=2), before)


def _hv(front, reference) -> float:
    """The hypervolume of the front's feasible members at `reference` (natural objectives)."""
    from hybridplan.model.metrics import natural_hypervolume

    return natural_hypervolume([s.objectives for s in front.solutions if s.feasible], front.senses, reference)


def fresh(job) -> dict:
    from hybridplan.pipeline import pipeline_options, run_pipeline

    scen, seed, *given = job
    t0 = time.perf_counter()
    front = run_pipeline(scen, pipeline_options(seed=seed))
    wall = time.perf_counter() - t0
    feasible = [s for s in front.solutions if s.feasible]
    return {"wall": wall, "hv": _hv(front, given[0] if given else scen.reference_point),
            "feasible": len(feasible), "solutions": len(front.solutions), "front": front}


def replanned(job) -> dict:
    from hybridplan.replanning import ReplanOptions, changed_scenario, replan, scenario_of

    previous, occupancy, seed, reference = job
    t0 = time.perf_counter()
    before = scenario_of(previous, "previous")
    front = replan(previous, changed_scenario(before, occupancy), ReplanOptions(seed=seed), before)
    wall = time.perf_counter() - t0
    feasible = [s for s in front.solutions if s.feasible]
    return {"wall": wall, "hv": _hv(front, reference),
            "feasible": len(feasible), "solutions": len(front.solutions), "front": front,
            "record": front.run["replan"], "seconds": front.run["seconds"]}


def sequence(name: str, seed: int, pool: ProcessPoolExecutor) -> list[dict]:
    from hybridplan.io.scenario import check_task
    from hybridplan.model.grid import Grid
    from hybridplan.pipeline import with_reference

    base = base_scenario(name)
    previous = fresh((base, seed))["front"]
    scen, rows = base, []
    for change in range(len(CHANGES)):
        occ = changed_map(scen, previous, change)
        try:
            check_task(Grid(occ), scen.start, scen.goal, "benchmark")
        except Exception as e:  # noqa: BLE001  (a change that cuts the map: skipped, and said)
            rows.append({"map": name, "seed": seed, "change": CHANGES[change], "skipped": str(e)})
            continue
        scen = replace(scen, grid=Grid(occ, scen.grid.constants))
        # one reference for both fronts of this change: the new map's own (10% beyond its lattice front's
        # worst): the previous map's can lie inside every path of the new map after a wall closes its routes
        reference = with_reference(replace(scen, reference_point=None)).reference_point
        a = pool.submit(replanned, (previous, occ, seed, reference))
        b = pool.submit(fresh, (scen, seed, reference))
        r, f = a.result(), b.result()
        model = scen.objective_model()
        independent = all(bool(model.certify(s.path)) for s in r["front"].solutions if s.feasible)
        rows.append({"map": name, "seed": seed, "change": CHANGES[change],
                     "cells_added": r["record"]["change"]["cells_added"],
                     "cells_removed": r["record"]["change"]["cells_removed"],
                     "replan_wall": r["wall"], "fresh_wall": f["wall"], "replan_hv": r["hv"], "fresh_hv": f["hv"],
                     "hv_ratio": r["hv"] / f["hv"] if f["hv"] > 0 else None, "wall_ratio": r["wall"] / f["wall"],
                     "replan_feasible": r["feasible"], "replan_solutions": r["solutions"],
                     "all_feasible": r["feasible"] == r["solutions"] and independent,
                     "kept": r["record"]["members"]["kept"], "seeded": bool(r["record"]["seeded_because"]),
                     "replan_seconds": r["seconds"]})
        print(f"{name} seed {seed} {CHANGES[change]}: HV {rows[-1]['hv_ratio'] or 0:.3f}, wall "
              f"{rows[-1]['wall_ratio']:.2f} ({r['wall']:.1f} / {f['wall']:.1f} s), kept {rows[-1]['kept']}, "
              f"seeded {rows[-1]['seeded']}", flush=True)
        previous = r["front"]
    return rows


def figure(path: Path, name: str = "case_e", seed: int = 1) -> None:
    """The README's figure: the previous front and the replanned one on one map, after an obstacle lands on
    the shortest path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    base = base_scenario(name)
    previous = fresh((base, seed))["front"]
    occ = changed_map(base, previous, 0)
    new = replanned((previous, occ, seed, base.reference_point))
    fig, (ax, axf) = plt.subplots(1, 2, figsize=(12, 5.2), gridspec_kw={"width_ratios": [1.1, 1]})
    h, w = occ.shape
    added = occ & ~base.grid.occupancy
    ax.imshow(np.where(base.grid.occupancy, 1.0, np.nan), origin="lower", extent=(0, w, 0, h), cmap="Greys",
              vmin=0, vmax=1.2, interpolation="nearest")
    ax.imshow(np.where(added, 1.0, np.nan), origin="lower", extent=(0, w, 0, h), cmap="Reds", vmin=0, vmax=1.2,
              interpolation="nearest")
    for s in previous.solutions:
        ax.plot(*s.path.T, color="0.55", linewidth=0.6, linestyle="--")
    kept = [s for s in new["front"].solutions if s.source == "seed:previous"]
    fresh_members = [s for s in new["front"].solutions if s.source != "seed:previous"]
    for s in fresh_members:
        ax.plot(*s.path.T, color="#0072B2", linewidth=0.8)
    for s in kept:
        ax.plot(*s.path.T, color="#009E73", linewidth=0.8)
    ax.set(xlim=(0, w), ylim=(0, h), aspect="equal", xlabel="x (cells)", ylabel="y (cells)",
           title=f"{name}: an obstacle (red) on the shortest path")
    values = previous.values
    axf.scatter(values[:, 0], values[:, 1], s=8, color="0.55", label=f"previous front ({len(values)})")
    for group, colour, label in ((fresh_members, "#0072B2", "replanned: new or repaired"),
                                 (kept, "#009E73", "replanned: kept unchanged")):
        if group:
            v = np.array([s.objectives for s in group])
            axf.scatter(v[:, 0], v[:, 1], s=10, color=colour, label=f"{label} ({len(group)})")
    axf.set(xlabel="length (cells)", ylabel=previous.names[1],
            title=f"replan {new['wall']:.1f} s; HV {new['hv']:.1f} at the previous reference")
    axf.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


# --- held out: maps outside the set above, three kinds of change, the warm Planner -----------------------

HELDOUT_MAPS = ("random-64-64-20", "room-64-64-8", "maze-32-32-2", "den312d", "turtlebot3", "rooms-256")
HELDOUT_CHANGES = ("block on the shortest", "corridor closed", "door opened")
BLOCK = 4  # cells: the block's side (the 4 x 4)
WALL_REACH = 0.25  # of the map's side: how far a closing wall reaches either way from the shortest path
DOOR_HALF_WIDTH = 1.5  # cells either side of the straight start-goal line that a door clears
DOOR_LENGTH = 0.1  # of the map's side: the door's length along that line


def heldout_scenario(name: str, folder: Path) -> Path:
    """The map's scenario file: the drivable benchmark's task (the paper's potential; nav2's inflation model
    and R = 0.105 m on the TurtleBot3 map); rooms-256, room-64-64-8 tiled 4 x 4 (256 x 256 cells), corner
    to corner."""
    import drivable

    if name != "rooms-256":
        return drivable.scenario_file(name, folder)
    from hybridplan.io.maps import load_map, occupancy_to_rows

    occ = np.tile(load_map(DATA / "movingai" / "room-64-64-8.map").occupancy, (4, 4))
    free = np.argwhere(~occ)  # (j, i)
    start = [float(v) + 0.5 for v in free[np.argmin(free.sum(axis=1))][::-1]]
    goal = [float(v) + 0.5 for v in free[np.argmax(free.sum(axis=1))][::-1]]
    path = folder / "rooms-256.toml"
    path.write_text('name = "rooms-256"\n[map]\nrows = [' + ", ".join(f'"{r}"' for r in occupancy_to_rows(occ))
                    + f"]\n[task]\nstart = {start}\ngoal = {goal}\n")
    return path


def _free_run(occ: np.ndarray, point: np.ndarray, direction: np.ndarray, reach: float) -> list[tuple[int, int]]:
    """The cells (j, i) from `point` along `direction` (a unit vector), in steps of a quarter cell, up to the
    first obstacle cell or `reach` cells or the map's edge."""
    h, w = occ.shape
    cells = []
    for t in np.arange(0.0, reach, 0.25):
        x, y = point + t * direction
        i, j = int(np.floor(x)), int(np.floor(y))
        if not (0 <= i < w and 0 <= j < h) or occ[j, i]:
            break
        if (j, i) not in cells:
            cells.append((j, i))
    return cells


def heldout_change(scen, front, change: str) -> np.ndarray | None:
    """The occupancy after `change` to `scen`'s map, placed on `front`'s paths, the first of its candidate
    places that leaves the goal reachable (None when none does):
    - block on the shortest: a BLOCK x BLOCK block of cells centred on the shortest path, halfway along it
      (else at 0.4, 0.6, 0.3, 0.7, ...);
    - corridor closed: at the narrowest place of the shortest path's middle three fifths (the free run
      across it, both ways, shortest; else the next narrowest), a wall two cells thick across it, from
      obstacle to obstacle (at most WALL_REACH of the side either way);
    - door opened: the obstacle cells within DOOR_HALF_WIDTH of the straight start-goal line, in a stretch
      DOOR_LENGTH of the side long centred on the blocked cell of that line nearest its middle, cleared.
    Cells within the vehicle's radius plus two cells of the start and goal are never changed."""
    from hybridplan.model.grid import Grid

    occ = scen.grid.occupancy.copy()
    h, w = occ.shape
    side = max(h, w)
    protected = _protected(scen)
    shortest = front.solutions[0].path
    candidates = []
    if change == "block on the shortest":
        for fraction in (0.5, 0.4, 0.6, 0.3, 0.7, 0.2, 0.8):
            point, _ = _at_fraction(shortest, fraction)
            i, j = int(np.floor(point[0])), int(np.floor(point[1]))
            block = np.zeros_like(occ)
            block[max(j - BLOCK // 2, 0):j + BLOCK - BLOCK // 2, max(i - BLOCK // 2, 0):i + BLOCK - BLOCK // 2] = True
            candidates.append(occ | (block & ~protected))
    elif change == "corridor closed":
        places = []
        for fraction in np.linspace(0.2, 0.8, 25):
            point, direction = _at_fraction(shortest, fraction)
            normal = np.array([-direction[1], direction[0]])
            width = sum(len(_free_run(occ, point, sign * normal, WALL_REACH * side)) for sign in (1.0, -1.0))
            places.append((width, fraction, point, direction, normal))
        for _, _, point, direction, normal in sorted(places, key=lambda p: p[:2]):
            wall = np.zeros_like(occ)
            for offset in (0.0, 0.6):  # two cells thick: a wall at an angle leaves no diagonal gap
                for sign in (1.0, -1.0):
                    for j, i in _free_run(occ, point + offset * direction, sign * normal, WALL_REACH * side):
                        wall[j, i] = True
            candidates.append(occ | (wall & ~protected))
    else:
        start, goal = np.array(scen.start), np.array(scen.goal)
        along = (goal - start) / np.linalg.norm(goal - start)
        ts = np.arange(0.0, np.linalg.norm(goal - start), 0.25)
        line = start + ts[:, None] * along
        blocked = [t for t, (x, y) in zip(ts, line) if occ[min(int(y), h - 1), min(int(x), w - 1)]]
        if blocked:
            middle = blocked[int(np.argmin(np.abs(np.array(blocked) - 0.5 * ts[-1])))]
            jj, ii = np.mgrid[0:h, 0:w]
            rel = np.stack([ii + 0.5, jj + 0.5], axis=-1) - start
            t = rel @ along
            off = np.abs(rel @ np.array([-along[1], along[0]]))
            door = (off <= DOOR_HALF_WIDTH) & (np.abs(t - middle) <= 0.5 * DOOR_LENGTH * side)
            candidates.append(occ & ~(door & ~protected))
    for new in candidates:
        if Grid(new).connected(scen.start, scen.goal):
            return new
    return None


def _write_map(occ: np.ndarray, path: Path) -> None:
    """A Moving AI .map of `occ` (the command's --map): the top row first."""
    rows = ["".join("@" if c else "." for c in row) for row in occ[::-1]]
    path.write_text(f"type octile\nheight {occ.shape[0]}\nwidth {occ.shape[1]}\nmap\n" + "\n".join(rows) + "\n")


def _command(args: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "hybridplan", *args, "--quiet"], check=True, capture_output=True)
    return time.perf_counter() - t0


def heldout_map(job: tuple[str, int, str]) -> list[dict]:
    """One map's rows: a warm Planner's fresh plan (the base), then each change applied to the base alone,
    planned four ways, one after the other in this process: Planner.update + Planner.replan (a copy of the
    warm base planner), the one-shot hybridplan.replan of the base front, a fresh Planner.plan of the changed
    scenario, and the command (`hybridplan replan BASE --map FILE`, its own process, report included)."""
    import copy

    import hybridplan
    from hybridplan.io.scenario import check_task
    from hybridplan.io.scenario_file import load_scenario
    from hybridplan.model.grid import Grid
    from hybridplan.pipeline import with_reference

    name, seed, work = job
    folder = Path(work) / f"{name}-{seed}"
    folder.mkdir(parents=True, exist_ok=True)
    scen_file = heldout_scenario(name, folder)
    scen = load_scenario(str(scen_file))
    planner = hybridplan.Planner(scen, seed=seed)
    t0 = time.perf_counter()
    base = planner.plan()
    base_wall = time.perf_counter() - t0
    base.write(folder / "base")
    command_fresh = _command(["pipeline", str(scen_file), "--seed", str(seed), "--out", str(folder / "fresh-cmd")])
    rows = []
    for change in HELDOUT_CHANGES:
        occ = heldout_change(scen, base, change)
        row = {"map": name, "seed": seed, "change": change, "base_wall": base_wall,
               "base_solutions": len(base.solutions)}
        if occ is None:
            rows.append({**row, "skipped": "no place for it that leaves the goal reachable (or, for a door, no "
                                           "obstacle on the straight start-goal line)"})
            continue
        changed = replace(scen, grid=Grid(occ, scen.grid.constants), reference_point=None)
        try:  # connected: a closed corridor may cut the map
            check_task(changed.grid, scen.start, scen.goal, "benchmark")
        except Exception as e:  # noqa: BLE001  (a change that cuts the map: skipped, and said)
            rows.append({**row, "skipped": str(e)})
            continue
        warm = copy.copy(planner)
        t0 = time.perf_counter()
        warm.update(occupancy=occ)
        replanned = warm.replan()
        warm_wall = time.perf_counter() - t0
        t0 = time.perf_counter()
        one_shot = hybridplan.replan(base, occ, seed=seed)
        one_shot_wall = time.perf_counter() - t0
        t0 = time.perf_counter()
        fresh = hybridplan.Planner(changed, seed=seed).plan()
        fresh_wall = time.perf_counter() - t0
        _write_map(occ, folder / f"{change.replace(' ', '-')}.map")
        command = _command(["replan", str(folder / "base"), "--map", str(folder / f"{change.replace(' ', '-')}.map"),
                            "--seed", str(seed), "--out", str(folder / f"{change.replace(' ', '-')}-replan")])
        # one reference for all: the changed map's own, as a fresh run derives it (10% beyond its lattice front)
        reference = with_reference(changed).reference_point
        model = changed.objective_model()
        same = (len(replanned.solutions) == len(one_shot.solutions)
                and all(np.array_equal(a.control_points, b.control_points)
                        for a, b in zip(replanned.solutions, one_shot.solutions)))
        rows.append({**row, "cells_added": int((occ & ~scen.grid.occupancy).sum()),
                     "cells_removed": int((scen.grid.occupancy & ~occ).sum()),
                     "hv_ratio": _hv(replanned, reference) / _hv(fresh, reference),
                     "replan_solutions": len(replanned.solutions), "fresh_solutions": len(fresh.solutions),
                     "planner_wall": warm_wall, "one_shot_wall": one_shot_wall, "fresh_wall": fresh_wall,
                     "command_wall": command, "command_fresh_wall": command_fresh,
                     "planner_ratio": warm_wall / fresh_wall, "one_shot_ratio": one_shot_wall / fresh_wall,
                     "command_ratio": command / command_fresh, "planner_equals_one_shot": bool(same),
                     "all_feasible": all(s.feasible and bool(model.certify(s.path)) for s in replanned.solutions),
                     "kept": replanned.run["replan"]["members"]["kept"],
                     "generations": replanned.run["replan"]["budget"]["generations"],
                     "replan_seconds": replanned.run["seconds"]})
        r = rows[-1]
        print(f"{name} seed {seed} {change}: HV {r['hv_ratio']:.3f}, size {r['replan_solutions']}/"
              f"{r['fresh_solutions']}, Planner.replan {warm_wall:.2f} s ({r['planner_ratio']:.2f} of "
              f"{fresh_wall:.2f}), one-shot {one_shot_wall:.2f} s, command {command:.2f} s "
              f"({r['command_ratio']:.2f}), kept {r['kept']}, generations {r['generations']}", flush=True)
    return rows


def heldout_part(args) -> None:
    work = Path(tempfile.mkdtemp(prefix="replan-heldout-"))
    jobs = [(name, seed, str(work)) for name in args.maps for seed in args.seeds]
    t0 = time.perf_counter()
    rows = []
    with ProcessPoolExecutor(args.jobs, initializer=warm) as pool:
        for result in pool.map(heldout_map, jobs):
            rows += result
    done = [r for r in rows if "skipped" not in r]
    print("| map | change | HV replan / fresh | front sizes replan / fresh | Planner.replan / fresh (s) | "
          "one-shot (s) | command / fresh command (s) |")
    print("|---|---|---|---|---|---|---|")
    for r in done:
        print(f"| {r['map']} | {r['change']} | {r['hv_ratio']:.3f} | {r['replan_solutions']} / {r['fresh_solutions']} "
              f"| {r['planner_wall']:.2f} / {r['fresh_wall']:.2f} ({r['planner_ratio']:.2f}) "
              f"| {r['one_shot_wall']:.2f} "
              f"| {r['command_wall']:.1f} / {r['command_fresh_wall']:.1f} ({r['command_ratio']:.2f}) |")
    hv = [r["hv_ratio"] for r in done]
    ratio = [r["planner_ratio"] for r in done]
    small = [r["planner_wall"] for r in done if r["map"] in ("random-64-64-20", "room-64-64-8")]
    print(f"HV ratio: median {np.median(hv):.3f}, min {min(hv):.3f}; Planner.replan / fresh Planner.plan: median "
          f"{np.median(ratio):.3f}, max {max(ratio):.3f}; on the 64 x 64 maps at most {max(small, default=0):.2f} s; "
          f"Planner = one-shot on every change: {all(r['planner_equals_one_shot'] for r in done)}; every replanned "
          f"path feasible: {all(r['all_feasible'] for r in done)}")
    for r in rows:
        if "skipped" in r:
            print(f"skipped: {r['map']} seed {r['seed']} {r['change']}: {r['skipped']}")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"version": __version__, "machine": platform.machine(), "seeds": args.seeds,
                               "seconds": time.perf_counter() - t0, "rows": rows}, indent=1) + "\n")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--part", choices=["sequence", "heldout"], default="sequence")
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--maps", nargs="+", default=None)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", default=None)
    ap.add_argument("--figure", default=None, help="draw the README's figure to this file and stop")
    args = ap.parse_args()
    if args.figure:
        figure(Path(args.figure))
        return
    results = Path(__file__).parent / "results"
    if args.part == "heldout":
        args.maps = args.maps or list(HELDOUT_MAPS)
        args.out = args.out or str(results / "replan_heldout.json")
        heldout_part(args)
        return
    args.maps = args.maps or list(MAPS)
    args.out = args.out or str(results / "replan.json")
    rows = []
    t0 = time.perf_counter()
    with ProcessPoolExecutor(2, initializer=warm) as pool:
        for name in args.maps:
            for seed in args.seeds:
                rows += sequence(name, seed, pool)
    done = [r for r in rows if "skipped" not in r]
    print("| map | changes | median HV replan / fresh | worst | median wall replan / fresh | all feasible |")
    print("|---|---|---|---|---|---|")
    for name in [*args.maps, "all"]:
        mine = [r for r in done if name in ("all", r["map"])]
        hv = [r["hv_ratio"] for r in mine if r["hv_ratio"] is not None]
        print(f"| {name} | {len(mine)} | {np.median(hv):.3f} | {min(hv):.3f} | "
              f"{np.median([r['wall_ratio'] for r in mine]):.2f} | {all(r['all_feasible'] for r in mine)} |")
    skipped = [r for r in rows if "skipped" in r]
    if skipped:
        print(f"skipped (the change cut the map): {len(skipped)}")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"version": __version__, "machine": platform.machine(), "seeds": args.seeds,
                               "seconds": time.perf_counter() - t0, "rows": rows}, indent=1) + "\n")


if __name__ == "__main__":
    main()
