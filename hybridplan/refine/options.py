"""The refinement stage's options: which method (descent.py, the default, or nlp.py) and its budget."""

from __future__ import annotations

from dataclasses import dataclass

REFINE_METHODS = ("descent", "nlp")


@dataclass(frozen=True)
class RefineOptions:
    method: str = "descent"  # descent: every member on the exact objectives (descent.py) | nlp: nlp.py
    seconds: float = 30.0  # for the whole stage: a guard, not a budget (the same seed gives the same front
    # unless it is hit)
    # descent: at most `iterations`, and at most `work_share` x the work of NSGA-II's evaluations
    # (descent.path_cost: what scoring a path costs, by its length, spans and sampling)
    iterations: int = 5
    work_share: float = 0.3
    # nlp: which members, and IPOPT's iterations per step
    select: str = "knee,extremes"  # knee,extremes | all | a number spread evenly along the front
    max_iter: int = 20
    verbose: bool = False

    def __post_init__(self) -> None:
        if self.method not in REFINE_METHODS:
            raise ValueError(f"refinement method {self.method!r}: allowed {', '.join(REFINE_METHODS)}")
