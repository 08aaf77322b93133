"""Robots of real size: the default pipeline with a vehicle radius against the same task at R = 0.

    python benchmarks/footprint.py [--seeds 1 2 3] [--jobs 2] [--out benchmarks/results/footprint.json]
    python benchmarks/footprint.py --figure docs/turtlebot3_footprint.png

Tasks:
- turtlebot3: the TurtleBot3 world's SLAM map (tests/data/ros/turtlebot3, 0.05 m a cell), across the pillar
  grid from (-2.0, 0.55) to (2.0, -0.55) m, potential by nav2's inflation model (inflation_radius 0.55 m,
  cost_scaling_factor 10), at a Burger's R = 0.105 m and a Waffle's 0.22 m;
- two cluttered maps made from fixed seeds (benchmarks/lattice.py's heldout-64-s10 and clutter-48-b18),
  the paper's potential, at R = 0.3 and 1.0 cell, from (1.5, 1.5) to the opposite corner's (W - 1.5, H - 1.5).
Each run with a radius is paired with the same task and seed at R = 0, the two run side by side (one a
core). Reported per task: the smallest exact clearance on the feasible front (solution.clearance, the
written path's distance to the nearest obstacle cell or the map's edge), feasible counts, wall time with
the radius over wall time without, and hypervolume over the exact lattice front of the same disc: BOA*
over the 16-connected lattice of cell centres whose moves (straight segments) keep R, exactly
(`hybridplan/seeding/lattice_seeds.py` with the radius), both at the scenario's derived reference point. Medians over
seeds; writes the JSON and prints a Markdown table.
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

from hybridplan._version import __version__

sys.path.insert(0, str(Path(__file__).parent))
import lattice as lattice_benchmark  # noqa: E402  (the cluttered maps of benchmarks/lattice.py)

TURTLEBOT = Path(__file__).resolve().parents[1] / "tests" / "data" / "ros" / "turtlebot3" / "map.yaml"
# (task, radius as given: metres for the TurtleBot3 map, cells for the others)
TASKS = (("turtlebot3", 0.105), ("turtlebot3", 0.22), ("heldout-64-s10", 0.3), ("heldout-64-s10", 1.0),
         ("clutter-48-b18", 0.3), ("clutter-48-b18", 1.0))


def scenario(task: str, radius: float):
    from hybridplan.io.scenario import with_radius
    from hybridplan.io.scenario_file import scenario_from_dict
    from hybridplan.pipeline import with_reference

    if task == "turtlebot3":
        scen = scenario_from_dict({"name": task, "map": {"file": str(TURTLEBOT)},
                                   "task": {"frame": "map", "start": [-2.0, 0.55], "goal": [2.0, -0.55]},
                                   "objectives": {"potential_model": "inflation", "inflation_radius": 0.55}},
                                  task, TURTLEBOT.parent)
    else:
        scen = lattice_benchmark.cluttered(*next(c for c in lattice_benchmark.CLUTTERED + lattice_benchmark.HELDOUT
                                                 if c[0] == task), control_points="auto")
        # one cell in from the corners (the 3 x 3 corners are free): a body of up to 1.5 cells fits there
        scen = replace(scen, start=(1.5, 1.5), goal=(scen.width - 1.5, scen.height - 1.5))
    scen = with_radius(scen, radius)
    return with_reference(replace(scen, reference_point=None))


def one_run(job: tuple[str, float, int]) -> dict:
    from hybridplan.pipeline import pipeline_options, run_pipeline

    task, radius, seed = job
    scen = scenario(task, radius)
    t0 = time.perf_counter()
    front = run_pipeline(scen, pipeline_options(seed=seed))
    wall = time.perf_counter() - t0
    from hybridplan.model.metrics import natural_hypervolume

    feasible = [s for s in front.solutions if s.feasible]
    hv = natural_hypervolume([s.objectives for s in feasible], front.senses, front.reference_point)
    return {"task": task, "radius": radius, "radius_cells": scen.radius, "seed": seed, "wall": wall,
            "feasible": len(feasible), "solutions": len(front.solutions), "hv": hv,
            "reference_point": list(front.reference_point),
            "smallest_clearance_cells": min((s.clearance for s in feasible), default=None),
            "largest_clearance_cells": max((s.clearance for s in feasible), default=None),
            "seconds": front.run["seconds"]}


def lattice_hypervolume(job: tuple[str, float]) -> float:
    from hybridplan.model.metrics import natural_hypervolume
    from hybridplan.seeding.lattice_seeds import reference_front

    scen = scenario(*job)
    values = reference_front(scen).values
    return natural_hypervolume(values, scen.objective_model().senses, scen.hv_reference())


def figure(path: Path, radius: float = 0.105, seed: int = 1) -> None:
    """The README's figure: a TurtleBot3 front in metres, the body's width (2R) along the shortest, knee and
    safest paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import shapely

    from hybridplan.io.frames import MapFrame
    from hybridplan.model.metrics import representatives
    from hybridplan.pipeline import pipeline_options, run_pipeline

    scen = scenario("turtlebot3", radius)
    front = run_pipeline(scen, pipeline_options(seed=seed))
    frame = MapFrame.from_dict(front.scenario["map_frame"])
    feasible = [s for s in front.solutions if s.feasible]
    values = np.array([s.objectives for s in feasible])
    reps = representatives(values, front.senses)
    fig, (ax, axf) = plt.subplots(1, 2, figsize=(11, 5), gridspec_kw={"width_ratios": [1.2, 1]})
    occ = scen.grid.occupancy
    (x0, y0), (x1, y1) = frame.to_map(np.array([[0.0, 0.0], [occ.shape[1], occ.shape[0]]]))
    ax.imshow(occ, origin="lower", extent=(x0, x1, y0, y1), cmap="Greys", vmin=0, vmax=1.6, interpolation="nearest")
    ax.imshow(np.ma.masked_where(occ, scen.grid.potential), origin="lower", extent=(x0, x1, y0, y1), cmap="Oranges",
              alpha=0.35, interpolation="nearest")
    for s in feasible:
        xy = frame.to_map(s.path)
        ax.plot(xy[:, 0], xy[:, 1], color="0.45", linewidth=0.4)
    chosen = {"shortest": reps.extremes[0], "knee": reps.knee, "safest": reps.extremes[1]}
    for (name, k), colour in zip(chosen.items(), ("#0072B2", "#009E73", "#D55E00")):
        xy = frame.to_map(feasible[k].path)
        body = shapely.LineString(xy).buffer(radius)  # the disc swept along the path: the robot's width
        ax.fill(*body.exterior.xy, color=colour, alpha=0.3, linewidth=0)
        ax.plot(xy[:, 0], xy[:, 1], color=colour, linewidth=1.2,
                label=f"{name}: {feasible[k].objectives[0] * frame.resolution:.2f} m long, keeps "
                      f"{feasible[k].clearance * frame.resolution:.3f} m")
        axf.scatter(*values[k], color=colour, s=60, zorder=3)
    ax.plot(*frame.to_map(np.array([scen.start]))[0], "k^")
    ax.plot(*frame.to_map(np.array([scen.goal]))[0], "k*", markersize=10)
    ax.set(xlim=(-2.3, 2.3), ylim=(-2.2, 2.2), xlabel="x (m, map frame)", ylabel="y (m)", aspect="equal",
           title=f"TurtleBot3 world, R = {radius} m: {len(feasible)} feasible paths")
    ax.legend(loc="lower left", fontsize=7)
    axf.scatter(values[:, 0], values[:, 1], s=8, color="0.3")
    axf.set(xlabel="length (cells of 0.05 m)", ylabel="potential (nav2 inflation, 0.55 m)", title="the front")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


