"""Lattice seeding: the final front's hypervolume as a fraction of the lattice front's, per seeding arm
(random, OMPL only, lattice only, both) and per representation (the scenario's fixed count, "auto").

    python benchmarks/lattice.py [--seeds 1 2 3 4 5] [--jobs 2] [--maps cases movingai cluttered heldout]
                                 [--arms random rrt-only lattice rrt] [--reps fixed auto]

Scenarios:
- cases: the paper's case_a ... case_e at their own budgets and counts ("fixed" is the paper's count);
- movingai: the Moving AI maps of tests/data (potential, B-spline, non-monotone, 100 x 500, fixed = 8 free
  points), each on the longest connected query among the first ten lines of its .scen file;
- cluttered: four maps made here from fixed seeds: single cells or 2 x 2 blobs, 12-22% of cells
  blocked, 48 x 48 and 64 x 64, start and goal in opposite corners;
- heldout: four more made the same way (single cells, 2 x 2 and 3 x 3 blobs, 10-18%, 40 to 64 a side)
  after every choice was settled, to check them on maps nothing was tuned on.

The denominator is the hypervolume of the exact lattice front (BOA*, `hybridplan/seeding/lattice_seeds.py`) for
potential scenarios; for hindrance and visibility (case_c, case_d) it is the lattice's supported front
(the seeding stand-in), scored exactly, and the table marks it. Every front is scored exactly at the
scenario's one reference point. Writes results/lattice.json and prints Markdown tables of medians.
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path

import numpy as np

from hybridplan._version import __version__
from hybridplan.io.maps import load_map, load_scen, occupancy_to_rows
from hybridplan.io.scenario_file import load_scenario, scenario_from_dict
from hybridplan.model.metrics import natural_hypervolume

DATA = Path(__file__).resolve().parents[1] / "tests" / "data" / "movingai"
CASES = ("case_a", "case_b", "case_c", "case_d", "case_e")
MOVINGAI = ("random-32-32-20", "random-64-64-20", "room-32-32-4", "room-64-64-8", "maze-32-32-2", "den312d")
# (name, side, blocked fraction, blob size, seed)
CLUTTERED = (("clutter-48-s12", 48, 0.12, 1, 11), ("clutter-48-b18", 48, 0.18, 2, 12),
             ("clutter-64-s20", 64, 0.20, 1, 13), ("clutter-64-b22", 64, 0.22, 2, 14))
# Made after every choice above was settled and run once, to check it on maps nothing was tuned on.
HELDOUT = (("heldout-40-s15", 40, 0.15, 1, 21), ("heldout-56-b16", 56, 0.16, 2, 22),
           ("heldout-64-s10", 64, 0.10, 1, 23), ("heldout-64-c18", 64, 0.18, 3, 24))


def _base(name: str, rows: list[str], start, goal, control_points) -> dict:
    return {"name": name, "map": {"rows": rows}, "task": {"start": list(start), "goal": list(goal)},
            "objectives": {"safety": "potential"},
            "representation": {"kind": "bspline", "control_points": control_points, "monotone": False},
            "nsga2": {"pop_size": 100, "generations": 500}}


def movingai(name: str, control_points):
    from hybridplan.model.grid import Grid

    occ = load_map(DATA / f"{name}.map").occupancy
    grid = Grid(occ)
    queries = [q for q in load_scen(next(DATA.glob(f"{name}-*.scen")))[:10] if grid.connected(q.start, q.goal)]
    q = max(queries, key=lambda q: q.optimal_length)
    return scenario_from_dict(_base(name, occupancy_to_rows(occ), q.start, q.goal, control_points), name, DATA)


def cluttered(name: str, side: int, fraction: float, blob: int, seed: int, control_points):
    rng = np.random.default_rng(seed)
    occ = np.zeros((side, side), dtype=bool)
    while occ.mean() < fraction:
        i, j = rng.integers(0, side - blob + 1, size=2)
        occ[j:j + blob, i:i + blob] = True
    occ[:3, :3] = occ[-3:, -3:] = False  # start (lower left) and goal (upper right) free
    from hybridplan.model.grid import Grid

    grid = Grid(occ)
    start, goal = (0.5, 0.5), (side - 0.5, side - 0.5)
    assert grid.connected(start, goal), name
    return scenario_from_dict(_base(name, occupancy_to_rows(occ), start, goal, control_points), name, Path("."))


def scenario(name: str, rep: str):
    """The scenario `name` with the representation `rep`: "fixed" (its own count) or "auto". Maps
    other than the paper's get the paper cases' rule for the reference point: 1.1 x the worst length
    and safety on the lattice front."""
    if name in CASES:
        scen = load_scenario(name)
    elif name in MOVINGAI:
        scen = movingai(name, 8)
    else:
        scen = cluttered(*next(c for c in CLUTTERED + HELDOUT if c[0] == name), control_points=8)
    if name not in CASES:
        scen = replace(scen, reference_point=tuple(1.1 * lattice_front(scen)[0].max(axis=0)))
    return replace(scen, control_points="auto") if rep == "auto" else scen


def lattice_front(scen) -> tuple[np.ndarray, str]:
    """(the lattice front's natural values, "exact" or "supported") of a scenario."""
    from hybridplan.seeding.lattice_seeds import lattice_plans, reference_front

    if scen.measures == ("potential",):
        return reference_front(scen).values, "exact"
    return lattice_plans(replace(scen, monotone=False)).values, "supported"  # all moves, as for potential


def lattice_hypervolume(name: str) -> tuple[float, str]:
    scen = scenario(name, "fixed")
    values, kind = lattice_front(scen)
    return natural_hypervolume(values, scen.objective_model().senses, scen.hv_reference()), kind


def one_run(job: tuple[str, str, str, int]) -> dict:
    from hybridplan.pipeline import PipelineOptions, run_pipeline

    name, rep, arm, seed = job
    scen = scenario(name, rep)
    t0 = time.perf_counter()
    front = run_pipeline(scen, PipelineOptions(seed_with=arm, seed=seed, refine=False))
    seconds = time.perf_counter() - t0
    feasible = [s.objectives for s in front.solutions if s.feasible]
    hv = natural_hypervolume(feasible, scen.objective_model().senses, front.reference_point)
    chosen = front.scenario["representation"]
    return {"scenario": name, "rep": rep, "arm": arm, "seed": seed, "hv": hv, "feasible": len(feasible),
            "control_points": chosen["control_points"], "auto": chosen.get("auto"),
            "seeding": front.run["seeding"], "seconds": front.run["seconds"], "wall": seconds}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4, 5])
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--maps", nargs="+", default=["cases", "movingai", "cluttered", "heldout"])
    ap.add_argument("--only", nargs="+", default=None, help="scenario names instead of --maps")
    ap.add_argument("--arms", nargs="+", default=["random", "rrt-only", "lattice", "rrt"])
    ap.add_argument("--reps", nargs="+", default=["fixed", "auto"])
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "lattice.json"))
    args = ap.parse_args()
    groups = {"cases": CASES, "movingai": MOVINGAI, "cluttered": tuple(c[0] for c in CLUTTERED),
              "heldout": tuple(c[0] for c in HELDOUT)}
    names = args.only or [n for g in args.maps for n in groups[g]]
    references = {}
    for name in names:
        hv, kind = lattice_hypervolume(name)
        references[name] = {"hv": hv, "kind": kind}
        print(f"{name}: lattice front HV {hv:.4g} ({kind})", flush=True)
    jobs = [(n, r, a, s) for n in names for r in args.reps for a in args.arms for s in args.seeds]
    rows = []
    with ProcessPoolExecutor(args.jobs) as pool:
        for row in pool.map(one_run, jobs):
            row["ratio"] = row["hv"] / references[row["scenario"]]["hv"]
            rows.append(row)
            print(json.dumps({k: row[k] for k in ("scenario", "rep", "arm", "seed", "ratio", "control_points",
                                                  "wall")}), flush=True)
    meta = {"hybridplan": __version__, "python": platform.python_version(), "date": time.strftime("%Y-%m-%d %H:%M"),
            "command": "python benchmarks/lattice.py " + " ".join(
                f"--{k} {' '.join(map(str, v))}" for k, v in (("seeds", args.seeds), ("arms", args.arms),
                                                                ("reps", args.reps)))}
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"meta": meta, "references": references, "runs": rows}, indent=1))
    print_tables(rows, references, names, args.arms, args.reps)


def print_tables(rows, references, names, arms, reps) -> None:
    print("\nMedian HV / lattice front (exact unless marked), over seeds; n = free control points used")
    print("| scenario | rep | n | " + " | ".join(arms) + " |")
    print("|---|---|---|" + "---|" * len(arms))
    for name in names:
        mark = "" if references[name]["kind"] == "exact" else " (vs supported)"
        for rep in reps:
            cells, counts = [], set()
            for arm in arms:
                group = [r for r in rows if r["scenario"] == name and r["rep"] == rep and r["arm"] == arm]
                counts |= {r["control_points"] for r in group}
                cells.append(f"{np.median([r['ratio'] for r in group]):.3f}" if group else "-")
            print(f"| {name}{mark} | {rep} | {','.join(map(str, sorted(counts)))} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
