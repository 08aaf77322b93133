"""How closely and how fast `Representation.fit` follows the plans the seeding stage hands it: on 9 maps,
8 lattice front members spread along the front and 4 RRT plans each, fitted at 8, 16 and 32 free points;
the two-way largest distance (cells) between each plan and its fit (both sampled 0.05 cell apart), and the
milliseconds per fit (BLAS on one thread, as the seeding stage runs it). Prints one Markdown row per map and
count. To compare with another version of the fit, run it with that checkout first on PYTHONPATH:

    python benchmarks/fit_paths.py
    PYTHONPATH=/path/to/other/checkout python benchmarks/fit_paths.py
"""

from __future__ import annotations

import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

sys.path.insert(0, str(Path(__file__).parent))
import refinement as maps  # noqa: E402  (the maps of benchmarks/refinement.py)

from hybridplan.seeding import sizing  # noqa: E402  (its two-way deviation, 0.05 cell samples)
from hybridplan.seeding.lattice_seeds import lattice_plans  # noqa: E402
from hybridplan.seeding.planners import plan_once  # noqa: E402

MAPS = ("clutter-48-b18", "random-32-32-20", "room-32-32-4", "maze-32-32-2", "case_e", "case_b", "den312d",
        "heldout-56-b16", "rooms-48")
COUNTS = (8, 16, 32)


def plans(name: str):
    """(scenario, the lattice front's 8 members spread along it and 4 RRT plans)."""
    scen = maps.scenario(name, None if name in maps.CASES else (1.0, 1.0))  # (the reference is not used)
    lattice = lattice_plans(scen)
    found = [lattice.polylines[k] for k in lattice.spread(8)]
    found += [p for s in range(4) if (p := plan_once(scen.grid, scen.start, scen.goal, "rrt", 100 + s)) is not None]
    return scen, found


def main() -> None:
    print("| map | free points | mean two-way distance (cells) | largest | ms per fit |")
    print("|---|---|---|---|---|")
    for name in MAPS:
        scen, polylines = plans(name)
        for count in COUNTS:
            rep = replace(scen, control_points=count).representation()
            distances, seconds = [], 0.0
            for polyline in polylines:
                with threadpool_limits(1, "blas"):
                    started = time.perf_counter()
                    genes = rep.fit(polyline)
                    seconds += time.perf_counter() - started
                distances.append(sizing.deviation(rep, genes, *sizing._sampled(polyline)))
            print(f"| {name} | {count} | {np.mean(distances):.3f} | {np.max(distances):.3f} "
                  f"| {1000 * seconds / len(polylines):.0f} |", flush=True)


if __name__ == "__main__":
    main()
