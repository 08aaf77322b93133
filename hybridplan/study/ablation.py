"""Ablation studies: arms x runs of the same pipeline, executed locally or on Dask, stored in SQLite.

Run k of every arm uses seed `seed + k`, so arms differ only in what the arm changes. Workers compute
a run and return its front as plain data; only this (parent) process writes files and the store, in
the order: front file (temporary name, then rename), then the store's `done` transaction.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path

from hybridplan.errors import InputError, interrupted
from hybridplan.io.atomic import write_text_atomic
from hybridplan.pipeline import SEEDERS
from hybridplan.progress import Progress
from hybridplan.study.store import Store


@dataclass(frozen=True)
class Arm:
    name: str  # as written: random, rrt, rrt+refine
    seed_with: str
    refine: bool


def parse_arms(text: str) -> list[Arm]:
    arms = []
    for name in (part.strip() for part in text.split(",")):
        base, _, extra = name.partition("+")
        if base not in SEEDERS or extra not in ("", "refine"):
            raise InputError(f"--arms: unknown arm {name!r} "
                             f"(allowed: {', '.join(SEEDERS)}, each with optional +refine)")
        arms.append(Arm(name, base, extra == "refine"))
    if len({a.name for a in arms}) != len(arms):
        raise InputError(f"--arms: an arm is named twice in {text!r}")
    return arms


@dataclass(frozen=True)
class RunSpec:
    scenario: str  # a built-in name or a path: each worker loads it itself
    arm: Arm
    k: int
    seed: int
    pop_size: int | None
    generations: int | None


def execute_run(spec: RunSpec) -> tuple[RunSpec, str, dict]:
    """Compute one run (in a worker): returns (spec, front.json text, summary numbers)."""
    from hybridplan.front import front_json
    from hybridplan.io.scenario_file import load_scenario
    from hybridplan.model.metrics import natural_hypervolume
    from hybridplan.pipeline import PipelineOptions, run_pipeline

    scenario = load_scenario(spec.scenario)
    front = run_pipeline(scenario, PipelineOptions(seed_with=spec.arm.seed_with, refine=spec.arm.refine,
                                                   seed=spec.seed, pop_size=spec.pop_size,
                                                   generations=spec.generations, quiet=True))
    senses = scenario.objective_model().senses
    feasible = [s.objectives for s in front.solutions if s.feasible]
    final_hv = natural_hypervolume(feasible, senses, front.reference_point)
    history = [{"generation": r.generation, "evaluations": r.evaluations, "hypervolume": r.hypervolume,
                "feasible": r.feasible} for r in front.history]
    # A stored run keeps its control points, not its paths: they rebuild every curve (read_front), and
    # a run's front stays small (under 1 MB on case_e) however many runs an ablation holds.
    return spec, front_json(front, paths=False), {
        "seconds": front.run["seconds"], "evaluations": front.run["evaluations"], "final_hv": final_hv,
        "feasible": bool(feasible), "history": history}


@dataclass(frozen=True)
class AblationOptions:
    arms: tuple[Arm, ...]
    runs: int
    seed: int = 1
    pop_size: int | None = None
    generations: int | None = None
    jobs: int = 2
    executor: str = "local"  # local | dask
    scheduler: str | None = None  # a dask.distributed scheduler address; None = a LocalCluster
    force: bool = False
    quiet: bool = True

    def stored(self) -> dict:
        """What identifies the experiment: a resumed run must match it."""
        return {"arms": [a.name for a in self.arms], "runs": self.runs, "seed": self.seed,
                "pop_size": self.pop_size, "generations": self.generations}


def run_ablation(scenario: str, folder: str | Path, options: AblationOptions,
                 on_run_done: Callable[[RunSpec], None] | None = None) -> Store:
    """Run every (arm, k) not yet done in `folder`; finished runs are kept and never recomputed.

    `on_run_done` is called in this process after each run is stored (the tests use it to break off
    part-way, as a crash would).
    """
    folder = Path(folder)
    store = Store(folder / "runs.sqlite")
    store.open_experiment(scenario, options.stored(), options.force)
    done = store.finished()
    todo = [RunSpec(scenario, arm, k, options.seed + k, options.pop_size, options.generations)
            for k in range(options.runs) for arm in options.arms if (arm.name, k) not in done]
    progress = Progress("ablation runs", options.runs * len(options.arms), quiet=options.quiet)
    progress.update(len(done), f"{len(done)} already done")
    for spec in todo:
        store.mark_running(spec.arm.name, spec.k, spec.seed)

    def record(spec: RunSpec, text: str, result: dict) -> None:
        relative = Path("runs") / spec.arm.name / str(spec.k) / "front.json"
        write_text_atomic(folder / relative, text)
        store.record_done(spec.arm.name, spec.k, result["seconds"], result["evaluations"], result["final_hv"],
                          result["feasible"], str(relative), result["history"])
        done.add((spec.arm.name, spec.k))
        progress.update(len(done), f"{spec.arm.name} #{spec.k}")
        if on_run_done is not None:
            on_run_done(spec)

    def fail(spec: RunSpec, error: Exception) -> None:
        """A run that raised is stored as failed (a rerun computes it again); the others go on."""
        store.mark_failed(spec.arm.name, spec.k)
        # said even with --quiet: a failure is not progress
        print(f"hybridplan ablation: run {spec.arm.name} #{spec.k} failed ({type(error).__name__}: {error})",
              file=sys.stderr, flush=True)

    if options.executor == "dask":
        _run_dask(todo, options, record, fail)
    else:
        _run_local(todo, options, record, fail)
    return store


def _run_local(todo: list[RunSpec], options: AblationOptions, record, fail) -> None:
    if options.jobs <= 1:
        for spec in todo:
            try:
                outcome = execute_run(spec)
            except Exception as error:  # one run's failure is recorded; Ctrl-C and exits still stop all
                if interrupted(error):  # a Ctrl-C inside numba code, wrapped in a SystemError
                    raise KeyboardInterrupt from error
                fail(spec, error)
            else:
                record(*outcome)
        return
    # spawn: workers start clean (no forked OMPL, numba or BLAS state).
    with ProcessPoolExecutor(max_workers=options.jobs, mp_context=get_context("spawn")) as pool:
        pending = {pool.submit(execute_run, spec): spec for spec in todo}
        try:
            while pending:
                finished, _ = wait(pending, return_when=FIRST_COMPLETED)
                for future in finished:
                    spec = pending.pop(future)
                    try:
                        outcome = future.result()
                    except Exception as error:
                        fail(spec, error)
                    else:
                        record(*outcome)
        except BaseException:
            for future in pending:
                future.cancel()
            raise


def _run_dask(todo: list[RunSpec], options: AblationOptions, record, fail) -> None:
    try:
        from dask.distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise InputError("--executor dask: dask.distributed is not installed "
                         "(pip install 'hybridplan[dask]')") from None
    cluster = None
    if options.scheduler:
        try:
            client = Client(options.scheduler, timeout=10)
        except (OSError, TimeoutError, ValueError) as e:
            raise InputError(f"--scheduler {options.scheduler}: cannot reach a dask scheduler there "
                             f"({type(e).__name__}: {e})") from None
    else:
        cluster = LocalCluster(n_workers=options.jobs, threads_per_worker=1, processes=True,
                               dashboard_address=None)
        client = Client(cluster)
    try:
        futures = {client.submit(execute_run, spec, pure=False): spec for spec in todo}
        for future in as_completed(list(futures)):
            try:
                outcome = future.result()
            except Exception as error:
                fail(futures[future], error)
            else:
                record(*outcome)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
