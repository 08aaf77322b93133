"""How well `Representation.fit` refits the curves its property test draws (tests/test_curves.py): the
refitted curve's distance from the original, measured both ways (each curve's points from the other
curve: the symmetric Hausdorff distance and the larger of the two mean distances), as fractions of the
curve's length, over every seed the test can draw (0-1000) and both representations. Prints, per
representation, the worst and 99th percentile of the largest distance, the worst mean distance, the
curves past 1% / 0.25%, and the time per fit.

    python benchmarks/fit_property.py [--seeds 1001]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from hybridplan.model.curves import Representation


def two_way(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """(symmetric Hausdorff distance, the larger of the two mean distances) between polylines' points."""
    from scipy.spatial import cKDTree

    ab, ba = cKDTree(b).query(a)[0], cKDTree(a).query(b)[0]
    return float(max(ab.max(), ba.max())), float(max(ab.mean(), ba.mean()))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=1001)
    args = ap.parse_args()
    print("| kind | worst max | 99th pct max | worst mean | past 1% / 0.25% (seeds) | ms per fit |")
    print("|---|---|---|---|---|---|")
    for kind in ("bspline", "ppspline"):
        rep = Representation(kind, 5, (0.5, 0.5), (60.5, 40.5), 64, 64, monotone=True)
        worst, mean, past, seconds = [], [], [], 0.0
        for seed in range(args.seeds):
            along = np.linspace(0.5, 60.5, 7)[1:-1]  # the same curves as the property test
            noise = np.random.default_rng(seed).normal(0.0, 6.0, (5, 2))
            genes = np.clip(np.column_stack([along, along * 40 / 60]) + noise, 0, 64).reshape(-1)
            path = rep.dense_path(genes)
            started = time.perf_counter()
            fitted = rep.fit(path)
            seconds += time.perf_counter() - started
            length = np.sqrt((np.diff(path, axis=0) ** 2).sum(axis=1)).sum()
            w, m = (v / length for v in two_way(path, rep.dense_path(fitted)))
            worst.append(w)
            mean.append(m)
            if w > 0.01 or m > 0.0025:
                past.append(seed)
        name = "ppspline (y of x)" if rep.y_of_x else kind
        print(f"| {name} | {100 * max(worst):.2f}% | {100 * np.quantile(worst, 0.99):.2f}% | {100 * max(mean):.2f}% "
              f"| {len(past)}: {', '.join(map(str, past))} | {1000 * seconds / args.seeds:.0f} |")


if __name__ == "__main__":
    main()
