"""front.html and ablation.html opened in a real browser (Debian's Chromium, driven by Playwright), on real
runs: case_e (the Quick start's command), the TurtleBot3 ROS map in its map frame, and a three-objective
scenario. What the page draws is checked against front.json and against `hybridplan export`'s files,
read here independently of the page's own data."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from helpers import turtlebot3_scenario

from hybridplan.cli import main
from hybridplan.io.builtins import builtin_folder

CHROMIUM = os.environ.get("HYBRIDPLAN_CHROMIUM", "/usr/bin/chromium")
SCREENSHOTS = os.environ.get("HYBRIDPLAN_SCREENSHOTS")  # a folder: the tests save what they saw there (README)


@pytest.fixture(scope="module")
def browser():
    if not Path(CHROMIUM).exists() or shutil.which(CHROMIUM) is None:
        pytest.skip(f"browser tests need Chromium at {CHROMIUM} (apt-get install chromium; or set HYBRIDPLAN_CHROMIUM)")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        chromium = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        yield chromium
        chromium.close()


def _three_objective_scenario(folder: Path) -> Path:
    scenario = folder / "three.toml"
    scenario.write_text(f"""name = "case_c_three"
[map]
file = {json.dumps(str(builtin_folder("scenarios") / "case_c.map"))}
[task]
start = [0.5, 0.5]
goal = [31.5, 31.5]
[objectives]
safety = ["potential", "visibility"]
[nsga2]
pop_size = 32
generations = 20
""")
    return scenario


@pytest.fixture(scope="module", params=["case_e", "turtlebot3", "three"])
def run(request, tmp_path_factory, test_data):
    """A real pipeline folder (with front.html), its front.json, and the export of every solution."""
    folder = tmp_path_factory.mktemp(request.param)
    out = folder / "out"
    if request.param == "case_e":
        argv = ["pipeline", "case_e", "--seed-with", "rrt"]
    elif request.param == "turtlebot3":
        argv = ["pipeline", str(turtlebot3_scenario(folder, test_data))]
    else:
        argv = ["pipeline", str(_three_objective_scenario(folder))]
    assert main(argv + ["--out", str(out), "--quiet", "--no-report"]) == 0
    assert main(["export", str(out), "--format", "nav_path"]) == 0
    assert main(["export", str(out), "--format", "csv"]) == 0
    data = json.loads((out / "front.json").read_text())
    assert len(data["solutions"]) >= 5
    return request.param, out, data


def _open(browser, page_file: Path):
    """The page, opened from disk, with every console error, page error and request it made."""
    page = browser.new_page(viewport={"width": 1500, "height": 900}, accept_downloads=True)
    seen = {"errors": [], "requests": []}
    page.on("console", lambda m: seen["errors"].append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: seen["errors"].append(str(e)))
    page.on("request", lambda r: seen["requests"].append(r.url))
    page.goto(page_file.as_uri())
    page.wait_for_function("window.hybridplan && window.hybridplan.ready")
    return page, seen


def _trace(page, div: str, name: str) -> dict:
    return page.evaluate("([div, name]) => { const t = document.getElementById(div).data.find(t => t.name === name);"
                         " return {x: t.x, y: t.y, customdata: t.customdata}; }", [div, name])


def _on_map(page, data) -> dict[int, list[str]]:
    """Per solution the map draws, the class traces it is drawn in (each vertex carries its solution)."""
    drawn: dict[int, list[str]] = {}
    for cls in sorted({s["homotopy"] or "?" for s in data["solutions"]}):
        for k in {c for c in _trace(page, "map", f"class {cls}")["customdata"] if c is not None}:
            drawn.setdefault(k, []).append(cls)
    return drawn


def _highlighted(page, name: str) -> np.ndarray | None:
    """The vertices of the map's highlighted path `name` (hovered, selected): a layout shape "M x,y L x,y ..."."""
    path = page.evaluate("name => { const s = (document.getElementById('map').layout.shapes || [])"
                         ".find(s => s.name === name); return s ? s.path : null; }", name)
    if path is None:
        return None
    return np.array([[float(v) for v in p.split(",")] for p in path[1:].split("L")])


def _pixel(page, div: str, x: float, y: float) -> tuple[float, float]:
    """Where data point (x, y) of a plot is on the screen."""
    return tuple(page.evaluate(
        "([div, x, y]) => { const gd = document.getElementById(div), r = gd.getBoundingClientRect();"
        " const xa = gd._fullLayout.xaxis, ya = gd._fullLayout.yaxis;"
        " return [r.left + xa._offset + xa.l2p(x), r.top + ya._offset + ya.l2p(y)]; }", [div, x, y]))


