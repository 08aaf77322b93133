"""Ablation studies end to end: the store (checked with SQL), statistics recomputed from the fronts,
resuming, refusing changed options, the Dask executor, and the report."""

from __future__ import annotations

import json
import sqlite3

import numpy as np
import pytest
from helpers import distance_to_polyline, scipy_curve
from pypdf import PdfReader
from scipy.stats import mannwhitneyu, wilcoxon

from hybridplan.cli import main
from hybridplan.errors import InputError
from hybridplan.front import read_front
from hybridplan.io.builtins import builtin_folder
from hybridplan.io.scenario_file import load_scenario
from hybridplan.model.metrics import hypervolume_2d
from hybridplan.report.ablation_report import ablation_data, attainment_data, median_attainment
from hybridplan.report.pipeline_report import ROWS_PER_TABLE_PAGE
from hybridplan.seeding.lattice_seeds import reference_front
from hybridplan.study.ablation import AblationOptions, parse_arms, run_ablation
from hybridplan.study.stats import vargha_delaney_a12

ARGS = ["ablation", "case_a", "--arms", "random,rrt", "--runs", "3", "--pop-size", "20", "--generations", "6",
        "--jobs", "1", "--quiet"]


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    out = tmp_path_factory.mktemp("abl")
    assert main([*ARGS, "--out", str(out)]) == 0
    return out


def test_store_holds_every_run_and_its_progress(small):
    db = sqlite3.connect(small / "runs.sqlite")
    assert db.execute("SELECT scenario FROM experiment").fetchone() == ("case_a",)
    rows = db.execute("SELECT arm, k, seed, status, evaluations, front_path FROM runs ORDER BY arm, k").fetchall()
    assert [(a, k, s, st) for a, k, s, st, _, _ in rows] == [
        ("random", 0, 1, "done"), ("random", 1, 2, "done"), ("random", 2, 3, "done"),
        ("rrt", 0, 1, "done"), ("rrt", 1, 2, "done"), ("rrt", 2, 3, "done")]  # run k of every arm: seed 1 + k
    for *_, evaluations, front_path in rows:
        assert (small / front_path).exists() and evaluations >= 20 * 6 * 0.9
    counts = db.execute("SELECT arm, k, COUNT(*), MAX(generation) FROM progress GROUP BY arm, k").fetchall()
    assert all(c == 6 and g == 6 for _, _, c, g in counts) and len(counts) == 6


