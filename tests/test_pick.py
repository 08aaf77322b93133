"""`hybridplan pick`: one solution of a real run's front by a decision rule, checked against rules computed
here from front.json alone (pseudo-weights by hand and by pymoo's class), and its export."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hybridplan.cli import main


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A front on a map with a resolution (0.25 m a cell), so that the pick can be exported in metres."""
    folder = tmp_path_factory.mktemp("pick")
    scenario = folder / "hall.toml"
    scenario.write_text('[map]\nwidth = 12\nheight = 8\nresolution = 0.25\n[task]\nstart = [0.5, 4.0]\n'
                        'goal = [11.5, 4.0]\n[[obstacles]]\ntype = "rectangle"\nmin = [4.0, 2.5]\nmax = [7.0, 5.5]\n'
                        '[[obstacles]]\ntype = "circle"\ncenter = [9.0, 6.0]\nradius = 0.6\n'
                        '[nsga2]\npop_size = 40\ngenerations = 60\n')
    out = folder / "out"
    assert main(["pipeline", str(scenario), "--out", str(out), "--quiet", "--no-report"]) == 0
    data = json.loads((out / "front.json").read_text())
    assert sum(s["feasible"] for s in data["solutions"]) >= 5
    return out, data


def _picked(capsys, argv) -> int:
    assert main(argv) == 0
    line = capsys.readouterr().out.splitlines()[0]
    assert line.startswith("solution ")
    return int(line.split()[1].rstrip(":"))


def _values(data) -> np.ndarray:
    return np.array([[s["objectives"]["length"], s["objectives"]["potential"]] for s in data["solutions"]])


def test_weights_pick_the_pseudo_weights_choice(run, capsys):
    out, data = run
    f = _values(data)
    for weights in ((0.5, 0.5), (0.9, 0.1), (0.2, 0.8)):
        picked = _picked(capsys, ["pick", str(out), "--weights", ",".join(map(str, weights))])
        # by hand: each solution's normalised distance from the worst value, as weights summing to one
        pseudo = (f.max(axis=0) - f) / (f.max(axis=0) - f.min(axis=0))
        pseudo = pseudo / pseudo.sum(axis=1, keepdims=True)
        assert picked == int(np.argmin(np.abs(pseudo - np.array(weights)).sum(axis=1)))
        from pymoo.mcdm.pseudo_weights import PseudoWeights

        assert picked == int(PseudoWeights(np.array(weights)).do(f))


def test_shortest_safest_and_knee(run, capsys):
    out, data = run
    f = _values(data)
    assert _picked(capsys, ["pick", str(out), "--shortest"]) == int(np.argmin(f[:, 0]))
    assert _picked(capsys, ["pick", str(out), "--safest"]) == int(np.argmin(f[:, 1]))
    knee = _picked(capsys, ["pick", str(out), "--knee"])
    # the knee: farthest from the line through the two extremes, both objectives scaled to [0, 1]
    g = (f - f.min(axis=0)) / (f.max(axis=0) - f.min(axis=0))
    a, b = g[np.argmin(f[:, 0])], g[np.argmin(f[:, 1])]
    d = b - a
    assert knee == int(np.argmax(np.abs(d[0] * (g[:, 1] - a[1]) - d[1] * (g[:, 0] - a[0]))))


def test_a_bound_narrows_the_choice_and_an_impossible_one_is_refused(run, capsys):
    out, data = run
    f = _values(data)
    cap = float(np.median(f[:, 0]))
    picked = _picked(capsys, ["pick", str(out), "--safest", "--max", f"length={cap}"])
    inside = np.flatnonzero(f[:, 0] <= cap)
    assert picked == int(inside[np.argmin(f[inside, 1])])
    assert main(["pick", str(out), "--shortest", "--max", f"length={f[:, 0].min() / 2}"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no feasible solution meets --max length=" in err[0]
    for argv in (["--weights", "1"], ["--shortest", "--max", "speed=3"], ["--shortest", "--min", "length"]):
        assert main(["pick", str(out), *argv]) == 2
        assert len(capsys.readouterr().err.strip().splitlines()) == 1


def test_the_exported_pick_is_exports_own_file_for_that_solution(run, capsys):
    out, _ = run
    picked = _picked(capsys, ["pick", str(out), "--weights", "0.5,0.5", "--export", "nav_path"])
    assert main(["export", str(out), "--format", "nav_path"]) == 0
    capsys.readouterr()
    assert (out / "pick.yaml").read_text() == (out / "nav_path" / f"{picked}.yaml").read_text()
    assert _picked(capsys, ["pick", str(out), "--weights", "0.5,0.5", "--export", "csv"]) == picked
    assert main(["export", str(out), "--format", "csv"]) == 0
    rows = [r for r in (out / "paths_map.csv").read_text().splitlines()[1:] if r.split(",")[0] == str(picked)]
    assert (out / "pick.csv").read_text().splitlines()[1:] == rows


def test_pick_reads_the_front_without_loading_the_planner(run, capsys):
    """`hybridplan pick` reads front.json and picks: it loads none of numba, scipy, pymoo, OMPL or matplotlib
    (they took 2 of its 3 seconds), and prints what the same pick in this process prints."""
    import subprocess
    import sys

    out, _ = run
    assert main(["pick", str(out), "--knee"]) == 0
    here = capsys.readouterr().out.splitlines()[0]
    code = ("import sys\nfrom hybridplan.cli import main\nstatus = main(['pick', sys.argv[1], '--knee'])\n"
            "print(sorted(m for m in ('numba', 'scipy', 'matplotlib', 'ompl', 'pymoo') if m in sys.modules))\n"
            "sys.exit(status)")
    proc = subprocess.run([sys.executable, "-c", code, str(out)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert lines[0] == here and lines[-1] == "[]"
