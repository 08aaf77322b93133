"""Hypervolume of two runs' fronts of the same task, for a change that may move them:

    python benchmarks/compare_fronts.py BEFORE/front.json AFTER/front.json

Prints JSON: the feasible members of each, the hypervolume of each feasible front at a common reference (the
worst feasible value of each objective over both fronts, REFERENCE_MARGIN beyond it, so that neither front's
reach is cut off) and at the first file's own `reference_point`, and the ratios after / before.
"""

from __future__ import annotations

import json
import sys

import numpy as np

from hybridplan.model.metrics import REFERENCE_MARGIN, natural_hypervolume


def feasible_values(front: dict, names: list[str]) -> np.ndarray:
    return np.array([[s["objectives"][n] for n in names] for s in front["solutions"] if s["feasible"]])


def main() -> None:
    before, after = (json.loads(open(path).read()) for path in sys.argv[1:3])
    names = list(before["objectives"])
    senses = [before["objectives"][n] for n in names]
    values = [feasible_values(f, names) for f in (before, after)]
    both = np.vstack(values)
    worst = np.array([both[:, k].max() if sense == "min" else both[:, k].min() for k, sense in enumerate(senses)])
    common = worst + REFERENCE_MARGIN * np.abs(worst) * np.where(np.array(senses) == "min", 1.0, -1.0)
    own = [before["reference_point"][n] for n in names]
    hv_common = [natural_hypervolume(v, senses, common) for v in values]
    hv_own = [natural_hypervolume(v, senses, own) for v in values]
    print(json.dumps({"feasible": [len(v) for v in values], "common_reference": common.round(3).tolist(),
                      "hypervolume_common": hv_common, "ratio_common": hv_common[1] / hv_common[0],
                      "own_reference": own, "hypervolume_own": hv_own, "ratio_own": hv_own[1] / hv_own[0]}))


if __name__ == "__main__":
    main()