def test_a_stored_run_holds_control_points_that_rescore_to_its_objectives_and_rebuild_its_paths(small):
    """A run's front is kept small (no paths); what it keeps must still prove every claim: the control
    points, scored again, give the stored objectives, and `read_front` redraws curves from them."""
    scenario = load_scenario("case_a")
    rep, model = scenario.representation(), scenario.objective_model()
    for arm in ("random", "rrt"):
        path = small / "runs" / arm / "0" / "front.json"
        data = json.loads(path.read_text())
        assert path.stat().st_size < 2**20 and all("path" not in s for s in data["solutions"])
        ctrl = np.array([s["control_points"] for s in data["solutions"]])
        genes = np.array([rep.genes_of(c[1:-1]) for c in ctrl])
        np.testing.assert_array_equal(rep.control_points(genes), ctrl)  # written in full: the same curves
        metrics = model.measure_genes(rep, genes)
        stored = np.array([[s["objectives"]["length"], s["objectives"]["potential"]] for s in data["solutions"]])
        np.testing.assert_allclose(model.natural(metrics), stored, rtol=1e-12)
        assert list(metrics.feasible) == [s["feasible"] for s in data["solutions"]]
        front = read_front(path)
        rep_info = data["scenario"]["representation"]
        for sol, c in zip(front.solutions, ctrl):
            curve = scipy_curve(rep_info["kind"], rep_info["monotone"], c)
            assert distance_to_polyline(curve, sol.path).max() <= 1e-3
            assert np.allclose(sol.path[[0, -1]], c[[0, -1]])
    # and the report of one run's folder draws them
    run = small / "runs" / "rrt" / "0"
    assert main(["report", str(run)]) == 0
    table_pages = -(-len(read_front(run / "front.json").solutions) // ROWS_PER_TABLE_PAGE)
    assert len(PdfReader(run / "report.pdf").pages) == 5 + table_pages


def test_summary_is_recomputed_from_the_stored_fronts(small):
    summary = json.loads((small / "summary.json").read_text())
    ref = summary["reference_point"]
    finals = {}
    for arm in ("random", "rrt"):
        finals[arm] = []
        for k in range(3):
            front = json.loads((small / "runs" / arm / str(k) / "front.json").read_text())
            pts = np.array([[s["objectives"]["length"], s["objectives"]["potential"]]
                            for s in front["solutions"] if s["feasible"]]).reshape(-1, 2)
            finals[arm].append(hypervolume_2d(pts, ref) if len(pts) else 0.0)
        entry = summary["arms"][arm]
        assert entry["final_hypervolumes"] == pytest.approx(finals[arm])
        assert entry["final_hypervolume"]["median"] == pytest.approx(np.median(finals[arm]))
        q1, q3 = np.percentile(finals[arm], [25, 75])
        assert entry["final_hypervolume"]["iqr"] == pytest.approx(q3 - q1)
    vs = summary["arms"]["rrt"]["vs_first"]
    assert vs["mann_whitney_p"] == pytest.approx(mannwhitneyu(finals["rrt"], finals["random"]).pvalue)
    wins = sum((a > b) + 0.5 * (a == b) for a in finals["rrt"] for b in finals["random"]) / 9
    assert vs["a12"] == pytest.approx(wins)
    # paired: run k of each arm has the same seed
    mine, theirs = np.array(finals["rrt"]), np.array(finals["random"])
    differ = mine != theirs
    assert vs["pairs"] == 3 and vs["larger_in"] == int((mine > theirs).sum())
    assert vs["wilcoxon_p"] == pytest.approx(wilcoxon(mine[differ], theirs[differ]).pvalue if differ.any() else 1.0)
    ratios = [a / b for a, b in zip(mine, theirs) if b > 0]
    assert vs["median_ratio"] == (pytest.approx(np.median(ratios)) if ratios else None)
    best = max(np.median(finals["random"]), np.median(finals["rrt"]))
    assert summary["target_hypervolume"] == pytest.approx(0.95 * best)
    exact = hypervolume_2d(reference_front(load_scenario("case_a")).values, ref)
    assert summary["exact_reference"]["hypervolume"] == pytest.approx(exact)
    for arm in ("random", "rrt"):
        assert summary["arms"][arm]["fraction_of_reference"]["median"] == pytest.approx(np.median(finals[arm]) / exact)


def test_progress_statistics_are_recomputed_from_the_store(small):
    # success rate from the stored fronts; evaluations to the target and hypervolume against evaluations
    # from the progress table, read with plain SQL
    summary = json.loads((small / "summary.json").read_text())
    db = sqlite3.connect(small / "runs.sqlite")
    target = summary["target_hypervolume"]
    medians = {}
    for arm in ("random", "rrt"):
        entry = summary["arms"][arm]
        feasible = [any(s["feasible"] for s in json.loads((small / "runs" / arm / str(k) / "front.json")
                                                          .read_text())["solutions"]) for k in range(3)]
        assert entry["success_rate"] == pytest.approx(np.mean(feasible))
        curves = [db.execute("SELECT evaluations, hypervolume FROM progress WHERE arm = ? AND k = ? "
                             "ORDER BY generation", (arm, k)).fetchall() for k in range(3)]
        reach = [next((float(e) for e, h in c if h >= target), None) for c in curves]
        assert entry["evaluations_to_target"] == reach
        finite = [r if r is not None else np.inf for r in reach]
        medians[arm] = float(np.median(finite)) if np.isfinite(np.median(finite)) else None
        assert entry["median_evaluations_to_target"] == medians[arm]
        by_evals = entry["hypervolume_by_evaluations"]
        assert by_evals["evaluations"] == [e for e, _ in curves[0]]
        np.testing.assert_allclose(by_evals["median"], np.median([[h for _, h in c] for c in curves], axis=0))
    ratio = summary["arms"]["rrt"]["evaluations_to_target_ratio_vs_first"]
    if medians["random"] and medians["rrt"]:
        assert ratio == pytest.approx(medians["rrt"] / medians["random"])
    else:
        assert ratio is None


def test_ablation_report_pages(small):
    reader = PdfReader(small / "report.pdf")
    assert len(reader.pages) == 4
    assert "case_a" in reader.pages[0].extract_text() and "A12" in reader.pages[0].extract_text()
    assert "attainment" in reader.pages[3].extract_text()


def test_the_attainment_page_draws_the_stored_fronts_and_the_exact_front(small):
    """The attainment page's data against the run folders read here and the reference front made again."""
    surfaces, reference = attainment_data(ablation_data(small))
    np.testing.assert_allclose(reference, reference_front(load_scenario("case_a")).values, rtol=1e-9)
    for arm in ("random", "rrt"):
        fronts = []
        for k in range(3):
            data = json.loads((small / "runs" / arm / str(k) / "front.json").read_text())
            fronts.append(np.array([[s["objectives"]["length"], s["objectives"]["potential"]]
                                    for s in data["solutions"] if s["feasible"]]).reshape(-1, 2))
        surface = surfaces[arm]
        assert (len(surface) > 0) == (sum(len(f) > 0 for f in fronts) >= 2)  # at this tiny budget some runs fail

        def attained(x, y, fronts=fronts):  # runs with a point no worse than (x, y) in both objectives
            return sum(bool(((f[:, 0] <= x + 1e-12) & (f[:, 1] <= y + 1e-12)).any()) for f in fronts)

        for x, y in surface:
            assert attained(x, y) >= 2  # the median surface: at least 2 of the 3 runs attain each point
            assert attained(x, y - 1e-6) < 2  # and nothing below it is
        if len(surface):  # it starts at the second-shortest of the runs' shortest paths
            assert surface[0, 0] == pytest.approx(sorted(f[:, 0].min() for f in fronts if len(f))[1])
    assert any(len(s) for s in surfaces.values())


def test_a12_and_attainment_by_hand():
    assert vargha_delaney_a12([3, 4], [1, 2]) == 1.0 and vargha_delaney_a12([1], [1]) == 0.5
    runs = [np.array([[1.0, 5.0], [3.0, 1.0]]), np.array([[2.0, 4.0]]), np.array([[1.0, 6.0], [4.0, 0.5]])]
    surface = median_attainment(runs)  # what at least 2 of the 3 runs attain
    assert surface.tolist() == [[1.0, 6.0], [2.0, 5.0], [3.0, 4.0], [4.0, 1.0]]


class _Crash(Exception):
    pass


@pytest.mark.parametrize("jobs", [1, pytest.param(2, marks=pytest.mark.slow)])
def test_resume_keeps_finished_runs_and_computes_only_the_rest(tmp_path, jobs):
    opts = AblationOptions(arms=tuple(parse_arms("random")), runs=4, pop_size=12, generations=3, jobs=jobs)
    computed = []

    def crash_after_two(spec):
        computed.append(spec.k)
        if len(computed) == 2:
            raise _Crash()

    with pytest.raises(_Crash):
        run_ablation("case_a", tmp_path, opts, on_run_done=crash_after_two)
    db = sqlite3.connect(tmp_path / "runs.sqlite")
    finished = [k for (k,) in db.execute("SELECT k FROM runs WHERE status = 'done' ORDER BY k")]
    assert finished == sorted(computed)  # with two workers, whichever two finished first
    first_fronts = {k: (tmp_path / "runs" / "random" / str(k) / "front.json").read_bytes() for k in finished}
    again = []
    run_ablation("case_a", tmp_path, opts, on_run_done=lambda spec: again.append(spec.k)).close()
    assert sorted(again) == sorted(set(range(4)) - set(finished))  # nothing that had finished was recomputed
    assert db.execute("SELECT COUNT(*) FROM runs WHERE status = 'done'").fetchone() == (4,)
    for k in finished:
        assert (tmp_path / "runs" / "random" / str(k) / "front.json").read_bytes() == first_fronts[k]


def test_other_options_on_an_existing_folder_are_refused_unless_forced(tmp_path):
    opts = AblationOptions(arms=tuple(parse_arms("random")), runs=1, pop_size=12, generations=2, jobs=1)
    run_ablation("case_a", tmp_path, opts).close()
    changed = AblationOptions(arms=tuple(parse_arms("random")), runs=1, pop_size=12, generations=3, jobs=1)
    with pytest.raises(InputError, match="--force"):
        run_ablation("case_a", tmp_path, changed)
    store = run_ablation("case_a", tmp_path, AblationOptions(**{**changed.__dict__, "force": True}))
    assert [r["status"] for r in store.runs()] == ["done"]
    store.close()
    # the old run was discarded and computed again with the new options: 3 generations of progress, not 2
    db = sqlite3.connect(tmp_path / "runs.sqlite")
    assert db.execute("SELECT MAX(generation) FROM progress").fetchone() == (3,)
    assert json.loads(db.execute("SELECT options FROM experiment").fetchone()[0])["generations"] == 3
    front = json.loads((tmp_path / "runs" / "random" / "0" / "front.json").read_text())
    assert front["run"]["generations"] == 3


def test_bad_arms_are_input_errors(capsys):
    assert main(["ablation", "case_a", "--arms", "random,astar", "--runs", "1"]) == 2
    assert "astar" in capsys.readouterr().err
    with pytest.raises(InputError):
        parse_arms("rrt+polish")


@pytest.mark.slow
def test_dask_and_local_processes_give_the_same_fronts(tmp_path):
    arms = tuple(parse_arms("random,rrtconnect"))
    local = AblationOptions(arms=arms, runs=2, pop_size=12, generations=3, jobs=2)
    dask = AblationOptions(arms=arms, runs=2, pop_size=12, generations=3, jobs=2, executor="dask")
    run_ablation("case_c", tmp_path / "local", local).close()
    run_ablation("case_c", tmp_path / "dask", dask).close()
    for arm in ("random", "rrtconnect"):
        for k in range(2):
            a = json.loads((tmp_path / "local" / "runs" / arm / str(k) / "front.json").read_text())
            b = json.loads((tmp_path / "dask" / "runs" / arm / str(k) / "front.json").read_text())
            assert [s["objectives"] for s in a["solutions"]] == [s["objectives"] for s in b["solutions"]]


def test_ratio_text():
    from hybridplan.report.ablation_report import ratio_text

    assert ratio_text({"evaluations_to_target_ratio_vs_first": 0.5}) == "0.50"
    assert ratio_text({"evaluations_to_target_ratio_vs_first": None,
                       "evaluations_to_target_ratio_vs_first_below": 0.444}) == "< 0.44"
    assert ratio_text({}) == "-"


def test_unreachable_scheduler_and_corrupt_summary_are_input_errors(tmp_path, capsys):
    assert main(["ablation", "case_a", "--arms", "random", "--runs", "1", "--generations", "2", "--pop-size", "8",
                 "--executor", "dask", "--scheduler", "tcp://127.0.0.1:1", "--out", str(tmp_path / "a"),
                 "--quiet"]) == 2
    assert "--scheduler tcp://127.0.0.1:1" in capsys.readouterr().err
    (tmp_path / "b").mkdir()
    (tmp_path / "b" / "summary.json").write_text("{not json")
    assert main(["report", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err.strip()
    assert "summary.json" in err and len(err.splitlines()) == 1


def test_a_run_that_fails_is_stored_as_failed_the_rest_kept_and_a_rerun_completes_it(tmp_path, capsys):
    # The workers load the scenario file themselves: break it after the first run, and the runs after it
    # fail in earnest; restore it, and the same command computes only those.
    good = (builtin_folder("scenarios") / "case_a.toml").read_text().replace(
        'file = "case_a.map"', f'file = "{builtin_folder("scenarios") / "case_a.map"}"')
    scenario = tmp_path / "s.toml"
    scenario.write_text(good)
    out = tmp_path / "abl"
    opts = AblationOptions(arms=tuple(parse_arms("random")), runs=3, pop_size=12, generations=3, jobs=1)

    def break_the_scenario(spec):
        scenario.write_text("not = [valid toml")

    run_ablation(str(scenario), out, opts, on_run_done=break_the_scenario).close()
    status = dict(sqlite3.connect(out / "runs.sqlite").execute("SELECT k, status FROM runs").fetchall())
    assert status == {0: "done", 1: "failed", 2: "failed"}
    assert (out / "runs/random/0/front.json").exists() and not (out / "runs/random/1").exists()
    assert capsys.readouterr().err.count("failed (InputError") == 2
    first = (out / "runs/random/0/front.json").read_text()
    scenario.write_text(good)
    computed = []
    run_ablation(str(scenario), out, opts, on_run_done=computed.append).close()
    assert sorted(spec.k for spec in computed) == [1, 2]  # the done run is kept, not recomputed
    assert (out / "runs/random/0/front.json").read_text() == first
    status = dict(sqlite3.connect(out / "runs.sqlite").execute("SELECT k, status FROM runs").fetchall())
    assert status == {0: "done", 1: "done", 2: "done"}


def test_the_command_says_which_runs_failed_and_exits_1(tmp_path, capsys, monkeypatch):
    scenario = tmp_path / "s.toml"
    scenario.write_text((builtin_folder("scenarios") / "case_a.toml").read_text().replace(
        'file = "case_a.map"', 'file = "gone.map"'))
    (tmp_path / "gone.map").write_text((builtin_folder("scenarios") / "case_a.map").read_text())
    out = tmp_path / "abl"
    # The parent loads the scenario; then the map file disappears before each run loads it (the real run
    # then fails in its own load_scenario).
    import hybridplan.study.ablation as ablation

    real = ablation.execute_run

    def remove_then_run(spec):
        (tmp_path / "gone.map").unlink(missing_ok=True)
        return real(spec)

    monkeypatch.setattr(ablation, "execute_run", remove_then_run)
    code = main(["ablation", str(scenario), "--arms", "random", "--runs", "2", "--pop-size", "12",
                 "--generations", "3", "--jobs", "1", "--out", str(out), "--quiet", "--no-report"])
    assert code == 1
    err = capsys.readouterr().err
    assert "random #0" in err and "random #1" in err and "computes the failed ones again" in err
    assert json.loads((out / "summary.json").read_text())["arms"]["random"]["runs"] == 0
