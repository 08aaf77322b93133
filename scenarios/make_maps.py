"""Build the five paper case maps (case_a ... case_e) as Moving AI .map files, deterministically.

The paper's maps exist only as figures, so these maps are built to meet the facts the paper states
(size, obstacle count, layout); each scenario's description says how. Run from the project root:

    python scenarios/make_maps.py

The files it writes are committed; tests check the facts on the committed files.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy import ndimage

HERE = Path(__file__).resolve().parent


def rect(occ: np.ndarray, i0: int, j0: int, i1: int, j1: int) -> None:
    """Fill cells i in [i0, i1), j in [j0, j1) (j from the bottom)."""
    occ[j0:j1, i0:i1] = True


def passable_with_margin(occ: np.ndarray, a: tuple[int, int], b: tuple[int, int]) -> bool:
    """Cells a and b joined through cells whose whole 3 x 3 block is free (corridors >= 3 cells wide)."""
    padded = np.pad(occ, 1, constant_values=False)
    blocked = ndimage.maximum_filter(padded.astype(np.uint8), size=3)[1:-1, 1:-1].astype(bool)
    labels, _ = ndimage.label(~blocked)
    la, lb = labels[a[1], a[0]], labels[b[1], b[0]]
    return bool(la and la == lb)


def scatter(occ: np.ndarray, total: int, rng: np.random.Generator, keep_free: list[tuple[int, int]],
            sizes: tuple[int, int], route: tuple[tuple[int, int], tuple[int, int]]) -> None:
    """Add random rectangular blobs until exactly `total` obstacle cells, keeping the route open."""
    h, w = occ.shape
    while occ.sum() < total:
        bw, bh = rng.integers(sizes[0], sizes[1] + 1, size=2)
        i0, j0 = rng.integers(0, w - bw + 1), rng.integers(0, h - bh + 1)
        trial = occ.copy()
        rect(trial, i0, j0, i0 + bw, j0 + bh)
        extra = int(trial.sum() - total)
        if extra > 0:  # trim the blob cell by cell so the count lands exactly
            new = np.argwhere(trial & ~occ)
            for jj, ii in new[:extra]:
                trial[jj, ii] = False
        if any(trial[j, i] for i, j in keep_free):
            continue
        if not passable_with_margin(trial, *route):
            continue
        occ[:] = trial


def case_a() -> np.ndarray:
    occ = np.zeros((16, 16), dtype=bool)
    for block in [(2, 3, 5, 7), (7, 0, 10, 3), (12, 2, 16, 5), (7, 6, 11, 9), (1, 10, 5, 13),
                  (12, 8, 15, 12), (7, 12, 10, 16), (12, 14, 14, 16), (0, 6, 1, 9)]:
        rect(occ, *block)
    return occ


def case_b() -> np.ndarray:
    occ = np.zeros((64, 64), dtype=bool)
    # A bar across the diagonal in the middle: the front splits into paths above and below it.
    for k in range(-9, 10):
        rect(occ, 31 + k, 31 - k, 33 + k, 33 - k)
    rng = np.random.default_rng(2011)
    keep = [(i, j) for i in range(3) for j in range(3)] + [(63 - i, 63 - j) for i in range(3) for j in range(3)]
    scatter(occ, 388, rng, keep, (1, 3), ((1, 1), (62, 62)))
    return occ


def case_c() -> np.ndarray:
    occ = np.zeros((32, 32), dtype=bool)
    # Two blocks meet corner to corner on the diagonal, leaving a one-cell gap (15, 15) on the shortest route.
    for block in [(8, 15, 15, 22), (16, 9, 23, 16), (2, 20, 7, 27), (20, 2, 27, 7), (22, 20, 28, 26),
                  (3, 9, 7, 13), (9, 3, 13, 7), (12, 26, 15, 29)]:
        rect(occ, *block)
    return occ


def case_d() -> np.ndarray:
    occ = np.zeros((32, 32), dtype=bool)
    for i0 in (4, 14, 24):
        for j0 in (4, 14, 24):
            rect(occ, i0, j0, i0 + 4, j0 + 4)
    rect(occ, 9, 20, 12, 22)
    rect(occ, 20, 9, 22, 12)
    return occ


def case_e() -> np.ndarray:
    """Walls force the route right, back left, up over a central wall, and down to the goal; the rest of
    the 887 cells are two solid blocks beside the route, so corridors stay 6 cells wide or more. The
    paper's method (a random start, 8 free control points) solves it in most seeds, as the paper's own
    case E was solved (benchmarks/README.md, the paper's method)."""
    occ = np.zeros((64, 64), dtype=bool)
    rect(occ, 30, 0, 34, 46)  # central wall, open above j = 46: the route must climb, then descend
    rect(occ, 0, 12, 16, 18)  # over the start, open at its right (x 16-30)
    rect(occ, 10, 28, 30, 34)  # above that, open at the left (x 0-10): the route must turn back in x
    rect(occ, 0, 56, 22, 64)  # top-left corner
    rect(occ, 42, 8, 56, 34)  # right of the descent; 53 cells over 887, trimmed from its top right below
    extra = int(occ.sum()) - 887
    for j, i in [(j, i) for j in range(63, -1, -1) for i in range(46, 64) if occ[j, i]][:extra]:
        occ[j, i] = False
    return occ


def case_e_clutter() -> np.ndarray:
    """case_e's first reconstruction: the same kind of route through 3-cell corridors of random blobs.
    The paper's method finds no feasible path on it; it stays as the seeding showcase."""
    occ = np.zeros((64, 64), dtype=bool)
    rect(occ, 31, 0, 34, 54)  # central wall, open above j = 54: the route must climb, then descend
    rect(occ, 0, 18, 25, 21)  # gap at the right
    rect(occ, 6, 36, 31, 39)  # gap at the left: the route must turn back in x
    rng = np.random.default_rng(2012)
    keep = [(i, j) for i in range(3) for j in range(3)] + [(63 - i, j) for i in range(3) for j in range(3)]
    scatter(occ, 887, rng, keep, (2, 4), ((1, 1), (62, 1)))
    return occ


def write_movingai(path: Path, occ: np.ndarray) -> None:
    h, w = occ.shape
    rows = ["".join("@" if v else "." for v in row) for row in np.flipud(occ)]
    path.write_text(f"type octile\nheight {h}\nwidth {w}\nmap\n" + "\n".join(rows) + "\n")


def main() -> None:
    for name, build in [("case_a", case_a), ("case_b", case_b), ("case_c", case_c), ("case_d", case_d),
                        ("case_e", case_e), ("case_e_clutter", case_e_clutter)]:
        occ = build()
        write_movingai(HERE / f"{name}.map", occ)
        print(f"{name}: {occ.shape[1]}x{occ.shape[0]}, {int(occ.sum())} obstacle cells")


if __name__ == "__main__":
    main()
