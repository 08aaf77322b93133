"""The paper's method against the hybrid on every paper case (and case_e_clutter), at the paper's budgets.

Configurations (each over the same seeds):
- `paper r=R`: the paper's method, `--pipeline paper`: a random start, uniform crossover, uniform mutation at
  rate R per gene, NSGA-II only. R = 0.03, 0.05, 0.08 spans the paper's range; the one pipelines/paper.toml
  uses was chosen from this table.
- `sbx+pm random`: the built-in cases' own operators (SBX + polynomial mutation) from a random start.
- `hybrid rrt`: the used-by command, `--seed-with rrt` (OMPL RRT and the lattice seed the search, SBX + PM);
  `hybrid rrt, paper ops r=0.08` the same with the paper's operators.

Per run: whether any front path is feasible, the feasible share of the front, and for potential cases the
hypervolume of the feasible front over that of the exact reference front (every Pareto-optimal path of
16-connected moves between cell centres, `hybridplan/seeding/lattice_seeds.py`). Hindrance and visibility (case_c,
case_d) have no exact reference here: the HV itself is reported.

    python benchmarks/paper_cases.py [--seeds 1 ... 10] [--cases case_a ...] [--jobs 2] [--out benchmarks/results]

Writes results/paper_cases.json and prints a Markdown table (medians over seeds).
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

CASES = ("case_a", "case_b", "case_c", "case_d", "case_e", "case_e_clutter")
PAPER = {"crossover": "uniform", "mutation": "uniform", "algorithm": "nsga2"}
CONFIGS = {
    "paper r=0.03": ("random", {**PAPER, "mutation_rate": 0.03}),
    "paper r=0.05": ("random", {**PAPER, "mutation_rate": 0.05}),
    "paper r=0.08": ("random", {**PAPER, "mutation_rate": 0.08}),
    "sbx+pm random": ("random", {}),
    "hybrid rrt": ("rrt", {}),
    "hybrid rrt, paper ops r=0.08": ("rrt", {**PAPER, "mutation_rate": 0.08}),
}


def reference_hv(case: str) -> float | None:
    from hybridplan.io.scenario_file import load_scenario
    from hybridplan.model.metrics import natural_hypervolume
    from hybridplan.seeding.lattice_seeds import reference_front

    scen = load_scenario(case)
    if scen.safety != "potential":
        return None
    return natural_hypervolume(reference_front(scen).values, ("min", "min"), scen.hv_reference())


def one_run(task: tuple[str, str, int]) -> dict:
    from hybridplan.io.scenario_file import load_scenario
    from hybridplan.model.metrics import natural_hypervolume
    from hybridplan.pipeline import PipelineOptions, run_pipeline

    case, label, seed = task
    seed_with, operators = CONFIGS[label]
    scen = load_scenario(case)
    t0 = time.perf_counter()
    front = run_pipeline(scen, PipelineOptions(seed_with=seed_with, seed=seed, operators=operators, refine=False))
    seconds = time.perf_counter() - t0
    feasible = [k for k, s in enumerate(front.solutions) if s.feasible]
    senses = ("min", front.objectives[scen.safety])
    hv = natural_hypervolume(front.values[feasible], senses, front.reference_point) if feasible else 0.0
    return {"case": case, "config": label, "seed": seed, "any_feasible": bool(feasible),
            "feasible_share": len(feasible) / len(front.solutions), "front": len(front.solutions), "hv": hv,
            "operators": front.run["operators"], "seconds": seconds}


def main() -> None:
    from hybridplan._version import __version__

    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, nargs="+", default=list(range(1, 11)))
    ap.add_argument("--cases", nargs="+", default=list(CASES))
    ap.add_argument("--configs", nargs="+", default=list(CONFIGS))
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", default=str(Path(__file__).parent / "results"))
    args = ap.parse_args()
    tasks = [(c, label, s) for c in args.cases for label in args.configs for s in args.seeds]
    with ProcessPoolExecutor(args.jobs) as pool:
        refs = dict(zip(args.cases, pool.map(reference_hv, args.cases)))
        rows = []
        for row in pool.map(one_run, tasks):
            ref = refs[row["case"]]
            row["hv_ratio"] = None if ref is None else row["hv"] / ref
            rows.append(row)
            print(json.dumps(row), flush=True)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    meta = {"hybridplan": __version__, "python": platform.python_version(), "machine": platform.machine(),
            "date": time.strftime("%Y-%m-%d %H:%M"), "seeds": args.seeds}
    (out / "paper_cases.json").write_text(json.dumps({"meta": meta, "reference_hv": refs, "runs": rows}, indent=1))

    print("\n| case | config | seeds with a feasible path | feasible share of the front (median) | "
          "HV / exact (median, min-max) | HV (median) | seconds (median) |")
    print("|---|---|---|---|---|---|---|")
    for case in args.cases:
        for label in args.configs:
            group = [r for r in rows if r["case"] == case and r["config"] == label]
            ratios = [r["hv_ratio"] for r in group if r["hv_ratio"] is not None]
            ratio = f"{np.median(ratios):.3f} ({min(ratios):.3f}-{max(ratios):.3f})" if ratios else "-"
            print(f"| {case} | {label} | {sum(r['any_feasible'] for r in group)}/{len(group)} | "
                  f"{np.median([r['feasible_share'] for r in group]):.2f} | {ratio} | "
                  f"{np.median([r['hv'] for r in group]):.4g} | {np.median([r['seconds'] for r in group]):.1f} |")


if __name__ == "__main__":
    main()
