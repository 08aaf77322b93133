"""Paths a vehicle can drive: cusps and tight turns in default fronts, and what the default turning bound costs.

    python benchmarks/drivable.py [--seeds 1 2] [--jobs 2] [--maps NAME ...] [--trees PATH ...]
                                  [--out benchmarks/results/drivable.json]

Each map runs the default pipeline (`hybridplan pipeline SCENARIO`, report included) with the paper's potential
(nav2's inflation model on the TurtleBot3 map, R = 0.105 m), from every tree given, each map and seed of one
tree right after the other's (`--trees . ../base`: this checkout beside the commit before). Every written
solution's curvature is recomputed from its control points by scipy's BSpline derivatives (CONTRACT section 3,
not the planner's span polynomials), 64 samples a span: a cusp is a curvature above 10 per cell (a turn
tighter than 0.1 cell: the curve nearly stops and turns back); "over the bound" is above 1 / max(R, 0.5 cell),
the default bound, with 1e-6 slack. Reported per map, medians over seeds: the share of cusps and of paths
over the bound, in each tree; the front's hypervolume over the first tree's at a common reference point (the
larger of the two runs' own, per objective); the shortest path's ratio; front sizes; wall time's ratio.

Maps: Moving AI maps of four kinds from tests/data (random, room, maze, game) on the longest connected query of
the first ten of each .scen file, two cluttered maps made by benchmarks/limit.py (single cells; 2-cell blobs),
the TurtleBot3 map, case_e.

    python benchmarks/drivable.py --part peer [--radii 1 2] [--peer-seconds 60 180] [--peer-seeds 1 2 3]
                                  [--maps NAME ...] [--out benchmarks/results/drivable_peer.json]
                                  [--rrtstar-only] [--rrtstar-cache FILE]

The peer: OMPL's RRT* in its Dubins state space (forward only, the turning radius r in cells; on the
TurtleBot3 map r in metres), one run of each seed for the longest budget, from the start (heading
straight at the goal) to within 0.5 of one of 16 goal headings; its states keep R + 0.01 cell, checked every
0.01 along its curves; its solution every 10 s interpolated to 0.05 cell and re-evaluated exactly (the
objectives' cell walk and the vehicle's radius, ObjectiveModel.certify); at each budget the shortest valid
one found by then (RRT* is anytime: its first 60 s are a 60 s run). RRT*'s runs are slow (3 seeds x 180 s
a map and radius), so each is kept in `--rrtstar-cache` (results/drivable_peer_rrtstar.json), keyed by map,
radius, seed and budgets, and run only when missing; `--rrtstar-only` fills it and stops.
Beside it our default pipeline with `min_turning_radius = r` (seed 1): its shortest feasible path over
RRT*'s, and its hypervolume over our front without a bound (`min_turning_radius = 0`) at that front's
reference point.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import limit  # noqa: E402  (the maps, their tasks, and the command's runner)

ROOT = Path(__file__).resolve().parents[1]
MAPS = ("random-64-64-20", "room-64-64-8", "maze-32-32-2", "den312d", "clutter-48-s12", "clutter-48-b18",
        "turtlebot3", "case_e")
CUSP = 10.0  # per cell: a turn tighter than a tenth of a cell
SAMPLES_PER_SPAN = 64
DEFAULT_OUT = ROOT / "benchmarks" / "results" / "drivable.json"


def scenario_file(name: str, folder: Path) -> Path:
    """The map's potential task; the TurtleBot3 map's with nav2's inflation model (its R = 0.105 m is 2.1
    cells, beyond the paper's one-cell field)."""
    path, _ = limit.task(name, folder, "potential")
    if name == "turtlebot3":
        text = path.read_text().replace('safety = "potential"',
                                        'safety = "potential"\npotential_model = "inflation"\ninflation_radius = 0.55')
        path.write_text(text)
    if path.parent != folder:  # a built-in's own file: its map file is beside it
        text = path.read_text().replace('file = "', f'file = "{path.parent}/')
        path = folder / path.name
        path.write_text(text)
    return path


