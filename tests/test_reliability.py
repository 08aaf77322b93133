"""Reliability: fuzzed input gives only InputError (exit 2), same seed same result with every stage on,
crash-safe outputs, and edge-case maps."""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from helpers import cells_touched_by_sampling, independent_crossings
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hybridplan.cli import main
from hybridplan.errors import InputError
from hybridplan.io.maps import load_map, load_scen
from hybridplan.io.scenario_file import load_scenario, scenario_from_dict
from hybridplan.pipeline import PipelineOptions, run_pipeline
from hybridplan.refine.options import RefineOptions

FUZZ = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


@FUZZ
@given(data=st.binary(max_size=400), suffix=st.sampled_from([".map", ".txt", ".pgm", ".png", ".yaml", ".scen"]))
def test_random_bytes_to_every_loader_give_only_input_errors(tmp_path, data, suffix):
    path = tmp_path / f"fuzz{suffix}"
    path.write_bytes(data)
    try:
        loaded = load_scen(path) if suffix == ".scen" else load_map(path)
    except InputError as e:
        assert str(path) in str(e) or "fuzz" in str(e)
        return
    # what loads is well formed: a non-empty boolean grid, or queries of whole cells and finite lengths
    if suffix == ".scen":
        for q in loaded:
            assert all(isinstance(c, int) for c in (*q.start_cell, *q.goal_cell)) and np.isfinite(q.optimal_length)
    else:
        assert loaded.occupancy.dtype == bool and loaded.occupancy.ndim == 2 and min(loaded.occupancy.shape) >= 1


@FUZZ
@given(data=st.binary(max_size=200))
def test_random_bytes_behind_a_pgm_header(tmp_path, data):
    # A 4 x 4 8-bit PGM needs 16 pixel bytes: fewer is a truncated file; with 16 or more, the first 16 are
    # the pixels, top row first, and a dark one (below 128) is an obstacle.
    path = tmp_path / "m.pgm"
    path.write_bytes(b"P5\n4 4\n255\n" + data)
    if len(data) < 16:
        with pytest.raises(InputError, match="m.pgm"):
            load_map(path)
        return
    pixels = np.frombuffer(data[:16], dtype=np.uint8).reshape(4, 4)
    np.testing.assert_array_equal(load_map(path).occupancy, np.flipud(pixels < 128))


toml_values = st.recursive(
    st.none() | st.booleans() | st.integers(-10, 1000) | st.floats(-1e3, 1e3, allow_nan=False) | st.text(max_size=8),
    lambda children: st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=6), children, max_size=4),
    max_leaves=12)
keys = st.sampled_from(["name", "map", "task", "objectives", "representation", "nsga2", "rows", "start", "goal",
                        "safety", "kind", "pop_size", "generations", "file", "control_points", "monotone"])


@FUZZ
@given(data=st.dictionaries(keys, toml_values, max_size=6))
def test_random_scenario_structures_give_only_input_errors(tmp_path, data):
    try:
        scenario_from_dict(data, "fuzz.toml", tmp_path)
    except InputError as e:
        assert "fuzz.toml" in str(e) or str(tmp_path) in str(e)


VALID = {"map": {"rows": ["....", ".@..", "...."]}, "task": {"start": [0.5, 0.5], "goal": [3.5, 2.5]}}
FIELDS = st.sampled_from([
    ("map", "rows"), ("map", "unknown"), ("task", "start"), ("task", "goal"), ("objectives", "safety"),
    ("objectives", "penalty_mode"), ("objectives", "reference_point"), ("representation", "kind"),
    ("representation", "control_points"), ("representation", "monotone"), ("nsga2", "pop_size"),
    ("nsga2", "generations"), ("nsga2", "crossover"), ("nsga2", "mutation_rate"), ("vehicle", "max_curvature"),
])
TAKEN_AS_GIVEN = {("representation", "kind"): "kind", ("representation", "control_points"): "control_points",
                  ("representation", "monotone"): "monotone", ("nsga2", "pop_size"): "pop_size",
                  ("nsga2", "generations"): "generations", ("objectives", "penalty_mode"): "penalty_mode"}


@FUZZ
@given(changes=st.lists(st.tuples(FIELDS, toml_values | st.sampled_from(["auto", "bspline", "sbx", "penalty"])),
                        min_size=1, max_size=3, unique_by=lambda c: c[0]))
def test_a_valid_scenario_with_random_values_loads_as_given_or_names_a_key(tmp_path, changes):
    # Past the [map] check: a valid scenario with up to three values replaced by random ones.
    data = {table: dict(values) for table, values in VALID.items()}
    for (table, key), value in changes:
        data.setdefault(table, {})[key] = value
    try:
        s = scenario_from_dict(data, "fuzz.toml", tmp_path)
    except InputError as e:
        message = str(e)
        assert "fuzz.toml" in message
        # it names a key that was changed ('map.rows', or 'rows' in [map]), or the task that a changed map
        # or value made impossible
        assert any(f"'{table}.{key}'" in message or (f"[{table}]" in message and f"'{key}'" in message)
                   for (table, key), _ in changes) or "task." in message
        return
    for field, value in changes:
        if field in TAKEN_AS_GIVEN:
            assert getattr(s, TAKEN_AS_GIVEN[field]) == value
    assert s.grid.is_free_point(s.start) and s.grid.is_free_point(s.goal) and s.grid.connected(s.start, s.goal)


