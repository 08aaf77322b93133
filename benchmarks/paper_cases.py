"""Every paper case at the paper's budget: front size, ranges, seconds, evaluations per second, and the
hypervolume against the exact reference front (potential cases), for three configurations:

- sbx+pm / random: pymoo's SBX and polynomial mutation (the default), random initial population;
- paper ops / random: the paper's uniform crossover and uniform mutation (rate 0.05), random start;
- sbx+pm / rrt: the default operators with OMPL RRT seeding.

    python benchmarks/paper_cases.py [--seeds 1 2 3] [--cases case_a case_b] [--out benchmarks/results]

Writes results/paper_cases.json and prints a Markdown table (medians over seeds).
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from hybridplan import __version__
from hybridplan.metrics import natural_hypervolume as front_hv
from hybridplan.pipeline import PipelineOptions, run_pipeline
from hybridplan.reference import reference_front
from hybridplan.scenario import Operators, load_scenario

CONFIGS = {
    "sbx+pm / random": (Operators("sbx", "pm"), "random"),
    "paper ops / random": (Operators("uniform", "uniform", 0.05), "random"),
    "sbx+pm / rrt": (Operators("sbx", "pm"), "rrt"),
}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--cases", nargs="+", default=["case_a", "case_b", "case_c", "case_d", "case_e"])
    ap.add_argument("--out", default=str(Path(__file__).parent / "results"))
    args = ap.parse_args()
    rows = []
    refs = {}
    for case in args.cases:
        scen = load_scenario(case)
        if scen.safety == "potential":
            t0 = time.perf_counter()
            ref = reference_front(scen)
            refs[case] = {"values": ref.values.tolist(), "seconds": time.perf_counter() - t0}
        for label, (ops, seed_with) in CONFIGS.items():
            for seed in args.seeds:
                front = run_pipeline(replace(scen, operators=ops), PipelineOptions(seed_with=seed_with, seed=seed))
                feasible = [s for s in front.solutions if s.feasible]
                senses = ("min", front.objectives[scen.safety])
                values = front.values[[k for k, s in enumerate(front.solutions) if s.feasible]]
                hv = front_hv(values, senses, front.reference_point) if len(values) else 0.0
                row = {
                    "case": case, "config": label, "seed": seed, "feasible": len(feasible),
                    "front": len(front.solutions),
                    "length": [float(values[:, 0].min()), float(values[:, 0].max())] if len(values) else None,
                    "safety": [float(values[:, 1].min()), float(values[:, 1].max())] if len(values) else None,
                    "hv": hv, "seconds": front.run["seconds"], "evaluations": front.run["evaluations"],
                    "evals_per_second": front.run["evaluations"] / front.run["seconds"]["nsga2"],
                    "classes": front.run["homotopy_classes_on_front"],
                }
                if case in refs:
                    ref_hv = front_hv(np.array(refs[case]["values"]), senses, front.reference_point)
                    row["hv_ratio"] = hv / ref_hv
                rows.append(row)
                print(json.dumps(row), flush=True)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    meta = {"hybridplan": __version__, "python": platform.python_version(), "machine": platform.machine(),
            "processor": platform.processor(), "date": time.strftime("%Y-%m-%d %H:%M")}
    (out / "paper_cases.json").write_text(json.dumps({"meta": meta, "references": refs, "runs": rows}, indent=1))

    print("\n| case | config | feasible front (median) | length range | safety range | HV | HV / exact ref | "
          "NSGA-II s | evals/s |")
    print("|---|---|---|---|---|---|---|---|---|")
    for case in args.cases:
        for label in CONFIGS:
            group = [r for r in rows if r["case"] == case and r["config"] == label]
            best = max(group, key=lambda r: r["hv"])
            ratio = np.median([r["hv_ratio"] for r in group]) if "hv_ratio" in group[0] else None
            lr = f"{best['length'][0]:.1f}-{best['length'][1]:.1f}" if best["length"] else "-"
            sr = f"{best['safety'][0]:.3g}-{best['safety'][1]:.3g}" if best["safety"] else "-"
            print(f"| {case} | {label} | {np.median([r['feasible'] for r in group]):.0f} | {lr} | {sr} | "
                  f"{np.median([r['hv'] for r in group]):.4g} | {'-' if ratio is None else f'{ratio:.3f}'} | "
                  f"{np.median([r['seconds']['nsga2'] for r in group]):.1f} | "
                  f"{np.median([r['evals_per_second'] for r in group]):.0f} |")


if __name__ == "__main__":
    main()