def curvatures(front: dict) -> np.ndarray:
    """(K,) each solution's largest |curvature| (1/cell), from scipy's BSpline derivatives of its control points."""
    from scipy.interpolate import BSpline

    assert front["scenario"]["representation"]["kind"] == "bspline"
    out = []
    for s in front["solutions"]:
        ctrl = np.asarray(s["control_points"], dtype=np.float64)
        n = len(ctrl)
        knots = np.concatenate([np.zeros(3), np.linspace(0.0, 1.0, n - 2), np.ones(3)])
        spline = BSpline(knots, ctrl, 3)
        u = np.linspace(0.0, 1.0, SAMPLES_PER_SPAN * (n - 3) + 1)
        d1, d2 = spline.derivative(1)(u), spline.derivative(2)(u)
        speed2 = (d1 ** 2).sum(axis=1)
        kappa = np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) / np.maximum(speed2, 1e-300) ** 1.5
        out.append(float(kappa.max()))
    return np.array(out)


def summarise(name: str, seed: int, runs: list[dict]) -> dict:
    from pymoo.indicators.hv import HV

    fronts = [r["front"] for r in runs]
    senses = list(fronts[0]["objectives"].values())
    sign = np.array([1.0 if s == "min" else -1.0 for s in senses])
    values = [np.array([[s["objectives"][k] for k in f["objectives"]] for s in f["solutions"]]) for f in fronts]
    refs = [np.array(list(f["reference_point"].values())) * sign for f in fronts]
    reference = np.max(refs, axis=0)
    hv = HV(ref_point=reference)
    volumes = [float(hv(v * sign)) for v in values]
    radius = fronts[0]["scenario"]["vehicle"]["radius"]
    bound = 1.0 / max(radius, 0.5)
    row = {"map": name, "seed": seed, "trees": []}
    for f, v, volume, run in zip(fronts, values, volumes, runs):
        kappa = curvatures(f)
        feasible = np.array([s["feasible"] for s in f["solutions"]])
        row["trees"].append({
            "size": len(kappa), "feasible": int(feasible.sum()), "cusp_share": float(np.mean(kappa > CUSP)),
            "over_bound_share": float(np.mean(kappa > bound * (1.0 + 1e-6))),
            "median_curvature": float(np.median(kappa)),
            "hypervolume": volume, "shortest": float(v[:, 0].min()), "wall": run["wall"],
            "bound": f["scenario"].get("vehicle", {}).get("max_curvature"),
        })
    return row


def print_table(rows: list[dict], maps: list[str], names: list[str]) -> None:
    """Markdown: per map, medians over seeds; the ratios are the first tree's over the last one's."""
    print(f"| map | cusps ({', '.join(names)}) | over the bound | HV {names[0]} / {names[-1]} | shortest | "
          "sizes | wall |")
    print("|---|---|---|---|---|---|---|")
    for name in maps:
        mine = [r for r in rows if r["map"] == name]

        def med(key: str, k: int, mine: list[dict] = mine) -> float:
            return float(np.median([r["trees"][k][key] for r in mine]))

        def ratio(key: str, mine: list[dict] = mine) -> float:
            return float(np.median([r["trees"][0][key] / r["trees"][-1][key] for r in mine]))

        every = range(len(names))
        print(f"| {name} | " + ", ".join(f"{med('cusp_share', i):.2f}" for i in every) + " | " +
              ", ".join(f"{med('over_bound_share', i):.2f}" for i in every) +
              f" | {ratio('hypervolume'):.4f} | {ratio('shortest'):.4f} | " +
              ", ".join(f"{med('size', i):.0f}" for i in every) + f" | {ratio('wall'):.2f} |")


# --- the peer: OMPL's RRT* in its Dubins state space -----------------------------------------------------

