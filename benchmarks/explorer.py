"""front.html at scale: the page of a 4096 x 4096 map with 200 paths of 2,000 points, written and used in
Chromium (Debian's, through Playwright, as the browser tests).

    python benchmarks/explorer.py [--sides 512 4096] [--paths 200] [--points 2000] [--repeats 5]

The fronts are made up (no search: a 4096 x 4096 run alone takes minutes, and the page does not care how
a front was found): benchmarks/scale.py's scattered-obstacle ROS maps (0.05 m a cell), 200 B-splines of 40
control points from corner to corner, bent at random, each written as 2,000 points, with made-up
objectives along a convex front and four homotopy labels. Reported per size: seconds to write front.html
(`write_front_html`, from front.json), its size, then in Chromium the seconds from opening the file to
the page being ready, from a click on a front point to its path drawn, and from a slider's move to both
plots redrawn (medians over repeats), and the page's JavaScript heap.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
import scale  # noqa: E402  (the scattered-obstacle ROS maps)

CHROMIUM = "/usr/bin/chromium"


def synthetic_front(side: int, paths: int, points: int, folder: Path, seed: int = 1) -> Path:
    from hybridplan.front import Front, Solution, scenario_summary, write_front
    from hybridplan.io.scenario_file import load_scenario

    scale.write_ros_map(scale.scattered_occupancy(side, seed), folder)
    (folder / "explorer.toml").write_text(f"""name = "explorer_{side}"
[map]
file = "map.yaml"
[task]
start = [2.5, 2.5]
goal = [{side - 2.5}, {side - 2.5}]
[objectives]
reference_point = [{3 * side}, 100.0]
[representation]
control_points = 40
""")
    scen = load_scenario(folder / "explorer.toml")
    rep = scen.representation()
    rng = np.random.default_rng(seed)
    start, goal = np.array(scen.start), np.array(scen.goal)
    t = np.linspace(0, 1, 42)[:, None]
    normal = np.array([-1.0, 1.0]) / np.sqrt(2)
    solutions = []
    for _ in range(paths):
        bend = np.sin(np.pi * t) * rng.normal(0, 0.15 * side) + rng.normal(0, 0.01 * side, size=(42, 1))
        bend[0] = bend[-1] = 0.0
        ctrl = np.clip(start + t * (goal - start) + bend * normal, 1.0, side - 1.0)
        path = rep.evaluate(ctrl, np.linspace(0, 1, points))
        length = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
        solutions.append((length, ctrl, path))
    solutions.sort(key=lambda s: s[0])
    front = Front(scenario=scenario_summary(scen), objectives={"length": "min", "potential": "min"},
                  solutions=tuple(Solution(objectives=(length, 50.0 * (1 - k / paths) ** 2), feasible=True,
                                           crossings=0, overshoot=0.0, source="nsga2", control_points=ctrl,
                                           path=path, homotopy=f"H{1 + k % 4}", clearance=0.5)
                                  for k, (length, ctrl, path) in enumerate(solutions)),
                  run={"homotopy_classes_on_front": ["H1", "H2", "H3", "H4"]},
                  reference_point=(3.0 * side, 100.0))
    write_front(front, folder)
    return folder


def measure(side: int, paths: int, points: int, repeats: int) -> dict:
    from playwright.sync_api import sync_playwright

    from hybridplan.front import read_front
    from hybridplan.report.explorer import write_front_html

    with tempfile.TemporaryDirectory() as tmp:
        folder = synthetic_front(side, paths, points, Path(tmp))
        t0 = time.perf_counter()
        page_file = write_front_html(read_front(folder / "front.json"), folder)
        write_seconds = time.perf_counter() - t0
        size_mb = page_file.stat().st_size / 1e6
        exports = json.loads(page_file.read_text().split('id="page-data">')[1].split("</script>")[0])["exports"]
        loads, clicks, filters, heap = [], [], [], []
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
            for _ in range(repeats):
                page = browser.new_page(viewport={"width": 1500, "height": 900})
                t0 = time.perf_counter()
                page.goto(page_file.as_uri())
                page.wait_for_function("window.hybridplan && window.hybridplan.ready", timeout=120_000)
                loads.append(time.perf_counter() - t0)
                k = paths // 2
                xy = page.evaluate(
                    "k => { const gd = document.getElementById('front'), r = gd.getBoundingClientRect();"
                    " const s = window.hybridplan.data.solutions[k].objectives;"
                    " return [r.left + gd._fullLayout.xaxis._offset + gd._fullLayout.xaxis.l2p(s[0]),"
                    " r.top + gd._fullLayout.yaxis._offset + gd._fullLayout.yaxis.l2p(s[1])]; }", k)
                t0 = time.perf_counter()
                page.mouse.click(*xy)
                page.wait_for_function("window.hybridplan.state.selected !== null", timeout=60_000)
                clicks.append(time.perf_counter() - t0)
                t0 = time.perf_counter()
                page.fill("#min-0", "300")  # returns once the input handler (both plots redrawn) is done
                page.evaluate("window.hybridplan.visibleSolutions().length")
                filters.append(time.perf_counter() - t0)
                heap.append(page.evaluate("performance.memory ? performance.memory.usedJSHeapSize : null"))
                page.close()
            browser.close()
    return {"side": side, "paths": paths, "points": points, "write_seconds": round(write_seconds, 2),
            "page_mb": round(size_mb, 1), "downloads_embedded": exports is not None,
            "median_load_seconds": round(statistics.median(loads), 2),
            "median_click_seconds": round(statistics.median(clicks), 3),
            "median_filter_seconds": round(statistics.median(filters), 3),
            "heap_mb": round(statistics.median(h for h in heap if h) / 1e6, 1) if any(heap) else None}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sides", type=int, nargs="+", default=[512, 4096])
    ap.add_argument("--paths", type=int, default=200)
    ap.add_argument("--points", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "explorer.json"))
    args = ap.parse_args()
    rows = [measure(side, args.paths, args.points, args.repeats) for side in args.sides]
    print("| side | paths x points | write s | page MB | downloads in page | load s | click s | filter s | "
          "JS heap MB |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['side']} | {r['paths']} x {r['points']} | {r['write_seconds']} | {r['page_mb']} | "
              f"{'yes' if r['downloads_embedded'] else 'no'} | {r['median_load_seconds']} | "
              f"{r['median_click_seconds']} | {r['median_filter_seconds']} | {r['heap_mb']} |")
    Path(args.out).write_text(json.dumps(rows, indent=1) + "\n")


if __name__ == "__main__":
    main()