def _values(data) -> np.ndarray:
    return np.array([[s["objectives"][n] for n in data["objectives"]] for s in data["solutions"]])


def _drawn_path(data, k: int) -> tuple[np.ndarray, float]:
    """Solution k's written path as the page must draw it (map-frame metres where the map has them), and
    the rounding allowed: front.json's own (1e-4 cell in "path"; metres converted from it, to 1e-6 m)."""
    sol = data["solutions"][k]
    if "map_frame" in data["scenario"]:
        return np.array(sol["path_map"]), 0.5e-4 * data["scenario"]["map_frame"]["resolution"] + 1e-6
    return np.array(sol["path"]), 1e-9


def _isolated(pixels: np.ndarray, count: int, gap: float = 6.0) -> list[int]:
    """Up to `count` points, spread along the front, with no other point within `gap` pixels: a click
    there can only mean that point."""
    d = np.linalg.norm(pixels[:, None] - pixels[None], axis=2)
    np.fill_diagonal(d, np.inf)
    alone = np.flatnonzero(d.min(axis=1) > gap)
    return [int(k) for k in alone[np.linspace(0, len(alone) - 1, min(count, len(alone))).astype(int)]]


def test_the_page_loads_offline_with_no_errors_and_one_point_per_solution(browser, run):
    name, out, data = run
    page, seen = _open(browser, out / "front.html")
    try:
        assert seen["errors"] == []
        assert [u for u in seen["requests"] if not u.startswith(("file:", "data:", "blob:"))] == []
        assert seen["requests"] == [(out / "front.html").as_uri()]  # the page itself and nothing else
        points = _trace(page, "front", "solutions")
        values = _values(data)
        assert points["customdata"] == list(range(len(values)))
        assert np.array_equal(points["x"], values[:, 0]) and np.array_equal(points["y"], values[:, 1])
        # every path is on the map once, in its class's trace
        assert _on_map(page, data) == {k: [s["homotopy"] or "?"] for k, s in enumerate(data["solutions"])}
        if data["scenario"].get("map_frame"):
            assert "m, map frame" in page.inner_text("#map")
        if SCREENSHOTS:
            page.evaluate(f"window.hybridplan.select({len(values) // 3})")
            page.screenshot(path=str(Path(SCREENSHOTS) / f"front_html_{name}.png"))
    finally:
        page.close()