PEER_CHECKPOINT = 10.0  # seconds of RRT* between looks at its solution
# RRT*'s states keep R + PEER_MARGIN and are checked PEER_CHECK_STEP apart along its curves: between two checks
# a curve strays from them by far less than the margin, so its paths are valid exactly (at 0.05 and no margin,
# its curves clipped one to three obstacle cells' corners)
PEER_MARGIN, PEER_CHECK_STEP = 0.01, 0.01
TURTLEBOT_RADII = (0.2, 0.5)  # metres on the TurtleBot3 map (0.05 m a cell: 4 and 10 cells)
PEER_MAPS = ("clutter-48-s22", "clutter-48-b18", "room-64-64-8", "maze-64-w4", "den312d", "random-64-64-20",
             "turtlebot3")


def peer_scenario(name: str, folder: Path, turning: float) -> Path:
    """The map's potential task with `min_turning_radius = turning` (0: no bound); clutter-48-s22 is a 48 x 48
    map with 22% single-cell obstacles (limit.cluttered_map), the issue's kind of map."""
    if name == "clutter-48-s22":
        from hybridplan.io.maps import occupancy_to_rows

        rows = ", ".join(f'"{r}"' for r in occupancy_to_rows(limit.cluttered_map(48, 0.22, 1, 11)))
        path = folder / "clutter-48-s22.toml"
        path.write_text(f'name = "clutter-48-s22"\n[map]\nrows = [{rows}]\n[task]\nstart = [0.5, 0.5]\n'
                        'goal = [47.5, 47.5]\n')
    else:
        path = scenario_file(name, folder)
    text = path.read_text()
    text = (text.replace("[vehicle]", f"[vehicle]\nmin_turning_radius = {turning}") if "[vehicle]" in text
            else text + f"\n[vehicle]\nmin_turning_radius = {turning}\n")
    out = folder / f"{name}-r{turning}.toml"
    out.write_text(text)
    return out


def dubins_rrtstar(job: tuple[str, tuple[float, ...], int]) -> dict:
    """OMPL's RRT* in DubinsStateSpace for the longest of `budgets` seconds, on the scenario file's map and
    task: at each budget the shortest valid path's length found by then (None if none), re-evaluated exactly."""
    import math

    from ompl import geometric as og
    from ompl import util as ou

    from hybridplan.io.scenario_file import load_scenario
    from hybridplan.seeding.planners import dubins_setup

    toml, budgets, seed = job
    scen = load_scenario(toml)
    ou.setLogLevel(ou.LOG_NONE)
    ou.RNG.setSeed(seed)
    setup, info = dubins_setup(scen.grid, scen.start, scen.goal, scen.turning_radius, scen.radius + PEER_MARGIN,
                               PEER_CHECK_STEP)
    setup.setPlanner(og.RRTstar(info))
    model = scen.objective_model()
    found = {"solutions": 0, "valid": 0, "crossings": [], "length": None}

    def judge(states) -> None:
        """A solution of RRT*'s, its Dubins curves interpolated every 0.05 cell and checked exactly."""
        path = og.PathGeometric(info)
        for state in states:
            path.append(state)
        path.interpolate(max(2, int(math.ceil(path.length() / 0.05))))
        points = np.array([[path.getState(k).getX(), path.getState(k).getY()] for k in range(path.getStateCount())])
        found["solutions"] += 1
        walked = model.measure_paths(points[None])
        found["crossings"].append(int(walked.crossings[0]))
        if model.certify(points):
            found["valid"] += 1
            length = float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())
            found["length"] = length if found["length"] is None else min(found["length"], length)

    # RRT*'s solution at every PEER_CHECKPOINT seconds of the same tree, not only its last: the shortest that
    # is valid exactly is its answer (the bindings take no intermediate-solution callback)
    by_budget = {}
    t0 = time.perf_counter()
    for k in range(1, int(math.ceil(max(budgets) / PEER_CHECKPOINT)) + 1):
        setup.solve(PEER_CHECKPOINT)
        if setup.haveExactSolutionPath():
            path = setup.getSolutionPath()
            judge([path.getState(i) for i in range(path.getStateCount())])
        for budget in budgets:
            if budget not in by_budget and k * PEER_CHECKPOINT >= budget:
                by_budget[budget] = found["length"]
    return {"seed": seed, "wall": time.perf_counter() - t0, "lengths": {f"{b:g}": by_budget[b] for b in budgets},
            **{k: v for k, v in found.items() if k != "length"}}


