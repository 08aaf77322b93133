"""Building-size maps (issue 16): ROS map_server maps of scattered 2-7 cell obstacles (one per 400 cells),
256 to 4096 cells a side, planned corner to corner with `control_points = "auto"`, pop 100 x 200,
`--seed-with rrt` and the report, each size in its own `hybridplan pipeline` process.

    python benchmarks/scale.py [--sides 256 512 1024 2048 4096] [--seed 1] [--out benchmarks/results]

Per size: each stage's seconds (from front.json), wall seconds and peak RSS of the process, the sizes
of front.json and report.pdf, and the feasible count. Then the exponent of wall time against side
length (a least-squares slope of log time on log side) and the 2048 / 512 wall-time ratio.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

CELLS_PER_OBSTACLE = 400
RESOLUTION = 0.05  # metres per cell: a building floor at 5 cm


def scattered_occupancy(side: int, seed: int) -> np.ndarray:
    """(side, side) bool: one obstacle per CELLS_PER_OBSTACLE cells, each a random 4-connected blob of 2-7
    cells grown from a random cell; the 8 x 8 corners (start and goal) are kept free."""
    rng = np.random.default_rng(seed)
    occ = np.zeros((side, side), dtype=bool)
    count = side * side // CELLS_PER_OBSTACLE
    cells = rng.integers(0, side, size=(count, 2))
    sizes = rng.integers(2, 8, size=count)
    steps = np.array([[1, 0], [-1, 0], [0, 1], [0, -1]])
    for (i, j), size in zip(cells, sizes):
        blob = [(int(i), int(j))]
        while len(blob) < size:
            bi, bj = blob[rng.integers(len(blob))]
            di, dj = steps[rng.integers(4)]
            cell = (min(max(bi + di, 0), side - 1), min(max(bj + dj, 0), side - 1))
            if cell not in blob:
                blob.append(cell)
        for bi, bj in blob:
            occ[bj, bi] = True
    occ[:8, :8] = occ[-8:, -8:] = False
    return occ


def write_ros_map(occ: np.ndarray, folder: Path) -> Path:
    """map.pgm (P5, top row first, 0 occupied, 254 free) and map.yaml in map_server's format."""
    image = np.where(np.flipud(occ), 0, 254).astype(np.uint8)
    h, w = image.shape
    (folder / "map.pgm").write_bytes(f"P5\n{w} {h}\n255\n".encode() + image.tobytes())
    (folder / "map.yaml").write_text(f"image: map.pgm\nresolution: {RESOLUTION}\norigin: [0.0, 0.0, 0.0]\n"
                                     "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n")
    return folder / "map.yaml"


def write_scenario(side: int, folder: Path) -> Path:
    path = folder / "scale.toml"
    path.write_text(f"""name = "scale_{side}"
[map]
file = "map.yaml"
[task]
start = [2.5, 2.5]
goal = [{side - 2.5}, {side - 2.5}]
[objectives]
safety = "potential"
[representation]
kind = "bspline"
control_points = "auto"
monotone = false
[nsga2]
pop_size = 100
generations = 200
""")
    return path


def run_size(side: int, seed: int, folder: Path) -> dict:
    write_ros_map(scattered_occupancy(side, seed), folder)
    scenario = write_scenario(side, folder)
    out = folder / "run"
    # One process per size, so that peak RSS is this size's alone; the child's RSS is read from
    # RUSAGE_CHILDREN, which is the largest child so far: sizes run smallest first.
    started = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "hybridplan", "pipeline", str(scenario), "--seed-with", "rrt",
                           "--seed", str(seed), "--out", str(out), "--quiet"], capture_output=True, text=True)
    wall = time.perf_counter() - started
    peak_mib = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0
    if done.returncode != 0:
        return {"side": side, "exit": done.returncode, "error": done.stderr.strip().splitlines()[-1:],
                "wall_seconds": round(wall, 2), "peak_rss_mib": round(peak_mib)}
    front = json.loads((out / "front.json").read_text())
    solutions = front["solutions"]
    return {
        "side": side, "exit": 0, "wall_seconds": round(wall, 2), "peak_rss_mib": round(peak_mib),
        "stages": front["run"]["seconds"], "front": len(solutions),
        "feasible": sum(s["feasible"] for s in solutions),
        "control_points": front["scenario"]["representation"].get("control_points"),
        "front_json_mib": round((out / "front.json").stat().st_size / 2**20, 3),
        "report_mib": round((out / "report.pdf").stat().st_size / 2**20, 3) if (out / "report.pdf").exists() else None,
        "shortest": min((s["objectives"]["length"] for s in solutions if s["feasible"]), default=None),
        "seeding": _seeding_summary(front["run"]["seeding"]),
        "auto": front["scenario"]["representation"].get("auto", {}).get("reason"),
    }


def _seeding_summary(seeding: dict) -> dict:
    """What the seeding stage did: OMPL's plans and fits, the lattice front's method and fits."""
    lattice = seeding.get("lattice") or {}
    return {"tries": seeding["tries"], "classes": seeding["classes_found"],
            "ompl_seeds_feasible": seeding["seeds_feasible"], "seconds_planning": seeding["seconds_planning"],
            "seconds_fitting": seeding["seconds_fitting"], "lattice_front": lattice.get("front"),
            "lattice_work": lattice.get("work"), "lattice_seconds_front": lattice.get("seconds_front"),
            "lattice_seconds_fitting": lattice.get("seconds_fitting"), "lattice_kept": lattice.get("kept"),
            "lattice_fitted": lattice.get("members_fitted")}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sides", type=int, nargs="+", default=[256, 512, 1024, 2048, 4096])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", default=str(Path(__file__).parent / "results"))
    args = ap.parse_args()
    rows = []
    for side in sorted(args.sides):
        with tempfile.TemporaryDirectory() as tmp:
            rows.append(run_size(side, args.seed, Path(tmp)))
        print(json.dumps(rows[-1]), flush=True)
    ok = [r for r in rows if r["exit"] == 0]
    summary: dict = {"rows": rows, "cpu_count": os.cpu_count()}
    if len(ok) >= 2:
        sides = np.log([r["side"] for r in ok])
        walls = np.log([r["wall_seconds"] for r in ok])
        summary["time_exponent"] = round(float(np.polyfit(sides, walls, 1)[0]), 2)
    by_side = {r["side"]: r for r in ok}
    if 512 in by_side and 2048 in by_side:
        summary["wall_2048_over_512"] = round(by_side[2048]["wall_seconds"] / by_side[512]["wall_seconds"], 2)
    print(json.dumps({k: v for k, v in summary.items() if k != "rows"}))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "scale.json").write_text(json.dumps(summary, indent=1))


if __name__ == "__main__":
    main()
