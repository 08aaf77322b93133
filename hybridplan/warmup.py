"""`hybridplan warm-up`: compile every numba kernel once, into numba's on-disk cache.

The kernels are compiled on first use and cached (`cache=True`) beside the installed package, so only a
fresh install's first run pays for it: 40-70 s on this project's 2-core machines, against a few seconds
for a warm run. The warm-up pays it once, as part of the install (the README's Quick start runs it). It
runs small real jobs, not calls made up for the purpose, so the kernels are compiled for exactly the
argument types the commands pass (a kernel called with another array layout, dtype or read-only flag
would compile again). The jobs together reach every command's kernels: the seeding (OMPL and the
lattice), each safety measure, both representations and both decodings, a vehicle radius and shapes,
the front files, export, pick and replan.

The command line (`hybridplan.cli.main`) is handed in by the `warm-up` command itself, so that this module
does not import the command line that imports it. The jobs run in two processes. Numba looks in its
cache at a kernel's first call, so a kernel one process has compiled and written is loaded, not compiled,
by the other: the first two jobs start on different kernels (one the seeding's, the other the search's).
"""

from __future__ import annotations

import multiprocessing
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from hybridplan.io.builtins import builtin_folder

# Each job is a command line, with {tmp} the warm-up's scratch folder. Budgets are tiny: the types a kernel
# is compiled for do not depend on them.
_TINY = ["--pop-size", "8", "--generations", "2", "--no-report", "--quiet", "--seed-time", "2"]
JOBS: tuple[tuple[str, ...], ...] = (
    ("pipeline", "case_e", "--seed-with", "rrt", *_TINY, "--out", "{tmp}/case_e"),
    ("pipeline", "case_e", "--seed-with", "random", *_TINY, "--out", "{tmp}/case_e_random"),
    ("pipeline", "case_a", "--seed-with", "rrt", *_TINY, "--out", "{tmp}/case_a"),
    ("pipeline", "case_c", "--seed-with", "rrt", *_TINY, "--out", "{tmp}/case_c"),
    ("pipeline", "case_b_three", "--seed-with", "rrt", *_TINY, "--out", "{tmp}/case_b_three"),
    ("pipeline", "warehouse", "--seed-with", "rrt", "--radius", "0.6", *_TINY, "--out", "{tmp}/warehouse"),
    ("pipeline", "case_e", "--seed-with", "rrt", "--radius", "0.5", *_TINY, "--out", "{tmp}/case_e_radius"),
    # the clearance: the limit's tangent graph and the epigraph NLP's kernels
    ("pipeline", "{tmp}/clearance.toml", *_TINY, "--out", "{tmp}/clearance"),
)
# Jobs that read a folder the jobs above wrote.
FOLLOW_UPS: tuple[tuple[str, ...], ...] = (
    ("export", "{tmp}/warehouse", "--format", "csv"),
    ("pick", "{tmp}/case_e", "--knee", "--export", "nav_path"),
    ("replan", "{tmp}/case_e", "--add-obstacles", "{tmp}/obstacles.toml", "--generations", "2", "--no-report",
     "--quiet", "--out", "{tmp}/case_e_replan"),
)
# Free cells on case_e's one route over the T-shaped block (cell (37, 44) lies on 164 of the 186 paths of a
# full run's front), for the replan job: members break, and it repairs them.
_OBSTACLES_TOML = 'frame = "cells"\ncells = [[36, 44], [37, 44], [38, 44]]\n'
# case_b's map with the clearance as its safety (no built-in scenario has it)
_CLEARANCE_TOML = 'name = "clearance"\n[map]\nfile = "{map}"\n[task]\nstart = [0.5, 0.5]\ngoal = [63.5, 63.5]\n' \
    '[objectives]\nsafety = "clearance"\n'


def _run(main: Callable[[list[str]], int], job: tuple[str, ...], tmp: str) -> tuple[str, int, float]:
    """Run one command line with `main` in this (worker) process; (its text, exit status, seconds)."""
    import contextlib
    import io

    argv = [part.format(tmp=tmp) for part in job]
    t0 = time.perf_counter()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        status = main(argv)
    return " ".join(job[:2]).replace("{tmp}/", ""), status, time.perf_counter() - t0


def warm_up(main: Callable[[list[str]], int], quiet: bool = False, jobs: int = 2) -> int:
    """Compile the kernels: run JOBS, then FOLLOW_UPS, `jobs` at a time, each with `main` (the command line's
    entry point; it reaches the workers by name); 0, or 1 if a job failed."""
    say = (lambda text: None) if quiet else (lambda text: print(text, file=sys.stderr, flush=True))
    t0 = time.perf_counter()
    failed = []
    with tempfile.TemporaryDirectory(prefix="hybridplan-warm-up-") as tmp:
        (Path(tmp) / "obstacles.toml").write_text(_OBSTACLES_TOML)
        case_b = Path(str(builtin_folder("scenarios") / "case_b.map"))
        (Path(tmp) / "clearance.toml").write_text(_CLEARANCE_TOML.format(map=case_b.as_posix()))
        # spawn: a fresh interpreter per worker, as a command is (no state forked from this one).
        with multiprocessing.get_context("spawn").Pool(jobs) as pool:
            for batch in (JOBS, FOLLOW_UPS):
                for text, status, seconds in pool.imap_unordered(_run_in_pool, [(main, job, tmp) for job in batch]):
                    # Exit 3 (nothing feasible, at these budgets) still ran every stage and wrote the files.
                    if status not in (0, 3):
                        failed.append(text)
                    say(f"warm-up: {text} ({seconds:.1f} s{'' if status in (0, 3) else f', exit {status}'}); "
                        f"{time.perf_counter() - t0:.0f} s in all")
    if failed:
        print(f"hybridplan warm-up: these jobs failed: {', '.join(failed)}", file=sys.stderr)
        return 1
    say(f"warm-up: kernels compiled and cached in {time.perf_counter() - t0:.0f} s")
    return 0


def _run_in_pool(args: tuple[Callable[[list[str]], int], tuple[str, ...], str]) -> tuple[str, int, float]:
    return _run(*args)
