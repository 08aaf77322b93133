"""Front quality in two minimised objectives: non-dominated filtering and exact hypervolume."""

from __future__ import annotations

import numpy as np


def non_dominated(f: np.ndarray) -> np.ndarray:
    """Indices of the rows of `f (B, 2)` (minimised) that no other row dominates; duplicates kept once."""
    f = np.asarray(f, dtype=np.float64)
    if len(f) == 0:
        return np.zeros(0, dtype=np.int64)
    order = np.lexsort((f[:, 1], f[:, 0]))
    keep = []
    best_second = np.inf
    for k in order:
        if f[k, 1] < best_second:
            keep.append(k)
            best_second = f[k, 1]
    return np.array(keep, dtype=np.int64)


def hypervolume_2d(f: np.ndarray, reference: tuple[float, float] | np.ndarray) -> float:
    """Area dominated by the rows of `f (B, 2)` (minimised) and bounded by `reference`."""
    f = np.asarray(f, dtype=np.float64).reshape(-1, 2)
    ref = np.asarray(reference, dtype=np.float64)
    f = f[(f[:, 0] < ref[0]) & (f[:, 1] < ref[1])]
    if len(f) == 0:
        return 0.0
    front = f[non_dominated(f)]  # sorted by the first objective, second strictly falling
    widths = np.diff(np.append(front[:, 0], ref[0]))
    return float((widths * (ref[1] - front[:, 1])).sum())


def natural_hypervolume(values, senses: tuple[str, str], reference) -> float:
    """Hypervolume of natural objective values (K, 2) at a natural reference point; 0 for no values."""
    values = np.asarray(values, dtype=np.float64).reshape(-1, 2)
    if len(values) == 0:
        return 0.0
    return hypervolume_2d(to_minimised(values, senses), to_minimised(np.asarray(reference), senses)[0])


def to_minimised(natural: np.ndarray, senses: tuple[str, str]) -> np.ndarray:
    """Natural objective values (B, 2) -> minimised ones (maximised columns negated)."""
    natural = np.asarray(natural, dtype=np.float64).reshape(-1, 2)
    sign = np.array([-1.0 if s == "max" else 1.0 for s in senses])
    return natural * sign
