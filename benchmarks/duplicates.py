"""Does pymoo's duplicate elimination earn its time? Final hypervolume, the number of distinct feasible
paths on the final front, and NSGA-II seconds with and without it, at the paper's budget, rrt seeding,
the same seeds.

    python benchmarks/duplicates.py [--seeds 1 2 3] [--cases case_a case_b case_e]
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace

import numpy as np

from hybridplan.pipeline import PipelineOptions, run_pipeline
from hybridplan.scenario import load_scenario


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--cases", nargs="+", default=["case_a", "case_b", "case_e"])
    args = ap.parse_args()
    print("| case | eliminate duplicates | median final HV | median distinct front size | median NSGA-II s |")
    print("|---|---|---|---|---|")
    for case in args.cases:
        scen = load_scenario(case)
        for flag in (True, False):
            ops = replace(scen.operators, eliminate_duplicates=flag)
            runs = [run_pipeline(replace(scen, operators=ops), PipelineOptions(seed_with="rrt", seed=s))
                    for s in args.seeds]
            hv = [r.history[-1].hypervolume for r in runs]
            size = [sum(s.feasible for s in r.solutions) for r in runs]  # the final front, distinct paths
            sec = [r.run["seconds"]["nsga2"] for r in runs]
            print(json.dumps({"case": case, "eliminate_duplicates": flag, "hv": hv, "front_size": size,
                              "nsga2_seconds": sec}), flush=True)
            print(f"| {case} | {flag} | {np.median(hv):.4g} | {np.median(size):.0f} | {np.median(sec):.1f} |",
                  flush=True)


if __name__ == "__main__":
    main()
