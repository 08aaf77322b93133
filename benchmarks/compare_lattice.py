"""Two runs of benchmarks/lattice.py side by side (the same maps, arms and seeds, made by two versions of
the code): per scenario and representation, the free control points each used, the median hypervolume
ratio of each and after / before, and the median seconds of fitting; then, per representation, the median
and range of after / before over the maps (those listed with --tuned apart).

    python benchmarks/compare_lattice.py BEFORE.json AFTER.json [--tuned case_b case_e ...]
"""

from __future__ import annotations

import argparse
import json

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("before")
    ap.add_argument("after")
    ap.add_argument("--tuned", nargs="*", default=[],
                    help="maps a constant was chosen on (marked, and summarised apart)")
    args = ap.parse_args()
    runs = [{(r["scenario"], r["rep"], r["arm"], r["seed"]): r for r in json.load(open(p))["runs"]}
            for p in (args.before, args.after)]
    before, after = runs
    # (scenario, rep, arm) in the before run's order, grouped by representation (a stable sort)
    groups = sorted(dict.fromkeys(k[:3] for k in before if k in after), key=lambda g: g[1])
    print("| scenario | rep | arm | n before / after | before | after | after / before | fitting s, before / after |")
    print("|---|---|---|---|---|---|---|---|")
    ratios: dict[tuple[str, bool], list[float]] = {}
    for group in groups:
        keys = [k for k in before if k[:3] == group and k in after]
        med = [float(np.median([run[k]["ratio"] for k in keys])) for run in runs]
        fitting = [float(np.median([run[k]["seeding"]["seconds_fitting"] for k in keys])) for run in runs]
        counts = [sorted({run[k]["control_points"] for k in keys}) for run in runs]
        change = med[1] / med[0] if med[0] > 0 else float("nan")
        tuned = group[0] in args.tuned
        if med[0] > 0:
            ratios.setdefault((group[1], tuned), []).append(change)
        print(f"| {group[0]}{' (tuned)' if tuned else ''} | {group[1]} | {group[2]} | "
              f"{'/'.join(map(str, counts[0]))} / {'/'.join(map(str, counts[1]))} | {med[0]:.3f} | {med[1]:.3f} | "
              f"{change:.3f} | {fitting[0]:.2f} / {fitting[1]:.2f} |")
    print()
    for (rep, tuned), values in sorted(ratios.items()):
        print(f"{rep}, {'tuned' if tuned else 'not tuned'} maps ({len(values)}): after / before median "
              f"{np.median(values):.3f}, range {min(values):.3f}-{max(values):.3f}")


if __name__ == "__main__":
    main()
