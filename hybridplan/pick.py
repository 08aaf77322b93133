"""`hybridplan pick`: one solution of a front, the path to drive, by a decision rule (CONTRACT section 4).

The rules:
- `shortest`, `safest`: the best feasible solution in length, or in the first safety measure (ties by length);
- `knee`: the knee the report marks (metrics.representatives: the point farthest from the line
  through the two extremes, objectives scaled to [0, 1]; with three objectives, the nearest to the ideal);
- `weights`: pymoo's pseudo-weights (`pymoo.mcdm.pseudo_weights.PseudoWeights`, Deb's "Multi-Objective
  Optimization Using Evolutionary Algorithms", 2001, section 8.3.4): each solution's normalised distance
  from the worst value of every objective, as weights summing to one; the solution whose pseudo-weights
  are nearest (L1) to the given ones.
Constraints (`--max NAME=V`, `--min NAME=V`, on the objectives in their natural values) first narrow the
feasible solutions; the rule then chooses among those left.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from hybridplan.errors import InputError
from hybridplan.front import Front
from hybridplan.model.metrics import representatives, to_minimised

RULES = ("knee", "shortest", "safest", "weights")


@dataclass(frozen=True)
class Bound:
    """A constraint on one objective's natural value: `name` at most (`at_most`) or at least `value`."""

    name: str
    at_most: bool
    value: float

    def holds(self, value: float) -> bool:
        return value <= self.value if self.at_most else value >= self.value

    def __str__(self) -> str:
        return f"--{'max' if self.at_most else 'min'} {self.name}={self.value:g}"


def parse_bound(text: str, at_most: bool) -> Bound:
    """`NAME=V` of `--max` or `--min`."""
    name, sep, value = text.partition("=")
    try:
        if not sep:
            raise ValueError
        return Bound(name.strip(), at_most, float(value))
    except ValueError:
        raise InputError(f"--{'max' if at_most else 'min'} {text}: expected NAME=VALUE, e.g. length=120") from None


def pick(front: Front, rule: str, weights: Sequence[float] | None = None, bounds: Sequence[Bound] = ()) -> int:
    """The index in `front.solutions` of the solution `rule` chooses among the feasible ones that meet
    `bounds`; an InputError when none does, or when the rule's arguments do not fit the front."""
    names, senses = front.names, front.senses
    for bound in bounds:
        if bound.name not in names:
            raise InputError(f"{bound}: no objective {bound.name!r} on this front (objectives: {', '.join(names)})")
    values = front.values
    candidates = [k for k, s in enumerate(front.solutions) if s.feasible
                  and all(b.holds(values[k, names.index(b.name)]) for b in bounds)]
    if not candidates:
        what = "no feasible solution" if not bounds else "no feasible solution meets " + " ".join(map(str, bounds))
        raise InputError(f"the front has {what}")
    chosen = values[candidates]
    minimised = to_minimised(chosen, senses)
    if rule == "shortest":
        k = int(np.lexsort(minimised.T[::-1])[0])
    elif rule == "safest":
        k = int(np.lexsort((minimised[:, 0], minimised[:, 1]))[0])
    elif rule == "knee":
        order = np.argsort(chosen[:, 0], kind="stable")  # representatives takes values sorted by length
        k = int(order[representatives(chosen[order], senses).knee])
    elif rule == "weights":
        k = _pseudo_weights(minimised, weights, names)
    else:
        raise InputError(f"unknown rule {rule!r} (allowed: {', '.join(RULES)})")
    return candidates[k]


def _pseudo_weights(minimised: np.ndarray, weights: Sequence[float] | None, names: Sequence[str]) -> int:
    from pymoo.mcdm.pseudo_weights import PseudoWeights

    w = np.asarray(weights if weights is not None else [], dtype=np.float64)
    if len(w) != len(names) or not np.all(np.isfinite(w)) or np.any(w < 0) or w.sum() <= 0:
        raise InputError(f"--weights {','.join(f'{v:g}' for v in w)}: expected {len(names)} numbers >= 0, not all 0, "
                         f"one per objective ({', '.join(names)})")
    if len(minimised) == 1:
        return 0
    ideal, nadir = minimised.min(axis=0), minimised.max(axis=0)
    nadir = np.where(nadir > ideal, nadir, ideal + 1.0)  # an objective every candidate shares weighs alike
    return int(PseudoWeights(w / w.sum(), ideal=ideal, nadir=nadir).do(minimised))


def describe(front: Front, k: int) -> str:
    """One line: the solution's index, objectives, class and source."""
    s = front.solutions[k]
    objectives = ", ".join(f"{n} {v:.6g}" for n, v in zip(front.names, s.objectives))
    clearance = "" if s.clearance is None else f", clearance {s.clearance:.4g} cells"
    return f"solution {k}: {objectives}; class {s.homotopy}, source {s.source}{clearance}"
