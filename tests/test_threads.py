"""Scoring a batch in several threads (model/threads.py) gives what one thread gives, value for value."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from hybridplan.cli import main
from hybridplan.io.scenario_file import load_scenario
from hybridplan.model import threads
from hybridplan.model.curves import Representation
from hybridplan.model.objectives import ObjectiveModel


@pytest.mark.parametrize("name, measures, radius", [
    ("case_e", ("potential",), 0.0),
    ("case_c", ("hindrance", "clearance"), 0.6),  # neighbourhood marks, the clearance column, the intrusion
    ("case_d", ("visibility",), 0.0),
])
def test_a_batch_scored_in_threads_equals_the_batch_scored_in_one(monkeypatch, name, measures, radius):
    scenario = load_scenario(name)
    model = ObjectiveModel(scenario.grid, measures, radius=radius)
    rep = Representation("bspline", 8, scenario.start, scenario.goal, scenario.grid.width, scenario.grid.height,
                         monotone=False)
    genes = np.random.default_rng(5).uniform(rep.lower, rep.upper, (61, rep.n_var))  # ranges of 15 and 16
    paths = rep.curve(rep.control_points(genes[:40]), 300)
    monkeypatch.setenv("HYBRIDPLAN_THREADS", "1")
    one_genes, one_paths = model.measure_genes(rep, genes), model.measure_paths(paths)
    monkeypatch.setenv("HYBRIDPLAN_THREADS", "4")
    assert threads.thread_count() == 4
    many_genes, many_paths = model.measure_genes(rep, genes), model.measure_paths(paths)
    for one, many in ((one_genes, many_genes), (one_paths, many_paths)):
        for field in ("length", "safeties", "crossings", "overshoot", "intrusion"):
            a, b = getattr(one, field), getattr(many, field)
            assert (a is None) == (b is None)
            if a is not None:
                np.testing.assert_array_equal(a, b)
    assert one_genes.crossings.any() and not one_genes.feasible.all()  # random curves: both kinds scored


def test_rows_are_split_into_ranges_that_cover_each_row_once(monkeypatch):
    monkeypatch.setenv("HYBRIDPLAN_THREADS", "3")
    seen = np.zeros(100, dtype=np.int64)
    ranges = []

    def work(lo, hi):
        ranges.append((lo, hi))
        np.add.at(seen, np.arange(lo, hi), 1)

    threads.over_rows(100, work)
    assert len(ranges) == 3 and np.all(seen == 1)
    ranges.clear()
    threads.over_rows(threads.MIN_ROWS + 3, work)  # too few rows for two threads: one range
    assert ranges == [(0, threads.MIN_ROWS + 3)]


def test_each_gives_every_result_in_order_on_several_threads(monkeypatch):
    monkeypatch.setenv("HYBRIDPLAN_THREADS", "2")
    names = set()

    def work(k):
        names.add(threading.current_thread().name)
        time.sleep(0.01 * (k % 3))  # jobs of unequal length finish out of order
        return k * k

    assert threads.each(work, list(range(12))) == [k * k for k in range(12)]
    assert len(names) == 2
    monkeypatch.setenv("HYBRIDPLAN_THREADS", "1")
    names.clear()
    assert threads.each(work, list(range(5))) == [k * k for k in range(5)]
    assert names == {threading.current_thread().name}


def test_a_bad_thread_count_is_refused_with_exit_status_2(monkeypatch, capsys):
    monkeypatch.setenv("HYBRIDPLAN_THREADS", "two")
    assert main(["pipeline", "case_e", "--generations", "2", "--quiet", "--no-report"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "HYBRIDPLAN_THREADS='two'" in err[0]


def _lengths(genes: np.ndarray) -> np.ndarray:
    scenario = load_scenario("case_e")
    rep = Representation("bspline", 8, scenario.start, scenario.goal, scenario.grid.width, scenario.grid.height,
                         monotone=False)
    return ObjectiveModel(scenario.grid, ("potential",)).measure_genes(rep, genes).length


def _lengths_into(genes: np.ndarray, queue) -> None:
    queue.put(_lengths(genes))


def test_a_process_forked_after_scoring_in_threads_scores_too(monkeypatch):
    # the parent's pool threads do not exist in a forked child: work handed to them would wait for ever
    import multiprocessing

    monkeypatch.setenv("HYBRIDPLAN_THREADS", "2")
    genes = np.random.default_rng(2).uniform(0.0, 64.0, (40, 16))
    here = _lengths(genes)  # in this process, through the pool
    assert threads._pool is not None
    fork = multiprocessing.get_context("fork")
    queue = fork.Queue()
    child = fork.Process(target=_lengths_into, args=(genes, queue))
    child.start()
    child.join(timeout=120)
    stuck = child.is_alive()
    if stuck:
        child.kill()
    assert not stuck
    np.testing.assert_array_equal(queue.get(timeout=10), here)
