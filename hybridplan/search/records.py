"""What the search records of each generation (`run_nsga2`'s history, front.json's "history"): a module of
its own, so that reading a front back (`hybridplan pick`) does not load pymoo with the search."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class GenerationRecord:
    generation: int
    evaluations: int
    feasible: int  # feasible individuals in the population
    hypervolume: float  # of the population's feasible non-dominated set, at the scenario's reference point