def rrtstar_key(name: str, turning: float, seed: int, budgets: tuple[float, ...]) -> str:
    return f"{name} r={turning:g} seed={seed} budgets={','.join(f'{b:g}' for b in budgets)}"


def rrtstar_runs(args, work: Path, turnings: dict[str, tuple[float, ...]]) -> dict[str, dict]:
    """RRT*'s runs of every map, radius and seed, from the cache file where it has them; the missing ones run
    in a pool and are written to it as each finishes (a crash keeps what is done)."""
    cache_file = Path(args.rrtstar_cache)
    cache = json.loads(cache_file.read_text()) if cache_file.exists() else {}
    budgets = tuple(sorted(args.peer_seconds))
    missing = [(name, turning, seed) for name in args.maps for turning in turnings[name] for seed in args.peer_seeds
               if rrtstar_key(name, turning, seed, budgets) not in cache]
    jobs = [(str(peer_scenario(name, work, turning)), budgets, seed) for name, turning, seed in missing]
    if jobs:
        print(f"RRT*: {len(jobs)} runs of {max(budgets):g} s in {args.jobs} worker(s)", flush=True)
    with ProcessPoolExecutor(args.jobs) as pool:
        for (name, turning, seed), run in zip(missing, pool.map(dubins_rrtstar, jobs)):
            cache[rrtstar_key(name, turning, seed, budgets)] = run
            print(f"RRT* {name} r={turning:g} seed {seed}: {run['lengths']}", flush=True)
            tmp = cache_file.with_suffix(".tmp")
            tmp.write_text(json.dumps(cache, indent=1) + "\n")
            tmp.replace(cache_file)
    return {(name, turning, seed): cache[rrtstar_key(name, turning, seed, budgets)]
            for name in args.maps for turning in turnings[name] for seed in args.peer_seeds}


