"""Three objectives (length, potential, visibility) on a paper case: NSGA-II against NSGA-III at the
paper's budget, rrt seeding, the same seeds. Final 3-D hypervolume of the feasible front (at one fixed
reference point), front size, and search seconds.

    python benchmarks/three_objectives.py [--case case_b] [--seeds 1 2 3 4 5] [--out benchmarks/results]

Writes results/three_objectives.json.
"""

from __future__ import annotations

import argparse
import json
import platform
from dataclasses import replace
from pathlib import Path

import numpy as np
import pymoo

from hybridplan.io.scenario_file import load_scenario
from hybridplan.model.metrics import natural_hypervolume
from hybridplan.pipeline import PipelineOptions, run_pipeline


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--case", default="case_b")
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4, 5])
    ap.add_argument("--out", default=str(Path(__file__).parent / "results"))
    args = ap.parse_args()
    base = load_scenario(args.case)
    # The case's own (length, potential) reference point and a visibility just below the worst seen on
    # these fronts (about 2.55), so that the volume measures the front and not a large empty box.
    scen = replace(base, measures=("potential", "visibility"), reference_point=(*base.hv_reference(), 2.4))
    reference = scen.hv_reference()
    print(f"# {platform.machine()}, python {platform.python_version()}, pymoo {pymoo.__version__}")
    print(f"# {args.case}, objectives {scen.objective_model().names}, {scen.pop_size} x {scen.generations}, "
          f"reference point {tuple(round(v, 2) for v in reference)}")
    rows = {}
    for seed in args.seeds:  # the two algorithms alternate, so machine noise hits both alike
        for algorithm in ("nsga2", "nsga3"):
            s = replace(scen, operators=replace(scen.operators, algorithm=algorithm))
            front = run_pipeline(s, PipelineOptions(seed_with="rrt", seed=seed, refine=False))
            feasible = [sol.objectives for sol in front.solutions if sol.feasible]
            hv = natural_hypervolume(feasible, s.objective_model().senses, reference)
            run = {"algorithm": algorithm, "seed": seed, "hv": hv, "front": len(feasible),
                   "seconds": front.run["seconds"]["nsga2"]}
            print(json.dumps(run), flush=True)
            rows.setdefault(algorithm, []).append(run)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "three_objectives.json").write_text(json.dumps({"case": args.case, "reference_point": reference,
                                                            "runs": rows}, indent=1))
    print("| algorithm | median 3-D HV | min .. max | median front size | median search s |")
    print("|---|---|---|---|---|")
    for algorithm, runs in rows.items():
        hv = [r["hv"] for r in runs]
        print(f"| {algorithm} | {np.median(hv):.6g} | {min(hv):.6g} .. {max(hv):.6g} | "
              f"{np.median([r['front'] for r in runs]):.0f} | {np.median([r['seconds'] for r in runs]):.1f} |")


if __name__ == "__main__":
    main()
