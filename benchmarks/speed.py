"""Speed from a user's point of view (issue 31), each measurement a new process, as a user runs it:

A. first-run: a fresh virtual environment, `pip install` of this checkout, then the main job
   (`hybridplan pipeline case_e --seed-with rrt`, report included) four ways: the first run with no
   warm-up (numba compiles every kernel); the numba cache emptied again (a fresh install's state), then
   `hybridplan warm-up`, then the first run after it, then --repeats warm runs.
B. floor: the used-by command (`hybridplan pipeline case_e --seed-with rrt --no-report`) against pymoo's
   NSGA-II on a zero-cost problem at the same budget (200 x 500, 16 variables: benchmarks/performance.py's
   floor), alternated, --repeats pairs.
C. maps: the default pipeline (no flags but the task and --out) on the Moving AI maps of tests/data (the
   longest connected query of the first ten of each .scen), a 256 x 256 street map and a 1024 x 1024 room
   map (generated here: city blocks; rooms with doors and furniture), and scattered-obstacle ROS maps of
   --sides (benchmarks/scale.py's generator), with the floor measured in the same run.
Per run: wall seconds, peak RSS of the process, and the stages' seconds from front.json.

    python benchmarks/speed.py [--parts first-run floor maps] [--repeats 3] [--sides 512 2048 4096]
        [--out benchmarks/results]

Writes results/speed.json and prints Markdown tables.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from performance import FLOOR_SCRIPT  # noqa: E402
from scale import scattered_occupancy, write_ros_map  # noqa: E402

from hybridplan.io.maps import load_scen, occupancy_to_rows  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
DATA = REPO / "tests" / "data" / "movingai"
MAIN_JOB = ["pipeline", "case_e", "--seed-with", "rrt"]

# Runs argv[1:] as a child and prints its peak RSS (KiB) last: this process's RUSAGE_CHILDREN is that
# child's alone.
_MEASURE = ("import resource, subprocess, sys\n"
            "code = subprocess.run(sys.argv[1:], stdout=subprocess.DEVNULL).returncode\n"
            "print(code, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)\n")


def measured(command: list[str], env: dict | None = None) -> dict:
    """{wall_seconds, peak_rss_mib, exit} of one process running `command`."""
    t0 = time.perf_counter()
    done = subprocess.run([sys.executable, "-c", _MEASURE, *map(str, command)], capture_output=True, text=True,
                          env=env)
    wall = time.perf_counter() - t0
    code, rss = done.stdout.split()[-2:]
    return {"wall_seconds": round(wall, 2), "peak_rss_mib": round(int(rss) / 1024), "exit": int(code),
            "stderr_tail": done.stderr.strip().splitlines()[-1:]}


def stages(folder: Path) -> dict:
    """The stages' seconds and the seeding's parts from a run folder's front.json."""
    front = json.loads((folder / "front.json").read_text())
    run = front["run"]
    seeding = run.get("seeding", {})
    parts = {"planning": seeding.get("seconds_planning"), "fitting": seeding.get("seconds_fitting"),
             "lattice_front": seeding.get("lattice", {}).get("seconds_front"),
             "lattice_fitting": seeding.get("lattice", {}).get("seconds_fitting"),
             "sizing": front["scenario"].get("representation", {}).get("auto", {}).get("seconds")}
    return {"stages": run["seconds"], "seeding_parts": {k: v for k, v in parts.items() if v is not None}}


def first_run(work: Path, repeats: int) -> dict:
    venv = work / "venv"
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    subprocess.run([str(venv / "bin" / "pip"), "install", "--quiet", str(REPO)], check=True)
    install = time.perf_counter() - t0
    hybridplan = str(venv / "bin" / "hybridplan")
    site = Path(subprocess.run([str(venv / "bin" / "python"), "-c",
                                "import hybridplan, os; print(os.path.dirname(hybridplan.__file__))"],
                               capture_output=True, text=True, check=True, cwd=work).stdout.strip())
    # (cwd: not this checkout, whose own hybridplan `python -c` would import first)
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}  # numba's cache beside the package

    def clear_numba_cache() -> int:
        files = [p for p in site.rglob("*") if p.suffix in (".nbi", ".nbc")]
        for p in files:
            p.unlink()
        return len(files)

    def main_job(name: str) -> dict:
        return measured([hybridplan, *MAIN_JOB, "--quiet", "--out", work / name], env)

    clear_numba_cache()
    cold = main_job("cold")
    cached = clear_numba_cache()
    warm_up = measured([hybridplan, "warm-up", "--quiet"], env)
    first = main_job("first")
    warm = [main_job(f"warm{k}") for k in range(repeats)]
    warm_median = float(np.median([w["wall_seconds"] for w in warm]))
    return {"install_seconds": round(install, 1), "cache_files_after_the_cold_run": cached,
            "cold_first_run": cold, "warm_up": warm_up, "first_run_after_warm_up": first, "warm_runs": warm,
            "first_after_warm_up_over_warm": round(first["wall_seconds"] / warm_median, 3),
            "cold_first_over_warm": round(cold["wall_seconds"] / warm_median, 3),
            "first_run_stages": stages(work / "first"), "cold_run_stages": stages(work / "cold")}


