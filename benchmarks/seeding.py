"""The OMPL seeding stage on case_b, case_e and two Moving AI maps: distinct classes found, seeds
feasible after fitting, feasible individuals in the initial population (random vs each planner),
the final hypervolume after the budget (random vs rrt), and seconds.

    python benchmarks/seeding.py [--seeds 1 2 3] [--out benchmarks/results]

Moving AI maps get a scenario like case_e (potential, B-spline with 8 free points, non-monotone) on the
longest connected query among the first ten of their .scen file, at population 100 x 300.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from hybridplan.io.maps import load_map, load_scen, occupancy_to_rows
from hybridplan.io.scenario_file import load_scenario, scenario_from_dict
from hybridplan.pipeline import PipelineOptions, random_population, run_pipeline
from hybridplan.seeding.planners import PLANNERS
from hybridplan.seeding.stage import SeedOptions, seeded_population

DATA = Path(__file__).resolve().parents[1] / "tests" / "data" / "movingai"


def movingai_scenario(name: str):
    occ = load_map(DATA / f"{name}.map").occupancy
    from hybridplan.model.grid import Grid

    grid = Grid(occ)
    queries = [q for q in load_scen(next(DATA.glob(f"{name}-*.scen")))[:10] if grid.connected(q.start, q.goal)]
    q = max(queries, key=lambda q: q.optimal_length)
    data = {"name": name, "map": {"rows": occupancy_to_rows(occ)},
            "task": {"start": list(q.start), "goal": list(q.goal)},
            "objectives": {"safety": "potential"},
            "representation": {"kind": "bspline", "control_points": 8, "monotone": False},
            "nsga2": {"pop_size": 100, "generations": 300}}
    return scenario_from_dict(data, name, DATA)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--out", default=str(Path(__file__).parent / "results"))
    ap.add_argument("--control-points", type=int, nargs="+", default=None,
                    help="instead: fit seeds on the Moving AI maps with these numbers of free control points")
    args = ap.parse_args()
    if args.control_points:
        control_point_sweep(args.control_points)
        return
    scenarios = [load_scenario("case_b"), load_scenario("case_e"), movingai_scenario("maze-32-32-2"),
                 movingai_scenario("room-64-64-8")]
    rows = []
    for scen in scenarios:
        rep, model = scen.representation(), scen.objective_model()
        for seed in args.seeds:
            rnd = random_population(scen, scen.pop_size, np.random.default_rng(seed))
            row = {"scenario": scen.name, "seed": seed,
                   "random_initial_feasible": int(model.measure_genes(rep, rnd.genes).feasible.sum())}
            for planner in PLANNERS:
                t0 = time.perf_counter()
                genes, _, report, _ = seeded_population(scen, planner, scen.pop_size, np.random.default_rng(seed),
                                                        seed, SeedOptions())
                row[planner] = {**report.as_dict(), "seconds": time.perf_counter() - t0,
                                "initial_feasible": int(model.measure_genes(rep, genes).feasible.sum())}
            for seed_with in ("random", "rrt"):
                front = run_pipeline(scen, PipelineOptions(seed_with=seed_with, seed=seed, refine=False))
                row[f"final_{seed_with}"] = {
                    "hv": front.history[-1].hypervolume, "feasible": sum(s.feasible for s in front.solutions),
                    "classes": front.run["homotopy_classes_on_front"], "seconds": front.run["seconds"]}
            rows.append(row)
            print(json.dumps(row), flush=True)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "seeding.json").write_text(json.dumps(rows, indent=1))

    print("\n| scenario | random init feasible | " + " | ".join(
        f"{p}: classes / seeds feasible / init feasible / s" for p in PLANNERS) + " | final HV random | final HV rrt |")
    print("|---" * (4 + len(PLANNERS)) + "|")
    for scen in scenarios:
        group = [r for r in rows if r["scenario"] == scen.name]
        cells = [f"{median(group, p, 'classes_found'):.0f} / {median(group, p, 'seeds_feasible'):.0f} of "
                 f"{median(group, p, 'seeds'):.0f} / {median(group, p, 'initial_feasible'):.0f} / "
                 f"{median(group, p, 'seconds'):.1f}" for p in PLANNERS]
        print(f"| {scen.name} | {median(group, 'random_initial_feasible'):.0f} | " + " | ".join(cells) +
              f" | {median(group, 'final_random', 'hv'):.4g} | {median(group, 'final_rrt', 'hv'):.4g} |")


def control_point_sweep(counts: list[int]) -> None:
    """How many free control points the Moving AI routes need before a fitted seed is feasible."""
    from dataclasses import replace

    print("| map | free control points | classes | seeds feasible | kept class | fitting s |")
    print("|---|---|---|---|---|---|")
    for name in ("maze-32-32-2", "room-64-64-8"):
        base = movingai_scenario(name)
        for n in counts:
            scen = replace(base, control_points=n)
            _, _, report, _ = seeded_population(scen, "rrt", 100, np.random.default_rng(1), 1,
                                                SeedOptions(classes=4, tries=8))
            print(f"| {name} | {n} | {report.classes_found} | {report.seeds_feasible} of {report.seeds} | "
                  f"{report.seeds_kept_class} | {report.seconds_fitting:.1f} |")


def median(rows: list[dict], *keys: str) -> float:
    """Median over rows of row[keys[0]][keys[1]]..."""
    values = []
    for row in rows:
        for key in keys:
            row = row[key]
        values.append(row)
    return float(np.median(values))


if __name__ == "__main__":
    main()
