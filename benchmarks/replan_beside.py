"""A replan's work beside it (replan_ahead.py), on and off, alternating in one warm process:

    python benchmarks/replan_beside.py [--maps random-64-64-20 room-64-64-8 den312d] [--seeds 1] [--repeats 4]
                                       [--out benchmarks/results/replan_beside.json]

For each map (benchmarks/replan.py's held-out maps and changes), a warm Planner plans the base front, then each
change is replanned `repeats` times with the process beside and `repeats` times without it (everything made in
the replan's own process, as HYBRIDPLAN_THREADS=1 would have it, but with the scoring still on two threads),
alternating, so that the machine's drift falls on both alike. Reported: the median wall of each and their ratio,
and whether the two fronts are the same to the bit (they must be). The whole held-out benchmark moves a change's
ratio by up to 0.07 between two runs of the same code; this resolves a change of a few percent.
"""

from __future__ import annotations

import argparse
import copy
import json
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
import replan as replan_benchmark  # noqa: E402

from hybridplan._version import __version__  # noqa: E402


def _walls(planner, occupancy, repeats: int) -> tuple[dict, bool]:
    """({"beside": walls, "here": walls}, the two fronts the same) of `repeats` replans each, alternating."""
    import hybridplan.replan_ahead as replan_ahead

    can_fork = replan_ahead.can_fork_beside
    walls, fronts = {"beside": [], "here": []}, {}
    try:
        for k in range(2 * repeats):
            mode = "beside" if k % 2 == 0 else "here"
            replan_ahead.can_fork_beside = can_fork if mode == "beside" else (lambda: False)
            warm = copy.copy(planner)
            t0 = time.perf_counter()
            warm.update(occupancy=occupancy)
            fronts[mode] = warm.replan()
            walls[mode].append(time.perf_counter() - t0)
    finally:
        replan_ahead.can_fork_beside = can_fork
    same = len(fronts["beside"].solutions) == len(fronts["here"].solutions) and all(
        np.array_equal(a.control_points, b.control_points)
        for a, b in zip(fronts["beside"].solutions, fronts["here"].solutions))
    return walls, same


def main() -> None:
    import hybridplan
    from hybridplan.io.scenario_file import load_scenario

    ap = argparse.ArgumentParser()
    ap.add_argument("--maps", nargs="+", default=["random-64-64-20", "room-64-64-8", "den312d"])
    ap.add_argument("--seeds", type=int, nargs="+", default=[1])
    ap.add_argument("--repeats", type=int, default=4)
    ap.add_argument("--out", default="benchmarks/results/replan_beside.json")
    args = ap.parse_args()
    replan_benchmark.warm()
    rows = []
    print("| map | seed | change | with the process beside (s) | all here (s) | ratio | same front |")
    print("|---|---|---|---|---|---|---|")
    for name in args.maps:
        for seed in args.seeds:
            scenario = load_scenario(str(replan_benchmark.heldout_scenario(name, Path(tempfile.mkdtemp()))))
            planner = hybridplan.Planner(scenario, seed=seed, quiet=True)
            base = planner.plan()
            for change in replan_benchmark.HELDOUT_CHANGES:
                occupancy = replan_benchmark.heldout_change(scenario, base, change)
                if occupancy is None:
                    continue
                walls, same = _walls(planner, occupancy, args.repeats)
                beside, here = float(np.median(walls["beside"])), float(np.median(walls["here"]))
                rows.append({"map": name, "seed": seed, "change": change, "beside": walls["beside"],
                             "here": walls["here"], "ratio": beside / here, "same_front": same})
                print(f"| {name} | {seed} | {change} | {beside:.3f} | {here:.3f} | {beside / here:.2f} | {same} |",
                      flush=True)
    ratios = [r["ratio"] for r in rows]
    print(f"median ratio {np.median(ratios):.3f} ({min(ratios):.2f}-{max(ratios):.2f}); the same front on every "
          f"change: {all(r['same_front'] for r in rows)}")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"version": __version__, "machine": platform.machine(), "repeats": args.repeats,
                               "rows": rows}, indent=1) + "\n")


if __name__ == "__main__":
    main()
