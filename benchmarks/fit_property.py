"""How often `Representation.fit` misses the bound its property test states (tests/test_curves.py): the
refitted curve within 4% (max) and 1% (mean) of the curve's length from the original, measured both ways
(each curve's points from the other curve: the symmetric Hausdorff distance and both mean distances),
over every seed the test can draw (0-1000) and both representations.

    python benchmarks/fit_property.py [--seeds 1001]
"""

from __future__ import annotations

import argparse

import numpy as np

from hybridplan.curves import Representation


def two_way(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """(symmetric Hausdorff distance, the larger of the two mean distances) between polylines' points."""
    from scipy.spatial import cKDTree

    ab, ba = cKDTree(b).query(a)[0], cKDTree(a).query(b)[0]
    return float(max(ab.max(), ba.max())), float(max(ab.mean(), ba.mean()))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=1001)
    args = ap.parse_args()
    fails = []
    for kind in ("bspline", "ppspline"):
        rep = Representation(kind, 5, (0.5, 0.5), (60.5, 40.5), 64, 64, monotone=True)
        for seed in range(args.seeds):
            along = np.linspace(0.5, 60.5, 7)[1:-1]  # the same curves as the property test
            noise = np.random.default_rng(seed).normal(0.0, 6.0, (5, 2))
            genes = np.clip(np.column_stack([along, along * 40 / 60]) + noise, 0, 64).reshape(-1)
            path = rep.dense_path(genes)
            again = rep.dense_path(rep.fit(path))
            worst, mean = two_way(path, again)
            length = np.sqrt((np.diff(path, axis=0) ** 2).sum(axis=1)).sum()
            if not (worst < 0.04 * length and mean < 0.01 * length):
                fails.append((kind, seed, worst / length, mean / length))
    print(f"{len(fails)} of {2 * args.seeds} curves miss the bound")
    for kind, seed, worst, mean in fails:
        print(f"| {kind} | {seed} | {100 * worst:.2f}% | {100 * mean:.2f}% |")


if __name__ == "__main__":
    main()