def floor_seconds(repeats: int) -> list[float]:
    return [measured([sys.executable, "-c", FLOOR_SCRIPT])["wall_seconds"] for _ in range(repeats)]


def floor_part(work: Path, repeats: int) -> dict:
    command = [sys.executable, "-m", "hybridplan", *MAIN_JOB, "--no-report", "--quiet", "--out", work / "used_by"]
    measured(command)  # numba's cache filled, workers' imports warm
    floor, used_by = [], []
    for _ in range(repeats):
        floor.append(measured([sys.executable, "-c", FLOOR_SCRIPT])["wall_seconds"])
        used_by.append(measured(command)["wall_seconds"])
    return {"floor_seconds": floor, "used_by_seconds": used_by, "stages": stages(work / "used_by"),
            "ratio": round(float(np.median(used_by) / np.median(floor)), 3)}


def street_map(side: int = 256, block: int = 24, street: int = 6, seed: int = 1, yard_margin: int = 6) -> np.ndarray:
    """(side, side) bool: city blocks of buildings (each block split into 1-4 buildings by yards, each at least
    `yard_margin` cells from the block's edge) between streets `street` cells wide, some blocks left open as
    squares."""
    rng = np.random.default_rng(seed)
    occ = np.zeros((side, side), dtype=bool)
    pitch = block + street
    for y0 in range(street, side - block, pitch):
        for x0 in range(street, side - block, pitch):
            if rng.random() < 0.15:
                continue  # a square
            occ[y0:y0 + block, x0:x0 + block] = True
            if rng.random() < 0.5:  # a yard across the block
                k = int(rng.integers(yard_margin, block - yard_margin))
                occ[y0 + k:y0 + k + 2, x0:x0 + block] = False
    return occ


