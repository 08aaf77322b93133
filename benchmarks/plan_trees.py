"""Warm plans and replans of two or more checkouts, side by side:

    python benchmarks/plan_trees.py --trees . ../other [--maps den312d random-64-64-20] [--rounds 3]
                                    [--out benchmarks/results/plan_trees.json]

Each round runs, for each tree in turn, one process (the tree on its path) that warms up, then on each map
(benchmarks/replan.py's held-out maps and changes, seed 1) times a fresh `Planner.plan` and `Planner.replan` of
each change, as benchmarks/replan.py does. The trees alternate round by round, so that the machine's drift falls on
all alike; reported are each tree's medians over the rounds and their ratio to the first tree's, with the
refinement's own seconds and the front sizes (which say whether the trees' fronts differ). Where
benchmarks/replan.py runs one tree after another and a change's ratio moves by up to 0.07 between two runs of the
same code, this resolves a change of a few percent between trees.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def one_process(maps: list[str]) -> dict:
    """In the process of one tree: {map: {"plan": [wall, refine s, size], change: [wall, refine s, size]}}."""
    import copy
    import tempfile
    import time

    sys.path.insert(0, str(Path(__file__).parent))
    import replan as replan_benchmark

    import hybridplan
    from hybridplan.io.scenario_file import load_scenario

    replan_benchmark.warm()
    out = {}
    for name in maps:
        scen = load_scenario(str(replan_benchmark.heldout_scenario(name, Path(tempfile.mkdtemp()))))
        planner = hybridplan.Planner(scen, seed=1, quiet=True)
        t0 = time.perf_counter()
        base = planner.plan()
        out[name] = {"plan": [time.perf_counter() - t0, base.run["seconds"]["refine"], len(base.solutions)]}
        for change in replan_benchmark.HELDOUT_CHANGES:
            occupancy = replan_benchmark.heldout_change(scen, base, change)
            if occupancy is None:
                continue
            warm = copy.copy(planner)
            warm.update(occupancy=occupancy)
            t0 = time.perf_counter()
            front = warm.replan(quiet=True)
            out[name][change] = [time.perf_counter() - t0, front.run["seconds"]["refine"], len(front.solutions)]
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--trees", nargs="+", required=True,
                    help="checkouts; the first is the one the others are set beside")
    ap.add_argument("--maps", nargs="+", default=["den312d", "random-64-64-20", "room-64-64-8", "turtlebot3"])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "plan_trees.json"))
    args = ap.parse_args()
    if args.child:
        print(json.dumps(one_process(args.maps)))
        return
    trees = [str(Path(t).resolve()) for t in args.trees]
    runs: dict[str, list[dict]] = {tree: [] for tree in trees}
    for k in range(args.rounds):
        for tree in trees:
            done = subprocess.run([sys.executable, __file__, "--child", "--trees", tree, "--maps", *args.maps],
                                  env={**os.environ, "PYTHONPATH": tree}, capture_output=True, text=True, check=True)
            runs[tree].append(json.loads(done.stdout.strip().splitlines()[-1]))
        print(f"round {k + 1} of {args.rounds}", file=sys.stderr, flush=True)
    first = trees[0]
    rows = []
    for name in args.maps:
        for what in runs[first][0][name]:
            row = {"map": name, "what": what}
            for tree in trees:
                values = [run[name][what] for run in runs[tree]]
                row[tree] = {"wall": statistics.median(v[0] for v in values),
                             "refine": statistics.median(v[1] for v in values), "sizes": [v[2] for v in values]}
            rows.append(row)
    names = [Path(t).name for t in trees]
    print("| map | plan or change | " + " | ".join(f"{n} s (refinement s)" for n in names) + " | "
          + " | ".join(f"{n} / {names[0]}" for n in names[1:]) + " |")
    print("|---|---|" + "---|" * (2 * len(trees) - 1))
    for row in rows:
        cells = [f"{row[t]['wall']:.3f} ({row[t]['refine']:.3f})" for t in trees]
        ratios = [f"{row[t]['wall'] / row[first]['wall']:.2f}" for t in trees[1:]]
        print(f"| {row['map']} | {row['what']} | " + " | ".join(cells + ratios) + " |")
    for tree in trees[1:]:
        replans = [row[tree]["wall"] / row[first]["wall"] for row in rows if row["what"] != "plan"]
        plans = [row[tree]["wall"] / row[first]["wall"] for row in rows if row["what"] == "plan"]
        print(f"{Path(tree).name} / {names[0]}: replans median {statistics.median(replans):.2f} "
              f"({min(replans):.2f}-{max(replans):.2f}), plans median {statistics.median(plans):.2f}")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"machine": platform.machine(), "trees": trees, "maps": args.maps,
                               "rounds": args.rounds, "rows": rows, "runs": runs}, indent=1) + "\n")


if __name__ == "__main__":
    main()