def peer_part(args, work: Path) -> dict:
    from pymoo.indicators.hv import HV

    turnings = {name: TURTLEBOT_RADII if name == "turtlebot3" else tuple(args.radii) for name in args.maps}
    runs = rrtstar_runs(args, work, turnings)
    if args.rrtstar_only:
        return {}
    rows = []
    for name in args.maps:
        free_file = peer_scenario(name, work, 0)
        free = limit.run_pipeline((str(free_file), str(ROOT), 1, str(work / f"{name}-free")))["front"]
        for turning in turnings[name]:
            toml = peer_scenario(name, work, turning)
            peers = [runs[(name, turning, seed)] for seed in args.peer_seeds]
            ours = limit.run_pipeline((str(toml), str(ROOT), 1, str(work / f"{name}-r{turning}")))
            front = ours["front"]
            feasible = [s for s in front["solutions"] if s["feasible"]]
            shortest = min((s["objectives"]["length"] for s in feasible), default=None)
            reference = np.array(list(free["reference_point"].values()))
            hv = HV(ref_point=reference)

            def volume(f: dict, hv: HV = hv) -> float:
                feasible = [list(s["objectives"].values()) for s in f["solutions"] if s["feasible"]]
                return float(hv(np.array(feasible))) if feasible else 0.0

            row = {"map": name, "turning_radius": turning, "shortest": shortest, "wall": ours["wall"],
                   "feasible": len(feasible), "hv_over_unbounded": volume(front) / max(volume(free), 1e-300),
                   "peers": peers}
            for seconds in args.peer_seconds:
                found = [p["lengths"][f"{seconds:g}"] for p in peers if p["lengths"][f"{seconds:g}"] is not None]
                row[f"rrtstar_{seconds:g}"] = min(found) if found else None
            rows.append(row)
            print(json.dumps({k: v for k, v in row.items() if k != "peers"}), flush=True)
    print("| map | r | ours, shortest | " + " | ".join(f"RRT* {s:g} s" for s in args.peer_seconds) +
          " | ours / best RRT* | HV / unbounded |")
    print("|---|---|---|" + "---|" * len(args.peer_seconds) + "---|---|")
    for row in rows:
        found = [row[f"rrtstar_{s:g}"] for s in args.peer_seconds if row[f"rrtstar_{s:g}"] is not None]
        ratio = f"{row['shortest'] / min(found):.4f}" if found and row["shortest"] else "n/a (RRT* found none)"
        ours = "none feasible" if row["shortest"] is None else f"{row['shortest']:.2f}"
        print(f"| {row['map']} | {row['turning_radius']:g} | {ours} | " +
              " | ".join("none" if row[f"rrtstar_{s:g}"] is None else f"{row[f'rrtstar_{s:g}']:.2f}"
                         for s in args.peer_seconds) + f" | {ratio} | {row['hv_over_unbounded']:.4f} |")
    return {"rows": rows}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--part", choices=("default", "peer"), default="default")
    ap.add_argument("--radii", type=float, nargs="+", default=[1.0, 2.0],
                    help="the peer part's turning radii, cells (on the TurtleBot3 map TURTLEBOT_RADII, metres)")
    ap.add_argument("--peer-seconds", type=float, nargs="+", default=[60.0, 180.0])
    ap.add_argument("--peer-seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--maps", nargs="+", default=list(MAPS))
    ap.add_argument("--trees", nargs="+", default=[str(ROOT)],
                    help="checkouts whose pipelines run side by side; ratios are against the first")
    ap.add_argument("--out", default=str(DEFAULT_OUT))
    ap.add_argument("--rrtstar-cache", default=str(ROOT / "benchmarks" / "results" / "drivable_peer_rrtstar.json"),
                    help="the peer part's RRT* runs, kept between runs (see above)")
    ap.add_argument("--rrtstar-only", action="store_true", help="run only RRT*'s missing runs into the cache")
    args = ap.parse_args()
    work = Path(tempfile.mkdtemp(prefix="hybridplan-drivable-"))
    if args.part == "peer":
        if args.maps == list(MAPS):
            args.maps = list(PEER_MAPS)
        out = Path(args.out if args.out != str(DEFAULT_OUT) else ROOT / "benchmarks" / "results" / "drivable_peer.json")
        result = peer_part(args, work)
        if args.rrtstar_only:
            return
        out.write_text(json.dumps({"machine": platform.machine(), "radii": args.radii, **result}, indent=1) + "\n")
        return
    trees = [str(Path(t).resolve()) for t in args.trees]
    files = {name: scenario_file(name, work) for name in args.maps}
    jobs = [(str(files[name]), tree, seed, str(work / f"{name}-{seed}-{k}"))
            for name in args.maps for seed in args.seeds for k, tree in enumerate(trees)]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(args.jobs) as pool:
        runs = dict(zip([(j[0], j[1], j[2]) for j in jobs], pool.map(limit.run_pipeline, jobs)))
    print(f"pipelines: {time.perf_counter() - t0:.0f} s", flush=True)
    rows = [summarise(name, seed, [runs[(str(files[name]), tree, seed)] for tree in trees])
            for name in args.maps for seed in args.seeds]
    print_table(rows, args.maps, [Path(t).name for t in trees])
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"machine": platform.machine(), "trees": trees, "seeds": args.seeds, "rows": rows},
                              indent=1) + "\n")


if __name__ == "__main__":
    main()
