"""Writing a front's files at scale (issue 31): front.json and front.csv, front.png, front.json read back,
front.html, each timed in a new process as `hybridplan pipeline` writes them (`front.write_front_files`'s
steps, matplotlib's import inside front.png's time), for one or more code trees side by side.

    python benchmarks/writing.py [--sides 512 4096] [--paths 200] [--points 2000] [--repeats 3]
        [--trees . ../before-checkout] [--out benchmarks/results/writing.json]

The fronts are benchmarks/explorer.py's made-up ones: scattered-obstacle ROS maps, 200 B-splines from corner
to corner each written as 2,000 points. The trees run alternately, repeat by repeat; medians are reported.
Run it from a folder without a hybridplan/ of its own (each tree is put first on PYTHONPATH).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from explorer import synthetic_front  # noqa: E402

STEPS = ("json_csv", "png", "read_back", "html")

_CHILD = """
import json, sys, time
from pathlib import Path
folder = Path(sys.argv[1])
from hybridplan.front import read_front, write_front
front = read_front(folder / "front.json")
out = folder / "out"
out.mkdir(exist_ok=True)
seconds = {}
t = time.perf_counter(); write_front(front, out); seconds["json_csv"] = time.perf_counter() - t
t = time.perf_counter()
from hybridplan.report.figures import write_front_png
write_front_png(front, out / "front.png"); seconds["png"] = time.perf_counter() - t
t = time.perf_counter(); written = read_front(out / "front.json"); seconds["read_back"] = time.perf_counter() - t
t = time.perf_counter()
from hybridplan.report.explorer import write_front_html
write_front_html(written, out); seconds["html"] = time.perf_counter() - t
print(json.dumps(seconds))
"""


def timed(tree: Path, folder: Path) -> dict:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    done = subprocess.run([sys.executable, "-c", _CHILD, str(folder)], capture_output=True, text=True, env=env,
                          check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sides", type=int, nargs="+", default=[512, 4096])
    ap.add_argument("--paths", type=int, default=200)
    ap.add_argument("--points", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--trees", nargs="+", default=[str(Path(__file__).resolve().parents[1])])
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "writing.json"))
    args = ap.parse_args()
    trees = [Path(t).resolve() for t in args.trees]
    rows = []
    for side in args.sides:
        with tempfile.TemporaryDirectory() as tmp:
            folder = synthetic_front(side, args.paths, args.points, Path(tmp))
            runs: dict[Path, list[dict]] = {tree: [] for tree in trees}
            for _ in range(args.repeats):
                for tree in trees:
                    runs[tree].append(timed(tree, folder))
            for tree in trees:
                medians = {step: round(statistics.median(r[step] for r in runs[tree]), 2) for step in STEPS}
                medians["total"] = round(statistics.median(sum(r.values()) for r in runs[tree]), 2)
                rows.append({"side": side, "paths": args.paths, "points": args.points, "tree": str(tree),
                             "median_seconds": medians, "repeats": args.repeats})
                print(json.dumps(rows[-1]), flush=True)
    print("| side | tree | front.json + .csv s | front.png s | read back s | front.html s | total s |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        m = r["median_seconds"]
        print(f"| {r['side']} | {r['tree']} | {m['json_csv']} | {m['png']} | {m['read_back']} | {m['html']} | "
              f"{m['total']} |")
    Path(args.out).write_text(json.dumps(rows, indent=1) + "\n")


if __name__ == "__main__":
    main()
