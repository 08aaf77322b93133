"""Do two checkouts of hybridplan give the same results, to the last digit? (For changes that must not change
behaviour: issue 30's packages.)

    python benchmarks/same_fronts.py --before ../before-checkout --after . [--out results/same_fronts.json]
        [--ignore-keys KEY,KEY]

Runs the same command lines with each checkout first on PYTHONPATH, from one interpreter (this one), and
compares every file they write byte for byte (front.json, front.csv, the exports, pick.yaml, front.png,
front.html; report.pdf holds its creation date, so it is left out), and each command's stdout and exit status.
In front.json only the seconds (timings) and the folder names may differ, and keys named in
`--ignore-keys` (keys a change adds, such as a new field of run.seeding). The jobs cover every curve kind and
decoding, every safety measure, three objectives, the paper's method, a vehicle radius on a ROS map with
"auto" sizing, shapes, replan, export and pick.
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
# A parametric (free-decoding) PP-spline: no built-in scenario has one.
PPSPLINE_TOML = """name = "case_c_ppspline"
[map]
file = "{map}"
[task]
start = [0.5, 0.5]
goal = [31.5, 31.5]
[objectives]
safety = "visibility"
[representation]
kind = "ppspline"
control_points = 5
monotone = false
[nsga2]
pop_size = 60
generations = 80
"""
TURTLEBOT3_TOML = """[map]
file = "{map}"
[task]
frame = "map"
start = [-2.0, 0.55]
goal = [2.0, -0.55]
[objectives]
potential_model = "inflation"
inflation_radius = 0.55
[vehicle]
radius = 0.105
"""
OBSTACLES_TOML = 'frame = "cells"\ncells = [[36, 44], [37, 44], [38, 44]]\n'
# (name, command line); {out} is the job's output folder, {tmp} the run's scratch folder. Each batch runs
# two at a time; later batches read what earlier ones wrote.
BATCHES = (
    (("case_a", "pipeline case_a --seed 1 --no-report --out {out}"),
     ("case_b", "pipeline case_b --seed 2 --no-report --out {out}")),
    (("case_e", "pipeline case_e --seed-with rrt --seed 1 --out {out}"),
     ("case_b_three", "pipeline case_b_three --seed 1 --no-report --out {out}")),
    (("case_c", "pipeline case_c --seed 4 --no-report --out {out}"),
     ("paper", "pipeline case_e --pipeline paper --seed 3 --no-report --out {out}")),
    (("warehouse", "pipeline warehouse --radius 0.6 --seed 5 --no-report --out {out}"),
     ("case_d", "pipeline case_d --seed-with random --seed 6 --no-report --out {out}")),
    (("turtlebot3", "pipeline {tmp}/turtlebot3.toml --seed 1 --no-report --out {out}"),
     ("ppspline", "pipeline {tmp}/ppspline.toml --seed 7 --no-report --out {out}")),
    (("case_a_paper", "pipeline case_a --seed 3 --pipeline paper --no-report --out {out}"),
     ("replan", "replan {runs}/case_e --add-obstacles {tmp}/obstacles.toml --seed 2 --no-report --out {out}")),
    (("export", "export {runs}/warehouse --format csv"),
     ("pick", "pick {runs}/case_e --knee --export nav_path")),
)
QUIET = {"pipeline", "replan"}  # the commands with --quiet


def run_all(code: Path, runs: Path, tmp: Path) -> dict[str, dict]:
    """Every job with `code` first on PYTHONPATH; per job its exit status, stdout and seconds."""
    env = {**os.environ, "PYTHONPATH": str(code)}
    results = {}
    for batch in BATCHES:
        procs = []
        for name, line in batch:
            argv = line.format(out=runs / name, tmp=tmp, runs=runs).split()
            argv += ["--quiet"] if argv[0] in QUIET else []
            procs.append((name, time.perf_counter(), subprocess.Popen(
                [sys.executable, "-m", "hybridplan", *argv], cwd=tmp, env=env, text=True,
                stdout=subprocess.PIPE, stderr=subprocess.PIPE)))
        for name, t0, proc in procs:
            out, err = proc.communicate()
            results[name] = {"status": proc.returncode, "stdout": out.replace(str(runs), "RUNS"),
                             "seconds": round(time.perf_counter() - t0, 1), "stderr": err[-400:]}
    return results


def _without_timings(value, runs: Path, ignored: frozenset[str] = frozenset()):
    if isinstance(value, dict):
        return {k: _without_timings(v, runs, ignored) for k, v in value.items()
                if "seconds" not in k and k not in ignored}
    if isinstance(value, list):
        return [_without_timings(v, runs, ignored) for v in value]
    return value.replace(str(runs), "RUNS") if isinstance(value, str) else value


def differences(before: Path, after: Path, ignored: frozenset[str] = frozenset()) -> tuple[list[str], int]:
    """(what differs, how many files were compared) between two run folders."""
    found, compared = [], 0
    names = sorted({p.relative_to(before) for p in before.rglob("*") if p.is_file()}
                   | {p.relative_to(after) for p in after.rglob("*") if p.is_file()})
    for name in names:
        a, b = before / name, after / name
        if name.suffix == ".pdf":
            continue
        if not (a.is_file() and b.is_file()):
            found.append(f"{name}: only in {'before' if a.is_file() else 'after'}")
            continue
        compared += 1
        if name.suffix == ".json":
            same = (_without_timings(json.loads(a.read_text()), before, ignored)
                    == _without_timings(json.loads(b.read_text()), after, ignored))
        else:
            same = a.read_bytes() == b.read_bytes()
        if not same:
            found.append(str(name))
    return found, compared


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--before", type=Path, required=True, help="a checkout (its folder holds hybridplan/)")
    parser.add_argument("--after", type=Path, default=ROOT)
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "same_fronts.json")
    parser.add_argument("--ignore-keys", default="", help="front.json keys (comma-separated) not compared")
    args = parser.parse_args()
    started = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="same-fronts-") as scratch:
        scratch = Path(scratch)
        (scratch / "ppspline.toml").write_text(PPSPLINE_TOML.format(map=ROOT / "scenarios" / "case_c.map"))
        (scratch / "turtlebot3.toml").write_text(
            TURTLEBOT3_TOML.format(map=ROOT / "tests" / "data" / "ros" / "turtlebot3" / "map.yaml"))
        (scratch / "obstacles.toml").write_text(OBSTACLES_TOML)
        jobs = {}
        for side in ("before", "after"):
            print(f"running the jobs with {getattr(args, side)}", file=sys.stderr, flush=True)
            jobs[side] = run_all(getattr(args, side).resolve(), scratch / side, scratch)
        ignored = frozenset(k for k in args.ignore_keys.split(",") if k)
        found, compared = differences(scratch / "before", scratch / "after", ignored)
    for name in jobs["before"]:
        b, a = jobs["before"][name], jobs["after"][name]
        if (b["status"], b["stdout"]) != (a["status"], a["stdout"]):
            found.append(f"{name}: exit status or stdout")
        if b["status"] not in (0, 3):
            found.append(f"{name}: exit {b['status']} before ({b['stderr'].strip().splitlines()[-1:]})")
    result = {"before": str(args.before), "after": str(args.after), "ignored_keys": sorted(ignored),
              "files_compared": compared,
              "differences": found, "jobs": {k: {"status": v["status"], "seconds_before": v["seconds"],
                                                 "seconds_after": jobs["after"][k]["seconds"]}
                                             for k, v in jobs["before"].items()},
              "seconds": round(time.perf_counter() - started, 1)}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1) + "\n")
    print(f"{compared} files compared, {len(found)} differences" + "".join(f"\n  {d}" for d in found))
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main())
