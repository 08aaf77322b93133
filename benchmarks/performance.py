"""Speed, measured side by side in one run:

A. `hybridplan pipeline case_e --seed-with rrt --refine --no-report` at the paper's budget (200 x 500)
   against pymoo's NSGA-II on a zero-cost vectorised objective with the same population, generations,
   number of variables and default operators: the floor. Alternated, medians of --repeats runs; each
   stage's share of the pipeline, the lattice stage (its front and fits, part of seeding) among them.
   Then the used-by command `hybridplan pipeline case_e --seed-with rrt` (no report) as a new process
   against the floor as a new process: process start, imports and files included.
B. Batch evaluation of the case_e objectives (potential + crossings + overshoot): paths per second on
   one core, at the search's spacing (0.25) and at the contract's (0.05), and how the cost grows with
   path length, population and map size (16x16 .. the 384x384 ROS map).
C. NSGA-II alone on case_e from the same seeded population: on arrays (`nsga2_arrays`, the default)
   against pymoo's own NSGA2 object (the same population bit for bit), alternated.
D. The pipeline's cProfile top entries.

    python benchmarks/performance.py [--repeats 3] [--out benchmarks/results]
"""

from __future__ import annotations

import argparse
import cProfile
import io
import json
import platform
import pstats
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import hybridplan
from hybridplan.io.maps import load_map
from hybridplan.model.curves import Representation
from hybridplan.model.grid import Grid
from hybridplan.model.objectives import ObjectiveModel
from hybridplan.search.optimize import SEARCH_SPACING

DATA = Path(__file__).resolve().parents[1] / "tests" / "data"


def pymoo_floor(pop_size: int, generations: int, n_var: int, seed: int) -> float:
    from pymoo.algorithms.moo.nsga2 import NSGA2
    from pymoo.core.problem import Problem
    from pymoo.optimize import minimize

    class ZeroCost(Problem):
        def __init__(self):
            super().__init__(n_var=n_var, n_obj=2, xl=0.0, xu=1.0)

        def _evaluate(self, x, out, *args, **kwargs):
            out["F"] = np.column_stack([x[:, 0], 1.0 - x[:, 0]])  # no work, but a real trade-off to sort

    t0 = time.perf_counter()
    minimize(ZeroCost(), NSGA2(pop_size=pop_size), ("n_gen", generations), seed=seed, verbose=False)
    return time.perf_counter() - t0


def hybrid_pipeline(seed: int) -> tuple[float, dict]:
    from hybridplan.front import write_front
    from hybridplan.io.scenario_file import load_scenario
    from hybridplan.pipeline import PipelineOptions, run_pipeline
    from hybridplan.report.figures import write_front_png

    t0 = time.perf_counter()
    scen = load_scenario("case_e")
    front = run_pipeline(scen, PipelineOptions(seed_with="rrt", refine=True, seed=seed))
    with tempfile.TemporaryDirectory() as tmp:
        write_front(front, tmp)
        write_front_png(front, Path(tmp) / "front.png")
    lattice = front.run["seeding"]["lattice"]
    # the lattice stage is part of seeding: the front search and the fits of its members
    return time.perf_counter() - t0, {**front.run["seconds"],
                                      "lattice": lattice["seconds_front"] + lattice["seconds_fitting"]}


FLOOR_SCRIPT = """
import numpy as np
from pymoo.algorithms.moo.nsga2 import NSGA2
from pymoo.core.problem import Problem
from pymoo.optimize import minimize

class ZeroCost(Problem):
    def __init__(self):
        super().__init__(n_var=16, n_obj=2, xl=0.0, xu=1.0)

    def _evaluate(self, x, out, *args, **kwargs):
        out["F"] = np.column_stack([x[:, 0], 1.0 - x[:, 0]])

minimize(ZeroCost(), NSGA2(pop_size=200), ("n_gen", 500), seed=1, verbose=False)
"""