@FUZZ
@given(rows=st.lists(st.text(alphabet=".@#", min_size=3, max_size=3), min_size=1, max_size=4),
       start=st.tuples(st.floats(-1, 4), st.floats(-1, 4)), goal=st.tuples(st.floats(-1, 4), st.floats(-1, 4)))
def test_random_tasks_load_or_fail_clearly(rows, start, goal):
    data = {"map": {"rows": rows}, "task": {"start": list(start), "goal": list(goal)}}
    try:
        s = scenario_from_dict(data, "t.toml", Path("."))
    except InputError:
        return
    assert s.grid.is_free_point(s.start) and s.grid.is_free_point(s.goal) and s.grid.connected(s.start, s.goal)


def test_the_command_turns_fuzzed_files_into_exit_2(tmp_path, capsys):
    (tmp_path / "bad.toml").write_bytes(bytes(range(256)))
    assert main(["pipeline", str(tmp_path / "bad.toml")]) == 2
    (tmp_path / "worse.toml").write_text("[map]\nfile = 'm.map'\n[task]\nstart=[0.5,0.5]\ngoal=[1.5,0.5]\n")
    (tmp_path / "m.map").write_bytes(os.urandom(300))
    assert main(["pipeline", str(tmp_path / "worse.toml")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all(line.startswith("hybridplan: error:") for line in err)


def test_same_seed_same_result_with_ompl_seeding_and_casadi_refinement():
    scen = load_scenario("case_c")
    opts = PipelineOptions(seed_with="rrt", refine=True, seed=9, pop_size=24, generations=8,
                           refinement=RefineOptions(method="nlp"))
    a, b = run_pipeline(scen, opts), run_pipeline(scen, opts)
    assert np.array_equal(a.values, b.values)
    assert [s.source for s in a.solutions] == [s.source for s in b.solutions]
    same = lambda f: [(m["accepted"], m["after"], m["ipopt_status"], m["iterations"])  # noqa: E731
                      for m in f.run["refinement"]["members"]]
    assert same(a) == same(b) and len(same(a)) >= 1


def test_same_seed_same_result_with_descent_refinement():
    scen = load_scenario("case_b")
    opts = PipelineOptions(seed_with="rrt", seed=4, pop_size=30, generations=20,
                           refinement=RefineOptions(work_share=2.0))
    a, b = run_pipeline(scen, opts), run_pipeline(scen, opts)
    assert a.run["refinement"]["moves"] > 0  # the descent did something to compare
    assert np.array_equal(a.values, b.values)
    assert all(np.array_equal(x.control_points, y.control_points) for x, y in zip(a.solutions, b.solutions))


def edge(rows, start, goal, **extra):
    data = {"map": {"rows": rows}, "task": {"start": start, "goal": goal},
            "representation": {"kind": "bspline", "control_points": 3, "monotone": False}, **extra}
    return scenario_from_dict(data, "edge", Path("."))


@pytest.mark.parametrize("name, scen", [
    ("adjacent", lambda: edge(["....", "...."], [0.5, 0.5], [1.5, 0.5])),
    ("free map", lambda: edge(["." * 12] * 12, [0.5, 0.5], [11.5, 11.5])),
    ("1 x N corridor", lambda: edge(["." * 20], [0.5, 0.5], [19.5, 0.5])),
    ("one-cell passage", lambda: edge(["....@....", "....@....", ".........", "....@....", "....@...."],
                                      [0.5, 0.5], [8.5, 4.5])),
])
def test_edge_case_maps_plan_feasible_fronts(name, scen):
    s = scen()
    front = run_pipeline(s, PipelineOptions(seed_with="rrtconnect", seed=1, pop_size=16, generations=15))
    assert any(sol.feasible for sol in front.solutions), name
    for sol in front.solutions:
        if sol.feasible:  # checked on the written path by plain sampling, not by the objective module
            path = sol.path
            assert sol.objectives[0] == pytest.approx(np.linalg.norm(np.diff(path, axis=0), axis=1).sum(), rel=1e-4)
            assert independent_crossings(path, s.grid.occupancy) == 0
            assert path.min() >= -1e-9 and (path.max(axis=0) <= [s.width + 1e-9, s.height + 1e-9]).all()
            if name == "one-cell passage":  # the only way through the wall at x = 4 is its cell (4, 2)
                assert (4, 2) in cells_touched_by_sampling(path)


def test_one_cell_wide_map_is_a_corridor_the_straight_line_solves():
    s = edge(["." * 20], [0.5, 0.5], [19.5, 0.5])
    front = run_pipeline(s, PipelineOptions(seed=1, pop_size=16, generations=10))
    best = min(sol.objectives[0] for sol in front.solutions if sol.feasible)
    assert best == pytest.approx(19.0, rel=0.02)


def _count_done(db_path: Path) -> int:
    try:
        db = sqlite3.connect(db_path, timeout=5)
        return db.execute("SELECT COUNT(*) FROM runs WHERE status = 'done'").fetchone()[0]
    except sqlite3.Error:
        return 0


def _interruptible() -> None:
    """In the child before it runs: SIGINT at its default and not blocked. A shell starts background jobs
    with SIGINT ignored, and Python then installs no KeyboardInterrupt for it (the suite run as `.ci/run &`
    saw the ablation finish instead of stop); a blocked mask, which exec keeps, would hold it back too."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, [signal.SIGINT])


def _start_ablation(out: Path, runs: int, wait_for_done: int) -> tuple[list[str], subprocess.Popen]:
    """Start the installed command on an ablation and return once `wait_for_done` runs are stored.
    Each run is long enough (a few tenths of a second) that the poll sees the count before all finish."""
    command = [str(Path(sys.executable).parent / "hybridplan"), "ablation", "case_a", "--arms", "random",
               "--runs", str(runs), "--pop-size", "24", "--generations", "150", "--jobs", "1", "--out", str(out),
               "--quiet", "--no-report"]
    proc = subprocess.Popen(command, cwd=out.parent, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=_interruptible)
    deadline = time.time() + 240
    while _count_done(out / "runs.sqlite") < wait_for_done and time.time() < deadline and proc.poll() is None:
        time.sleep(0.02)
    return command, proc


@pytest.mark.slow
def test_sigkill_mid_ablation_then_rerun_recomputes_nothing_finished(tmp_path):
    out = tmp_path / "abl"
    command, proc = _start_ablation(out, runs=10, wait_for_done=2)
    proc.send_signal(signal.SIGKILL)
    proc.communicate()
    db = sqlite3.connect(out / "runs.sqlite")
    done = db.execute("SELECT k, finished FROM runs WHERE status = 'done' ORDER BY k").fetchall()
    assert 2 <= len(done) < 10
    for k, _ in done:  # every run marked done has its complete front
        json.loads((out / "runs" / "random" / str(k) / "front.json").read_text())
    for path in out.rglob("front.json"):  # no front file is ever partial, done or not
        json.loads(path.read_text())
    assert subprocess.run(command, cwd=tmp_path, capture_output=True, timeout=600).returncode == 0
    after = dict(db.execute("SELECT k, finished FROM runs WHERE status = 'done'").fetchall())
    assert len(after) == 10
    for k, finished in done:
        assert after[k] == finished  # finished runs were kept, not recomputed


@pytest.mark.slow
def test_ctrl_c_stops_an_ablation_cleanly_and_it_resumes(tmp_path):
    out = tmp_path / "abl"
    command, proc = _start_ablation(out, runs=8, wait_for_done=1)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err  # seen once as 1 in a loaded full run: its stderr says which run failed how
    assert err.strip() == "hybridplan: interrupted"
    db = sqlite3.connect(out / "runs.sqlite")
    assert db.execute("PRAGMA integrity_check").fetchone() == ("ok",)
    done_before = _count_done(out / "runs.sqlite")
    assert 1 <= done_before < 8
    assert subprocess.run(command, cwd=tmp_path, capture_output=True, timeout=600).returncode == 0
    assert _count_done(out / "runs.sqlite") == 8


@pytest.mark.parametrize("flag,value,named", [
    ("--pipeline", "fancy", "fancy"), ("--refine-select", "some", "some"), ("--refine-select", "0", "'0'"),
    ("--seed-fraction", "1.5", "1.5"), ("--seed-fraction", "0", "'0'"), ("--seed-time", "-1", "-1"),
    ("--refine-time", "soon", "soon"), ("--lattice-members", "0", "'0'"), ("--seed-with", "rrt-onl", "rrt-onl"),
])
def test_each_pipeline_flag_refuses_a_bad_value_in_one_line(capsys, flag, value, named):
    assert main(["pipeline", "case_a", flag, value, "--quiet", "--no-report"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and named in err[0] and (flag in err[0] or "pipeline" in err[0])


def test_report_on_a_corrupt_front_json_and_an_arm_named_twice(tmp_path, capsys):
    (tmp_path / "front.json").write_text('{"objectives": {"length": "min"}, "solutions": [{"feasible": 1}]}')
    assert main(["report", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "front.json" in err[0]
    assert main(["ablation", "case_a", "--arms", "random,rrt,random", "--runs", "1", "--out",
                 str(tmp_path / "abl")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "twice" in err[0] and not (tmp_path / "abl").exists()


def test_a_ctrl_c_wrapped_by_compiled_code_is_still_an_interrupt():
    """A KeyboardInterrupt that lands inside numba code comes back as a SystemError caused by it (seen in
    CI: "CPUDispatcher(<function _shortest ...>) returned a result with an exception set"); the ablation
    and the command line must stop on it, not record a failed run."""
    from hybridplan.errors import interrupted

    try:
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as inner:
            raise SystemError("returned a result with an exception set") from inner
    except SystemError as wrapped:
        assert interrupted(wrapped)
    assert not interrupted(SystemError("a real failure")) and not interrupted(ValueError("x"))
    assert interrupted(KeyboardInterrupt())
