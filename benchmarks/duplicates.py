"""Does pymoo's duplicate elimination earn its time? Final hypervolume, the number of distinct feasible
paths on the final front, and NSGA-II seconds with and without it, at the paper's budget, rrt seeding,
the same seeds.

    python benchmarks/duplicates.py [--seeds 1 2 3] [--cases case_a case_b case_e] [--out benchmarks/results]

With several seeds it also compares the runs pair by pair (the same seed with and without): how often
elimination gives the larger hypervolume, and the Wilcoxon signed-rank p-value.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

import numpy as np
from scipy.stats import wilcoxon

from hybridplan.io.scenario_file import load_scenario
from hybridplan.pipeline import PipelineOptions, run_pipeline


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--cases", nargs="+", default=["case_a", "case_b", "case_e"])
    ap.add_argument("--out", default=str(Path(__file__).parent / "results"))
    args = ap.parse_args()
    rows = []
    print("| case | eliminate duplicates | median final HV | median distinct front size | median NSGA-II s |")
    print("|---|---|---|---|---|")
    for case in args.cases:
        scen = load_scenario(case)
        by_flag = {}
        for flag in (True, False):
            ops = replace(scen.operators, eliminate_duplicates=flag)
            runs = [run_pipeline(replace(scen, operators=ops), PipelineOptions(seed_with="rrt", seed=s, refine=False))
                    for s in args.seeds]
            hv = [r.history[-1].hypervolume for r in runs]
            size = [sum(s.feasible for s in r.solutions) for r in runs]  # the final front, distinct paths
            sec = [r.run["seconds"]["nsga2"] for r in runs]
            row = {"case": case, "eliminate_duplicates": flag, "seeds": args.seeds, "hv": hv, "front_size": size,
                   "nsga2_seconds": sec}
            rows.append(row)
            by_flag[flag] = hv
            print(json.dumps(row), flush=True)
            print(f"| {case} | {flag} | {np.median(hv):.4g} | {np.median(size):.0f} | {np.median(sec):.1f} |",
                  flush=True)
        on, off = np.array(by_flag[True]), np.array(by_flag[False])
        if len(on) > 1 and np.any(on != off):
            print(f"  {case}: elimination larger in {int((on > off).sum())} of {len(on)} paired runs, "
                  f"Wilcoxon p = {wilcoxon(on, off).pvalue:.3g}", flush=True)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "duplicates.json").write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
