"""Refinement on every paper case at the paper's budget (rrt seeding): members refined and accepted,
the front's hypervolume before and after, and seconds. With several --configs (NLP samples x IPOPT
iteration cap, optionally x IPOPT's limited-memory history), each refines the same fronts, side by side.

    python benchmarks/refinement.py [--seeds 1 2] [--configs 240x80 120x30 100x20x3] [--out benchmarks/results]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from hybridplan import refine
from hybridplan.metrics import natural_hypervolume as hv
from hybridplan.pipeline import PipelineOptions, refine_front, run_pipeline
from hybridplan.refine import RefineOptions
from hybridplan.scenario import load_scenario
from hybridplan.seeding.homotopy import ClassRegistry


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--cases", nargs="+", default=["case_a", "case_b", "case_c", "case_d", "case_e"])
    ap.add_argument("--configs", nargs="+",
                    default=[f"{refine.SAMPLES}x{RefineOptions().max_iter}x{refine.LBFGS_HISTORY}"],
                    help="SAMPLESxMAX_ITER[xHISTORY], e.g. 240x80")
    ap.add_argument("--out", default=str(Path(__file__).parent / "results"))
    args = ap.parse_args()
    # SAMPLESxMAX_ITER[xHISTORY]: the history defaults to the module's
    configs = [(*(int(v) for v in c.split("x")), refine.LBFGS_HISTORY)[:3] for c in args.configs]
    rows = []
    for case in args.cases:
        scen = load_scenario(case)
        for seed in args.seeds:
            front = run_pipeline(scen, PipelineOptions(seed_with="rrt", seed=seed))
            senses = front.senses
            before = hv(front.values, senses, front.reference_point)
            for samples, max_iter, history in configs:
                refine.SAMPLES, refine.LBFGS_HISTORY = samples, history
                options = RefineOptions(max_iter=max_iter)
                refined, summary = refine_front(scen, front.solutions, ClassRegistry(), options)
                after = hv(np.array([s.objectives for s in refined]), senses, front.reference_point)
                row = {"case": case, "seed": seed, "config": f"{samples}x{max_iter}x{history}",
                       "members": len(summary["members"]), "accepted": summary["accepted"],
                       "refined_on_front": summary["refined_on_front"], "hv_before": before, "hv_after": after,
                       "seconds": sum(m["seconds"] for m in summary["members"]),
                       "statuses": [m["ipopt_status"] for m in summary["members"]]}
                rows.append(row)
                print(json.dumps(row), flush=True)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "refinement.json").write_text(json.dumps(rows, indent=1))
    print("\n| case | seed | config | members | accepted | refined on front | HV before | HV after | gain | seconds |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['case']} | {r['seed']} | {r['config']} | {r['members']} | {r['accepted']} | "
              f"{r['refined_on_front']} | "
              f"{r['hv_before']:.4g} | {r['hv_after']:.4g} | {100 * (r['hv_after'] / r['hv_before'] - 1):+.2f}% | "
              f"{r['seconds']:.1f} |")


if __name__ == "__main__":
    main()