def summarise(runs: list[dict], lattice: dict) -> list[dict]:
    """A row per task and radius from `runs` (in job order: each run with a radius, then the R = 0 run of the
    same task and seed that ran beside it) and the lattice fronts' hypervolumes."""
    pairs = list(zip(runs[0::2], runs[1::2]))
    rows = []
    for task, radius in TASKS:
        mine = [(r, p) for r, p in pairs if r["task"] == task and r["radius"] == radius]
        with_r = [r for r, _ in mine]
        unit = "m" if task == "turtlebot3" else "cells"
        scale = 0.05 if task == "turtlebot3" else 1.0
        smallest = [r["smallest_clearance_cells"] for r in with_r if r["smallest_clearance_cells"] is not None]
        rows.append({"task": task, "radius": radius, "unit": unit,
                     "smallest_clearance": min(smallest) * scale if smallest else None,
                     "median_largest_clearance": float(np.median([r["largest_clearance_cells"] or 0 for r in with_r]))
                     * scale,
                     "median_feasible": float(np.median([r["feasible"] for r in with_r])),
                     "median_feasible_at_0": float(np.median([p["feasible"] for _, p in mine])),
                     "median_wall": float(np.median([r["wall"] for r in with_r])),
                     "median_wall_ratio": float(np.median([r["wall"] / p["wall"] for r, p in mine])),
                     "lattice_hv": lattice[(task, radius)],
                     "median_hv_over_lattice": float(np.median([r["hv"] for r in with_r])) / lattice[(task, radius)]})
    return rows


def print_table(rows: list[dict]) -> None:
    print("| task | R | smallest clearance on the fronts | largest (median) | feasible (R / R = 0) | wall s | "
          "wall vs R = 0 | HV / lattice of the disc |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['task']} | {r['radius']} {r['unit']} | {r['smallest_clearance']:.4g} {r['unit']} | "
              f"{r['median_largest_clearance']:.3g} {r['unit']} | {r['median_feasible']:.0f} / "
              f"{r['median_feasible_at_0']:.0f} | {r['median_wall']:.1f} | {r['median_wall_ratio']:.2f} | "
              f"{r['median_hv_over_lattice']:.3f} |")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "footprint.json"))
    ap.add_argument("--figure", help="only draw the README's figure (a PNG path)")
    args = ap.parse_args()
    if args.figure:
        figure(Path(args.figure))
        return
    jobs = [(task, r, seed) for task, radius in TASKS for seed in args.seeds for r in (radius, 0.0)]
    with ProcessPoolExecutor(args.jobs) as pool:  # the pair (R, 0) of a task and seed side by side
        runs = list(pool.map(one_run, jobs))
        lattice = dict(zip(TASKS, pool.map(lattice_hypervolume, TASKS)))
    rows = summarise(runs, lattice)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"hybridplan": __version__, "python": platform.python_version(), "seeds": args.seeds,
                               "rows": rows, "runs": runs}, indent=1) + "\n")
    print_table(rows)

if __name__ == "__main__":
    main()
