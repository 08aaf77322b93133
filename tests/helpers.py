"""Independent checks the tests share: plain fine sampling, no project code."""

from __future__ import annotations

import numpy as np


def cells_touched_by_sampling(path: np.ndarray, step: float = 0.002) -> set[tuple[int, int]]:
    """Cells holding points sampled every `step` along the polyline: an independent, plain check."""
    cells: set[tuple[int, int]] = set()
    for a, b in zip(path[:-1], path[1:]):
        n = max(int(np.ceil(np.linalg.norm(b - a) / step)), 1)
        t = (np.arange(n) + 0.5) / n
        pts = a + t[:, None] * (b - a)
        cells.update(map(tuple, np.floor(pts).astype(int).tolist()))
    return cells


def independent_crossings(path: np.ndarray, occ: np.ndarray) -> int:
    """Obstacle cells that points sampled finely along `path` fall in (off-map cells ignored)."""
    h, w = occ.shape
    return sum(1 for i, j in cells_touched_by_sampling(path) if 0 <= i < w and 0 <= j < h and occ[j, i])
