"""`hybridplan warm-up` compiles what the commands use: after it, in a numba cache of its own, the main job and
the other commands compile no kernel (numba's own per-dispatcher cache statistics, read in the process
that ran the command)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

# Runs one command line in this process, then prints, per hybridplan kernel that numba compiled rather
# than loaded from its cache, the number of signatures it compiled.
_COUNT_COMPILES = """
import json, sys
from hybridplan.cli import main
status = main(sys.argv[1:])
compiled = {}
for name, module in list(sys.modules.items()):
    if name.startswith("hybridplan"):
        for attr, value in vars(module).items():
            stats = getattr(value, "stats", None)
            if stats is not None and hasattr(value, "py_func"):
                misses = sum(stats.cache_misses.values())
                if misses:
                    compiled[value.py_func.__module__ + "." + value.py_func.__name__] = misses
print(json.dumps({"status": status, "compiled": compiled}))
"""


def _run(args: list[str], env: dict) -> dict:
    done = subprocess.run([sys.executable, "-c", _COUNT_COMPILES, *args], env=env, capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def warm_cache(tmp_path_factory) -> dict:
    cache = tmp_path_factory.mktemp("numba-cache")
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache)}
    done = subprocess.run([sys.executable, "-m", "hybridplan", "warm-up", "--quiet"], env=env, capture_output=True,
                          text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stderr == ""  # --quiet
    return env


@pytest.fixture(scope="module")
def main_job(warm_cache, tmp_path_factory) -> tuple[dict, Path]:
    """The README's main job, run after the warm-up: (what it compiled, its folder)."""
    folder = tmp_path_factory.mktemp("main") / "case_e"
    return _run(["pipeline", "case_e", "--seed-with", "rrt", "--out", str(folder), "--quiet"], warm_cache), folder


def test_after_warm_up_the_main_job_compiles_nothing(main_job):
    out, folder = main_job
    assert out["status"] == 0
    assert out["compiled"] == {}
    assert (folder / "report.pdf").is_file()


def test_in_an_empty_cache_a_command_does_compile(main_job, tmp_path):
    """The check above can fail: with an empty cache, even an export of that front compiles kernels."""
    _, folder = main_job
    out = _run(["export", str(folder), "--format", "csv"], {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)})
    assert out["status"] == 0
    assert out["compiled"] != {}


def test_after_warm_up_other_commands_compile_nothing(warm_cache, tmp_path, test_data):
    ros_map = test_data / "ros" / "turtlebot3" / "map.yaml"
    runs = [
        ["pipeline", str(ros_map), "--frame", "map", "--start=-2.0,0.55", "--goal=2.0,-0.55", "--radius", "0.105",
         "--pop-size", "20", "--generations", "10", "--no-report", "--quiet", "--out", str(tmp_path / "tb3")],
        ["pipeline", "case_c", "--pop-size", "20", "--generations", "10", "--no-report", "--quiet",
         "--out", str(tmp_path / "c")],
        ["export", str(tmp_path / "tb3"), "--format", "nav_path"],
        ["pick", str(tmp_path / "c"), "--knee"],
    ]
    for args in runs:
        out = _run(args, warm_cache)
        assert out["status"] in (0, 3), args
        assert out["compiled"] == {}, args


_SIGNATURES = """
import json
import numpy as np
from hybridplan.seeding.lattice import _shortest, build_lattice, supported_front
from hybridplan.model.cell_walk import _score_paths, _score_spans
from hybridplan.io.scenario_file import load_scenario
for name in ("case_e", "case_c", "case_b_three"):  # potential; hindrance; potential and visibility
    scenario = load_scenario(name)
    rep, model = scenario.representation(), scenario.objective_model()
    genes = np.random.default_rng(1).uniform(rep.lower, rep.upper, (4, rep.n_var))
    model.measure_genes(rep, genes)
    model.measure_paths(rep.curve(rep.control_points(genes), 200))
    writable_costs = np.array(scenario.grid.potential)
    supported_front(build_lattice(scenario.grid, writable_costs), scenario.start, scenario.goal, 3)
print(json.dumps([len(k.signatures) for k in (_score_spans, _score_paths, _shortest)]))
"""


def test_every_safety_measure_is_scored_by_one_compilation_of_each_kernel():
    """A kernel compiles once per argument types, and a read-only array is another type than a writable one:
    the fields of each measure, the stand-in for an unused one and the lattice's costs all reach the scoring
    kernels as the same types, so neither compiles a second time (each compilation costs 10-20 s)."""
    done = subprocess.run([sys.executable, "-c", _SIGNATURES], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    assert json.loads(done.stdout.strip().splitlines()[-1]) == [1, 1, 1]