def test_clicking_a_point_highlights_its_written_path_and_hovering_a_path_its_point(browser, run):
    name, out, data = run
    page, _ = _open(browser, out / "front.html")
    try:
        values = _values(data)
        pixels = np.array([_pixel(page, "front", x, y) for x, y in values[:, :2]])
        chosen = _isolated(pixels, 4)
        assert len(chosen) >= 2
        for k in chosen:
            page.wait_for_timeout(400)  # two clicks within plotly's 300 ms are a double-click (zoom reset)
            page.mouse.click(*_pixel(page, "front", *values[k, :2]))
            page.wait_for_function(f"window.hybridplan.state.selected === {k}", timeout=5000)
            expected, rounding = _drawn_path(data, k)
            drawn = _highlighted(page, "selected")
            assert drawn.shape == expected.shape and np.abs(drawn - expected).max() <= rounding
            panel = dict(line.split("\t") for line in page.inner_text("#details").splitlines())
            assert panel["solution"].split()[0] == str(k)
            assert [float(panel[n]) for n in data["objectives"]] == pytest.approx(values[k], abs=5e-5)
            assert panel["source"] == data["solutions"][k]["source"]
            ring = _trace(page, "front", "selected")
            assert (ring["x"][0], ring["y"][0]) == (values[k, 0], values[k, 1])
        # The reverse: hovering the map at a vertex of a path marks, on the front, a solution whose path
        # passes under the mouse.
        page.mouse.move(5, 5)
        k = chosen[0]
        path, _ = _drawn_path(data, k)
        vertex = path[len(path) // 2]
        page.mouse.move(*_pixel(page, "map", *vertex))
        page.wait_for_function("window.hybridplan.state.hovered !== null", timeout=5000)
        hovered = page.evaluate("window.hybridplan.state.hovered")
        other, _ = _drawn_path(data, hovered)
        near = np.array([_pixel(page, "map", *p) for p in other[:: max(1, len(other) // 400)]])
        assert np.linalg.norm(near - _pixel(page, "map", *vertex), axis=1).min() < 12
        ring = _trace(page, "front", "hovered")
        assert (ring["x"][0], ring["y"][0]) == (values[hovered, 0], values[hovered, 1])
        if hovered != page.evaluate("window.hybridplan.state.selected"):  # the selected one is drawn over it
            assert np.abs(_highlighted(page, "hovered") - other).max() <= _drawn_path(data, hovered)[1]
    finally:
        page.close()


def test_a_filter_hides_exactly_the_solutions_outside_its_range(browser, run):
    _, out, data = run
    page, _ = _open(browser, out / "front.html")
    try:
        values = _values(data)
        lo, hi = values[:, 0].min(), values[:, 0].max()
        page.fill("#min-0", "400")
        page.fill("#max-1", "700")
        ranges = page.evaluate("window.hybridplan.state.ranges")
        assert ranges[0][0] == pytest.approx(lo + (hi - lo) * 0.4, rel=1e-12)
        keep = [k for k, v in enumerate(values)
                if ranges[0][0] <= v[0] <= ranges[0][1] and ranges[1][0] <= v[1] <= ranges[1][1]]
        assert 0 < len(keep) < len(values)
        assert _trace(page, "front", "solutions")["customdata"] == keep
        assert set(_on_map(page, data)) == set(keep)
        # A class toggled off leaves the front and the map; the ranges still hold.
        classes = sorted({data["solutions"][k]["homotopy"] for k in keep})
        page.uncheck(f".class-toggle[value='{classes[0]}']")
        keep = [k for k in keep if data["solutions"][k]["homotopy"] != classes[0]]
        assert _trace(page, "front", "solutions")["customdata"] == keep
        assert [c for c in _trace(page, "map", f"class {classes[0]}")["customdata"] if c is not None] == []
    finally:
        page.close()


def test_the_downloaded_path_is_hybridplan_exports_file(browser, run, tmp_path):
    _, out, data = run
    page, _ = _open(browser, out / "front.html")
    try:
        for k in (0, len(data["solutions"]) - 1):
            page.evaluate(f"window.hybridplan.select({k})")
            with page.expect_download() as download:
                page.click("#download-yaml")
            saved = tmp_path / f"{k}.yaml"
            download.value.save_as(saved)
            assert saved.read_text() == (out / "nav_path" / f"{k}.yaml").read_text()
            with page.expect_download() as download:
                page.click("#download-csv")
            download.value.save_as(tmp_path / f"{k}.csv")
            rows = (out / "paths_map.csv").read_text().splitlines()
            assert (tmp_path / f"{k}.csv").read_text().splitlines() == [rows[0]] + [
                r for r in rows[1:] if r.split(",")[0] == str(k)]
    finally:
        page.close()


@pytest.fixture(scope="module")
def ablation(tmp_path_factory):
    out = tmp_path_factory.mktemp("abl") / "abl"
    assert main(["ablation", "case_a", "--arms", "random,rrt", "--runs", "2", "--pop-size", "16", "--generations",
                 "5", "--out", str(out), "--quiet", "--no-report", "--jobs", "1"]) == 0
    return out


def test_the_ablation_page_shows_each_runs_front_with_its_seed_and_hypervolume(browser, ablation):
    summary = json.loads((ablation / "summary.json").read_text())
    page, seen = _open(browser, ablation / "ablation.html")
    try:
        assert seen["errors"] == [] and seen["requests"] == [(ablation / "ablation.html").as_uri()]
        for arm in summary["arms"]:
            for k, hv in enumerate(summary["arms"][arm]["final_hypervolumes"]):
                front = json.loads((ablation / "runs" / arm / str(k) / "front.json").read_text())
                trace = _trace(page, "attainment", f"{arm} run {k}")
                feasible = [s for s in front["solutions"] if s["feasible"]]
                assert len(trace["x"]) == len(feasible)
                assert all(c[2] == front["run"]["seed"] and c[3] == pytest.approx(hv, rel=1e-12)
                           for c in trace["customdata"])
            assert _trace(page, "attainment", f"{arm} (median attainment)")
    finally:
        page.close()


@pytest.mark.parametrize("run", ["case_e"], indirect=True)
def test_pick_on_case_e_writes_the_yaml_of_pymoos_pseudo_weights_choice(run, capsys):
    """The issue's own check: `pick reports/case_e --weights 0.5,0.5 --export nav_path` on the Quick start's
    front writes one YAML, of the solution pymoo's PseudoWeights picks (computed here by pymoo itself)."""
    _, out, data = run
    from pymoo.mcdm.pseudo_weights import PseudoWeights

    assert main(["pick", str(out), "--weights", "0.5,0.5", "--export", "nav_path"]) == 0
    printed = capsys.readouterr().out.splitlines()
    k = int(PseudoWeights(np.array([0.5, 0.5])).do(_values(data)))
    assert printed[0].startswith(f"solution {k}:")
    assert (out / "pick.yaml").read_text() == (out / "nav_path" / f"{k}.yaml").read_text()
