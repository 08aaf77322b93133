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
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
import footprint  # noqa: E402
import refinement  # noqa: E402

from hybridplan._version import __version__  # noqa: E402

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


def fresh(job) -> dict:
    from hybridplan.model.metrics import natural_hypervolume
    from hybridplan.pipeline import pipeline_options, run_pipeline

    scen, seed, *given = job
    t0 = time.perf_counter()
    front = run_pipeline(scen, pipeline_options(seed=seed))
    wall = time.perf_counter() - t0
    feasible = [s for s in front.solutions if s.feasible]
    return {"wall": wall, "hv": natural_hypervolume([s.objectives for s in feasible], front.senses,
                                                    given[0] if given else scen.reference_point),
            "feasible": len(feasible), "solutions": len(front.solutions), "front": front}


def replanned(job) -> dict:
    from hybridplan.model.metrics import natural_hypervolume
    from hybridplan.replanning import ReplanOptions, changed_scenario, replan, scenario_of

    previous, occupancy, seed, reference = job
    t0 = time.perf_counter()
    before = scenario_of(previous, "previous")
    front = replan(previous, changed_scenario(before, occupancy), ReplanOptions(seed=seed), before)
    wall = time.perf_counter() - t0
    feasible = [s for s in front.solutions if s.feasible]
    return {"wall": wall, "hv": natural_hypervolume([s.objectives for s in feasible], front.senses, reference),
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


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--maps", nargs="+", default=list(MAPS))
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "replan.json"))
    ap.add_argument("--figure", default=None, help="draw the README's figure to this file and stop")
    args = ap.parse_args()
    if args.figure:
        figure(Path(args.figure))
        return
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