def process_seconds(command: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(command, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0


def used_by_command_vs_floor(repeats: int) -> dict:
    """`hybridplan pipeline case_e --seed-with rrt --no-report` as a user runs it (a new process: imports,
    numba's cache, files) against a new process running pymoo's NSGA-II on the zero-cost problem."""
    floor, pipe = [], []
    with tempfile.TemporaryDirectory() as tmp:
        command = [sys.executable, "-c", "from hybridplan.cli import main; raise SystemExit(main())", "pipeline",
                   "case_e", "--seed-with", "rrt", "--no-report", "--quiet", "--out", tmp]
        process_seconds(command)  # warm the numba cache
        for _ in range(repeats):
            floor.append(process_seconds([sys.executable, "-c", FLOOR_SCRIPT]))
            pipe.append(process_seconds(command))
    return {"floor_seconds": floor, "pipeline_seconds": pipe, "ratio": float(np.median(pipe) / np.median(floor))}


def paths_per_second(model: ObjectiveModel, rep: Representation, genes: np.ndarray, spacing: float,
                     repeats: int = 5) -> float:
    model.measure_genes(rep, genes[:2], spacing)  # compile and warm caches
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        model.measure_genes(rep, genes, spacing)
        times.append(time.perf_counter() - t0)
    return len(genes) / float(np.median(times))


def front_like_genes(rep: Representation, n: int, rng: np.random.Generator, spread: float) -> np.ndarray:
    """Control points near the start-goal line plus noise: paths like a converged population's."""
    t = np.linspace(0, 1, rep.n_free + 2)[1:-1]
    line = np.outer(t, np.subtract(rep.goal, rep.start)) + np.asarray(rep.start)
    genes = line.reshape(-1) + rng.normal(0.0, spread, (n, rep.n_var))
    return np.clip(genes, rep.lower, rep.upper)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", default=str(Path(__file__).parent / "results"))
    args = ap.parse_args()
    results: dict = {"meta": {"hybridplan": hybridplan.__version__, "python": platform.python_version(),
                              "machine": platform.machine(), "processor": platform.processor(),
                              "date": time.strftime("%Y-%m-%d %H:%M")}}

    # A: alternate floor and pipeline so that machine noise hits both alike.
    floor, pipe, stages = [], [], []
    hybrid_pipeline(0)  # warm: numba cache, imports
    for k in range(args.repeats):
        floor.append(pymoo_floor(200, 500, 16, seed=k + 1))
        seconds, per_stage = hybrid_pipeline(seed=k + 1)
        pipe.append(seconds)
        stages.append(per_stage)
    shares = {stage: float(np.median([st[stage] / total for st, total in zip(stages, pipe)]))
              for stage in stages[0]}
    results["pipeline_vs_floor"] = {"floor_seconds": floor, "pipeline_seconds": pipe, "stages": stages,
                                    "floor_median": float(np.median(floor)), "pipeline_median": float(np.median(pipe)),
                                    "ratio": float(np.median(pipe) / np.median(floor)),
                                    "median_share_of_pipeline": shares}
    print(json.dumps(results["pipeline_vs_floor"]), flush=True)
    results["used_by_command_vs_floor"] = used_by_command_vs_floor(args.repeats)
    print(json.dumps(results["used_by_command_vs_floor"]), flush=True)

    # B: evaluation throughput and scaling.
    from hybridplan.io.scenario_file import load_scenario

    scen = load_scenario("case_e")
    rep, model = scen.representation(), scen.objective_model()
    rng = np.random.default_rng(1)
    pop = front_like_genes(rep, 200, rng, 6.0)
    lengths = model.measure_genes(rep, pop).length
    results["throughput"] = {
        "median_path_length": float(np.median(lengths)),
        "search_spacing": SEARCH_SPACING,
        "paths_per_second_search": paths_per_second(model, rep, pop, SEARCH_SPACING),
        "paths_per_second_exact": paths_per_second(model, rep, pop, 0.05),
    }
    # The search's own populations: the seeded initial one and the final one of a case_e run (longer and
    # more curved than the front-like ones above: this is what the 100,000 evaluations really score).
    from hybridplan.pipeline import PipelineOptions, initial_population
    from hybridplan.search.optimize import run_nsga2

    initial = initial_population(scen, PipelineOptions(seed_with="rrt", seed=1), 200, np.random.default_rng(1))
    final = run_nsga2(rep, model, scen.operators, 200, 500, 1, scen.hv_reference(), initial=initial.genes).genes
    results["throughput"]["search_populations"] = {
        name: {"median_path_length": float(np.median(model.measure_genes(rep, genes).length)),
               "paths_per_second": paths_per_second(model, rep, genes, SEARCH_SPACING)}
        for name, genes in (("initial", initial.genes), ("final", final))}
    pops = {}
    for n in (50, 200, 800):
        pops[n] = paths_per_second(model, rep, front_like_genes(rep, n, rng, 6.0), SEARCH_SPACING)
    results["throughput"]["by_population"] = pops
    by_map = {}
    for name, grid in [("16x16", load_scenario("case_a").grid), ("64x64", scen.grid),
                       ("384x384 ROS", Grid(load_map(DATA / "ros" / "turtlebot3" / "map.yaml",
                                                     unknown_is_free=True).occupancy))]:
        # A straight path along y = 8, 60 cells where the map is wide enough (15 on 16x16): the cost
        # should follow the path, not the map's area.
        m = ObjectiveModel(grid, "potential")
        y = min(grid.height / 2.0, 8.0)
        r = Representation("bspline", 8, (0.5, y), (min(60.5, grid.width - 0.5), y), grid.width, grid.height, False)
        genes = np.tile(np.column_stack([np.linspace(5, min(55, grid.width - 2), 8), np.full(8, y)]).reshape(-1),
                        (200, 1))
        by_map[name] = paths_per_second(m, r, genes, SEARCH_SPACING)
    results["throughput"]["by_map_same_path"] = by_map
    by_length = {}
    for spread in (1.0, 6.0, 15.0):
        genes = front_like_genes(rep, 200, rng, spread)
        by_length[f"{np.median(model.measure_genes(rep, genes).length):.0f}"] = paths_per_second(
            model, rep, genes, SEARCH_SPACING)
    results["throughput"]["by_path_length"] = by_length
    print(json.dumps(results["throughput"]), flush=True)

    # C: the search alone, on arrays and on pymoo's objects, from the same seeded population.
    search = {"arrays": [], "pymoo_objects": []}
    for k in range(args.repeats):
        for name in search:
            result = run_nsga2(rep, model, scen.operators, 200, 500, k + 1, scen.hv_reference(),
                               initial=initial.genes, pymoo_objects=name == "pymoo_objects")
            search[name].append(result.seconds)
    results["nsga2_alone"] = {**search, **{f"{name}_median": float(np.median(v)) for name, v in search.items()}}
    print(json.dumps(results["nsga2_alone"]), flush=True)

    # D: where the pipeline's time goes.
    profiler = cProfile.Profile()
    profiler.enable()
    hybrid_pipeline(seed=1)
    profiler.disable()
    text = io.StringIO()
    pstats.Stats(profiler, stream=text).sort_stats("tottime").print_stats(15)
    results["profile_top"] = text.getvalue()
    print(text.getvalue())
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "performance.json").write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