def room_map(side: int = 1024, room: int = 64, door: int = 6, seed: int = 3) -> np.ndarray:
    """(side, side) bool: a grid of `room`-cell rooms, walls one cell thick with a `door`-cell gap in most
    walls, and 3,000 pieces of furniture (1-4 cells a side); the 8 x 8 corners kept free."""
    rng = np.random.default_rng(seed)
    occ = np.zeros((side, side), dtype=bool)
    occ[room::room, :] = True
    occ[:, room::room] = True
    for r in range(side // room):
        for c in range(side // room):
            if rng.random() < 0.75 and (r + 1) * room < side:
                off = int(rng.integers(4, room - 10))
                occ[(r + 1) * room, c * room + off:c * room + off + door] = False
            if rng.random() < 0.75 and (c + 1) * room < side:
                off = int(rng.integers(4, room - 10))
                occ[r * room + off:r * room + off + door, (c + 1) * room] = False
    for _ in range(3000):
        i, j = rng.integers(0, side, 2)
        occ[i:i + rng.integers(1, 5), j:j + rng.integers(1, 5)] = True
    for rows in (slice(0, 8), slice(side - 8, side)):
        for cols in (slice(0, 8), slice(side - 8, side)):
            occ[rows, cols] = False
    return occ


def write_movingai(occ: np.ndarray, path: Path) -> Path:
    """A Moving AI .map of `occ` (row 0 = y 0, the bottom: the file's last line)."""
    h, w = occ.shape
    path.write_text("\n".join(["type octile", f"height {h}", f"width {w}", "map", *occupancy_to_rows(occ)]) + "\n")
    return path


def longest_query(scen: Path) -> int:
    """The .scen query (0 = the first after the version line), among the first ten, with the longest optimal
    length; the pipeline refuses an unreachable one with exit 2, which the table shows."""
    return int(np.argmax([q.optimal_length for q in load_scen(scen)[:10]]))


def map_tasks(work: Path, sides: list[int]) -> list[tuple[str, list[str]]]:
    tasks = []
    for scen in sorted(DATA.glob("*.scen")):
        name = scen.name.split("-even")[0]
        tasks.append((name, [DATA / f"{name}.map", "--scen", scen, "--query", str(longest_query(scen))]))
    street = write_movingai(street_map(), work / "street-256.map")
    tasks.append(("street-256", [street, "--start", "2.5,2.5", "--goal", "253.5,253.5"]))
    rooms = write_movingai(room_map(), work / "rooms-1024.map")
    tasks.append(("rooms-1024", [rooms, "--start", "3.5,3.5", "--goal", "1020.5,1020.5"]))
    for side in sides:
        folder = work / f"scattered-{side}"
        folder.mkdir()
        ros = write_ros_map(scattered_occupancy(side, 1), folder)
        # the task in cells, corner to corner (the map has a resolution: --frame cells says so)
        tasks.append((f"scattered-{side}", [ros, "--frame", "cells", "--start", "2.5,2.5",
                                            "--goal", f"{side - 2.5},{side - 2.5}"]))
    return tasks


def maps_part(work: Path, sides: list[int], only: list[str] | None) -> dict:
    floor_before = floor_seconds(2)
    rows = []
    for name, task in map_tasks(work, sides):
        if only and name not in only:
            continue
        out = work / f"run-{name}"
        row = {"map": name, **measured([sys.executable, "-m", "hybridplan", "pipeline", *task, "--quiet",
                                        "--out", out])}
        if (out / "front.json").is_file():
            row.update(stages(out))
            front = json.loads((out / "front.json").read_text())
            row["feasible"] = sum(s["feasible"] for s in front["solutions"])
            row["front"] = len(front["solutions"])
        rows.append(row)
        print(json.dumps(row), flush=True)
    floor = float(np.median(floor_before + floor_seconds(1)))
    for row in rows:
        row["over_floor"] = round(row["wall_seconds"] / floor, 3)
        seeding = row.get("stages", {}).get("seeding")
        if seeding is not None:
            row["seeding_share"] = round(seeding / row["wall_seconds"], 3)
    return {"floor_seconds": round(floor, 2), "rows": rows}


def markdown(results: dict) -> str:
    lines = []
    if "first_run" in results:
        r = results["first_run"]
        lines += ["| run | wall (s) | peak RSS (MiB) |", "|---|---|---|"]
        named = [("first run, no warm-up", r["cold_first_run"]), ("`hybridplan warm-up`", r["warm_up"]),
                 ("first run after the warm-up", r["first_run_after_warm_up"]),
                 *((f"warm run {k + 1}", w) for k, w in enumerate(r["warm_runs"]))]
        lines += [f"| {name} | {m['wall_seconds']} | {m['peak_rss_mib']} |" for name, m in named]
        lines += ["", f"first run after the warm-up / warm: **{r['first_after_warm_up_over_warm']}**; "
                      f"with no warm-up: {r['cold_first_over_warm']}; install {r['install_seconds']} s", ""]
    if "floor" in results:
        r = results["floor"]
        lines += [f"used-by command {r['used_by_seconds']} s against the floor {r['floor_seconds']} s: "
                  f"ratio of medians **{r['ratio']}**", ""]
    if "maps" in results:
        r = results["maps"]
        lines += [f"floor {r['floor_seconds']} s", "",
                  "| map | wall (s) | / floor | peak RSS (MiB) | seeding / nsga2 / scoring / refine (s) "
                  "| seeding share | feasible / front |",
                  "|---|---|---|---|---|---|---|"]
        for row in r["rows"]:
            st = row.get("stages", {})
            parts = " / ".join(str(st.get(k, "-")) for k in ("seeding", "nsga2", "scoring", "refine"))
            failed = "" if row["exit"] in (0, 3) else f" exit {row['exit']}: {row['stderr_tail']}"
            lines.append(f"| {row['map']} | {row['wall_seconds']} | {row['over_floor']} | {row['peak_rss_mib']} | "
                         f"{parts} | {row.get('seeding_share', '-')} | {row.get('feasible', '-')} / "
                         f"{row.get('front', '-')} |{failed}")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser()
    parts = ["first-run", "floor", "maps"]
    ap.add_argument("--parts", nargs="+", choices=parts, default=parts)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--sides", type=int, nargs="*", default=[512, 2048, 4096])
    ap.add_argument("--maps", nargs="*", help="only these maps of part C (names as in the table)")
    ap.add_argument("--out", default=str(Path(__file__).parent / "results"))
    args = ap.parse_args()
    results: dict = {"cpu_count": os.cpu_count(), "date": time.strftime("%Y-%m-%d")}
    work = Path(tempfile.mkdtemp(prefix="hybridplan-speed-"))
    try:
        if "first-run" in args.parts:
            results["first_run"] = first_run(work / "first-run", args.repeats)
            print(json.dumps(results["first_run"]), flush=True)
        if "floor" in args.parts:
            (work / "floor").mkdir()
            results["floor"] = floor_part(work / "floor", args.repeats)
            print(json.dumps(results["floor"]), flush=True)
        if "maps" in args.parts:
            (work / "maps").mkdir()
            results["maps"] = maps_part(work / "maps", args.sides, args.maps)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "speed.json").write_text(json.dumps(results, indent=1))
    print(markdown(results))


if __name__ == "__main__":
    main()
