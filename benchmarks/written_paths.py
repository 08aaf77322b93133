"""Certified as written: how often the written path differs from the plain 0.001-cell polyline.

    python benchmarks/written_paths.py [--seeds 1 2 3] [--jobs 2] [--out benchmarks/results/written_paths.json]

For the default pipeline (the hybrid, refinement on) on case_e with `control_points = "auto"` and the
held-out maps of benchmarks/lattice.py, per final front: members whose 0.001-cell polyline, at the 4
decimals written, enters an obstacle cell (the corner-cut the curve clears), so that the denser 0.05-cell
polyline was written instead; and members that left the front because neither is free as written. The
second is counted where the pipeline drops them (pipeline._feasible_if_any, wrapped here).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
import lattice as lattice_benchmark  # noqa: E402  (the held-out maps of benchmarks/lattice.py)

MAPS = ("case_e", *(name for name, *_ in lattice_benchmark.HELDOUT))


def one_run(job: tuple[str, int]) -> dict:
    from hybridplan import pipeline
    from hybridplan.front import PATH_DIGITS
    from hybridplan.io.scenario_file import load_scenario

    name, seed = job
    dropped = [0]
    keep = pipeline._feasible_if_any

    def counting(solutions):
        kept = keep(solutions)
        dropped[0] += len(solutions) - len(kept)
        return kept

    pipeline._feasible_if_any = counting
    scen = load_scenario(name) if name == "case_e" else lattice_benchmark.scenario(name, "fixed")
    scen = replace(scen, control_points="auto")
    t0 = time.perf_counter()
    front = pipeline.run_pipeline(scen, pipeline.pipeline_options(seed=seed))
    wall = time.perf_counter() - t0
    final = replace(scen, control_points=front.scenario["representation"]["control_points"])
    rep, model = final.representation(), final.objective_model()
    dense = 0
    for s in front.solutions:
        coarse = np.round(rep.polyline(rep.genes_of(s.control_points[1:-1])), PATH_DIGITS)
        dense += s.feasible and not np.array_equal(coarse, s.path) and not model.certify(coarse)
    return {"map": name, "seed": seed, "members": len(front.solutions),
            "feasible": sum(s.feasible for s in front.solutions), "written_dense": int(dense),
            "left_the_front": dropped[0], "wall": wall}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "written_paths.json"))
    args = ap.parse_args()
    with ProcessPoolExecutor(args.jobs) as pool:
        runs = list(pool.map(one_run, [(m, s) for m in MAPS for s in args.seeds]))
    Path(args.out).write_text(json.dumps(runs, indent=1) + "\n")
    print("| map | fronts | members | written dense | left the front (not feasible as written) |")
    print("|---|---|---|---|---|")
    for name in MAPS:
        mine = [r for r in runs if r["map"] == name]
        print(f"| {name} | {len(mine)} | {sum(r['members'] for r in mine)} | {sum(r['written_dense'] for r in mine)} | "
              f"{sum(r['left_the_front'] for r in mine)} |")


if __name__ == "__main__":
    main()
