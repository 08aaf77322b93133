"""Does the same seed give the same front on a loaded machine? The default pipeline on a generated 1024 x 1024
map of rooms (benchmarks/speed.py's room_map), run twice with one code tree: alone, then beside busy
processes (one per core). On this map OMPL's RRT needs 100,000-250,000 iterations a plan, so whatever stops
planning by the clock makes the seeds, hence the front, depend on the load.

    python benchmarks/under_load.py [--code DIR ...] [--busy 2] [--out results/under_load.json]

Each `--code` tree (default: this checkout) is run with it first on PYTHONPATH; the script reports, per tree,
whether the two front.json files agree (all but seconds), the seeding's plans, classes, iterations and what
stopped it, and the wall times.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks"))

from same_fronts import _without_timings  # noqa: E402
from speed import room_map, write_movingai  # noqa: E402

TASK = ["--start", "3.5,3.5", "--goal", "1020.5,1020.5", "--seed", "1", "--no-report", "--quiet"]


def run(code: Path, map_file: Path, out: Path) -> dict:
    t0 = time.perf_counter()
    # run from the map's folder: `python -m` puts the working directory before PYTHONPATH, so a checkout
    # as the working directory would be imported instead of `code`
    proc = subprocess.run([sys.executable, "-m", "hybridplan", "pipeline", str(map_file), *TASK, "--out", str(out)],
                          env={**os.environ, "PYTHONPATH": str(code)}, capture_output=True, text=True,
                          cwd=map_file.parent)
    if proc.returncode != 0:
        raise SystemExit(f"{code}: exit {proc.returncode}: {proc.stderr[-500:]}")
    front = json.loads((out / "front.json").read_text())
    seeding = front["run"]["seeding"]
    return {"wall_seconds": round(time.perf_counter() - t0, 1), "solutions": len(front["solutions"]),
            "stages": front["run"]["seconds"],
            "seeding": {k: seeding.get(k) for k in ("tries", "classes_found", "seeds", "iterations", "stopped_by",
                                                      "seconds_planning")}}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--code", type=Path, nargs="+", default=[ROOT])
    parser.add_argument("--busy", type=int, default=os.cpu_count() or 2, help="busy processes beside the loaded run")
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "under_load.json")
    args = parser.parse_args()
    results = []
    with tempfile.TemporaryDirectory(prefix="under-load-") as scratch:
        scratch = Path(scratch)
        map_file = write_movingai(room_map(), scratch / "rooms-1024.map")
        for k, code in enumerate(args.code):
            idle = run(code.resolve(), map_file, scratch / f"{k}-idle")
            busy = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(args.busy)]
            try:
                loaded = run(code.resolve(), map_file, scratch / f"{k}-loaded")
            finally:
                for p in busy:
                    p.kill()
            fronts = [_without_timings(json.loads((scratch / f"{k}-{r}" / "front.json").read_text()),
                                       scratch / f"{k}-{r}") for r in ("idle", "loaded")]
            version = subprocess.run(["git", "-C", str(code), "rev-parse", "--short", "HEAD"], capture_output=True,
                                     text=True).stdout.strip()
            results.append({"code": str(code), "commit": version, "same_front": fronts[0] == fronts[1], "idle": idle,
                            "loaded": loaded})
            print(f"{code}: same front idle and loaded: {fronts[0] == fronts[1]}; "
                  f"idle {idle['seeding']} {idle['wall_seconds']} s; loaded {loaded['seeding']} "
                  f"{loaded['wall_seconds']} s", flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"date": time.strftime("%Y-%m-%d %H:%M"), "busy": args.busy, "runs": results},
                                   indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
