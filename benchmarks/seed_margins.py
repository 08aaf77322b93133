"""Which clearance margins should the seeding fit's hinge refits use? For each margin schedule, the rrt
pipeline at the paper's budget on the same seeds: feasible seeds per run and the final front's hypervolume,
compared pair by pair (the same seed under both schedules: Wilcoxon signed-rank) and as samples
(Mann-Whitney). On case_e the final hypervolume is bimodal (the homotopy class the front settles in), so a
dozen seeds can point either way; use 40 or more.

    python benchmarks/seed_margins.py [--case case_e] [--seeds 40] [--schedules 0.45,0.6,0.75,0.9 0.15,0.3,0.45,0.6]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
from scipy.stats import mannwhitneyu, wilcoxon

from hybridplan.io.scenario_file import load_scenario
from hybridplan.model.metrics import natural_hypervolume
from hybridplan.pipeline import PipelineOptions, run_pipeline
from hybridplan.seeding import stage


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--case", default="case_e")
    ap.add_argument("--seeds", type=int, default=40, help="seeds 1 .. N")
    ap.add_argument("--schedules", nargs="+", default=["0.45,0.6,0.75,0.9", "0.15,0.3,0.45,0.6"])
    ap.add_argument("--out", default=str(Path(__file__).parent / "results"))
    args = ap.parse_args()
    scen = load_scenario(args.case)
    results = {}
    for schedule in args.schedules:
        stage.FIT_MARGINS = tuple(float(m) for m in schedule.split(","))
        hv, feasible, seconds = [], [], []
        for seed in range(1, args.seeds + 1):
            t0 = time.perf_counter()
            front = run_pipeline(scen, PipelineOptions(seed_with="rrt", seed=seed, refine=False))
            seconds.append(time.perf_counter() - t0)
            hv.append(natural_hypervolume(front.values, front.senses, front.reference_point))
            feasible.append(front.run["seeding"]["seeds_feasible"])
        results[schedule] = {"hv": hv, "seeds_feasible": feasible, "seconds": seconds}
        print(json.dumps({"schedule": schedule, "median_hv": float(np.median(hv)),
                          "mean_seeds_feasible": float(np.mean(feasible))}), flush=True)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / f"seed_margins_{args.case}.json").write_text(json.dumps(results, indent=1))
    print(f"\n{args.case}, seeds 1-{args.seeds}\n")
    print("| margins | median final HV | runs above the median of all | mean feasible seeds |")
    print("|---|---|---|---|")
    everything = np.concatenate([r["hv"] for r in results.values()])
    for schedule, r in results.items():
        print(f"| {schedule} | {np.median(r['hv']):.4g} | {int((np.array(r['hv']) > np.median(everything)).sum())} "
              f"of {args.seeds} | {np.mean(r['seeds_feasible']):.2f} |")
    first, *others = args.schedules
    for other in others:
        a, b = np.array(results[first]["hv"]), np.array(results[other]["hv"])
        print(f"\n{first} against {other}: larger in {int((a > b).sum())} of {len(a)} paired runs, "
              f"Wilcoxon p = {wilcoxon(a, b).pvalue:.3g}, Mann-Whitney p = {mannwhitneyu(a, b).pvalue:.3g}")


if __name__ == "__main__":
    main()
