"""How short is the shortest path on a front, against the true shortest path of the same disc?

    python benchmarks/disc_shortest.py [--seeds 1 2 3] [--jobs 2] [--out benchmarks/results/disc_shortest.json]

The disc of radius R must keep R from every obstacle cell (a closed unit square) and from the map's edge
(CONTRACT section 1), so its centre moves in the free space F: the map shrunk by R, minus every obstacle
square grown by R (a rounded square). The shortest path in F is bracketed from both sides, on a
visibility graph whose nodes sit on the rounded corners, q + 1 per convex corner of the obstacle cells
(at angles of theta = pi / (2q) across the corner's outward quarter), plus start and goal:

- lower bound L: nodes on the arcs (radius R) and every edge kept whose exact distance to the obstacle
  squares is at least R cos(theta / 2). Each grown square contains the polygon inscribed in it with those
  nodes as vertices, which contains the square grown by R cos(theta / 2); so the graph holds every edge of
  the shortest path around the inscribed polygons (a polygonal domain that contains F: its shortest path
  bends only at such vertices and is no longer than F's), and some more edges, which only shorten. L <= S.
- upper bound U: nodes just outside the arcs (radius R / cos(theta / 2), so the polygon through them
  circumscribes the arc) and only edges whose exact distance is more than R: a path the disc can follow.
  S <= U.
Both graphs drop edges that cannot be on a taut path (at a node, the line must not enter the corner's
polygon), and only obstacle cells with a free 4-neighbour are measured (the nearest obstacle point to
free space lies on one). Distances are GEOS's (shapely), exact for segments against squares.

Tasks: the TurtleBot3 pillar task of benchmarks/footprint.py (nav2's inflation model, 0.55 m) at a
Burger's 0.105 m and a Waffle's 0.22 m, the default pipeline, seeds as given. Reported: the shortest
feasible length on each front over L (and over U), medians over seeds.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import shapely
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

sys.path.insert(0, str(Path(__file__).parent))
import footprint  # noqa: E402  (the TurtleBot3 task)

from hybridplan._version import __version__  # noqa: E402

TASKS = (("turtlebot3", 0.105), ("turtlebot3", 0.22))
ARC_STEPS = 8  # q: nodes every pi/16 across a corner's quarter


def convex_corners(occ: np.ndarray) -> list[tuple[float, float, float]]:
    """(x, y, a) per convex corner of an obstacle cell: the corner point, and the angle a of its outward
    quarter [a, a + pi/2] (a corner shared by two diagonal obstacle cells is convex for both)."""
    h, w = occ.shape
    padded = np.zeros((h + 2, w + 2), dtype=bool)
    padded[1:-1, 1:-1] = occ
    out = []
    # corner (x, y) has cells (x-1, y-1) lower-left, (x, y-1) lower-right, (x-1, y) upper-left, (x, y) upper-right
    for y in range(h + 1):
        for x in range(w + 1):
            ll, lr, ul, ur = padded[y, x], padded[y, x + 1], padded[y + 1, x], padded[y + 1, x + 1]
            for cell, others, a in ((ll, (lr, ul), 0.0), (lr, (ll, ur), 0.5 * math.pi),
                                    (ur, (lr, ul), math.pi), (ul, (ll, ur), 1.5 * math.pi)):
                # the cell's corner is convex when neither of its edge neighbours at this corner is an obstacle
                if cell and not others[0] and not others[1]:
                    out.append((float(x), float(y), a))
    return out


def _nodes(corners, radius: float, q: int):
    """Node positions (N, 2), and per node its two polygon neighbours (N, 2, 2), for arcs of `radius`."""
    theta = 0.5 * math.pi / q
    points, before, after = [], [], []
    for x, y, a in corners:
        c = np.array([x, y])
        angles = a + theta * np.arange(q + 1)
        arc = c + radius * np.column_stack([np.cos(angles), np.sin(angles)])
        for k in range(q + 1):
            points.append(arc[k])
            # the polygon's neighbours: the next arc nodes, and beyond the quarter's ends, along the cell's edge
            before.append(arc[k - 1] if k > 0 else arc[0] - radius * np.array([-math.sin(a), math.cos(a)]))
            end = a + 0.5 * math.pi
            after.append(arc[k + 1] if k < q else arc[q] + radius * np.array([-math.sin(end), math.cos(end)]))
    return np.array(points), np.stack([np.array(before), np.array(after)], axis=1)


def _shortest(occ, start, goal, radius: float, q: int, upper: bool) -> tuple[float, np.ndarray]:
    h, w = occ.shape
    theta = 0.5 * math.pi / q
    node_radius = radius / math.cos(theta / 2) * (1 + 1e-9) if upper else radius
    keep = radius if upper else radius * math.cos(theta / 2) * (1 - 1e-9)
    free4 = np.zeros_like(occ)
    free4[:, 1:] |= ~occ[:, :-1]
    free4[:, :-1] |= ~occ[:, 1:]
    free4[1:, :] |= ~occ[:-1, :]
    free4[:-1, :] |= ~occ[1:, :]
    jj, ii = np.nonzero(occ & free4)
    tree = shapely.STRtree(shapely.box(ii, jj, ii + 1.0, jj + 1.0))

    corners = convex_corners(occ)
    nodes, neighbours = _nodes(corners, node_radius, q)
    inside = ((nodes[:, 0] >= keep) & (nodes[:, 0] <= w - keep) & (nodes[:, 1] >= keep) & (nodes[:, 1] <= h - keep))
    nodes, neighbours = nodes[inside], neighbours[inside]
    ok = ~np.isin(np.arange(len(nodes)), tree.query(shapely.points(nodes), predicate="dwithin", distance=keep)[0])
    nodes, neighbours = nodes[ok], neighbours[ok]
    ends = np.array([start, goal], dtype=float)
    points = np.vstack([ends, nodes])
    n = len(points)

    # Candidate edges: every pair, kept where each node end is taut (both its polygon neighbours on one side).
    i_idx, j_idx = np.triu_indices(n, k=1)

    def taut(at: np.ndarray, other: np.ndarray) -> np.ndarray:
        result = np.ones(len(at), dtype=bool)
        corner = at >= 2
        a = at[corner] - 2
        d = points[other[corner]] - nodes[a]
        s1 = d[:, 0] * (neighbours[a, 0, 1] - nodes[a, 1]) - d[:, 1] * (neighbours[a, 0, 0] - nodes[a, 0])
        s2 = d[:, 0] * (neighbours[a, 1, 1] - nodes[a, 1]) - d[:, 1] * (neighbours[a, 1, 0] - nodes[a, 0])
        result[corner] = s1 * s2 >= -1e-12
        return result

    candidate = taut(i_idx, j_idx) & taut(j_idx, i_idx)
    i_idx, j_idx = i_idx[candidate], j_idx[candidate]
    lines = shapely.linestrings(np.stack([points[i_idx], points[j_idx]], axis=1))
    blocked = np.zeros(len(lines), dtype=bool)
    blocked[np.unique(tree.query(lines, predicate="dwithin", distance=keep)[0])] = True
    i_idx, j_idx = i_idx[~blocked], j_idx[~blocked]
    lengths = np.linalg.norm(points[i_idx] - points[j_idx], axis=1)
    graph = coo_matrix((lengths, (i_idx, j_idx)), shape=(n, n)).tocsr()
    dist, pred = dijkstra(graph, directed=False, indices=0, return_predecessors=True)
    if not np.isfinite(dist[1]):
        return math.inf, np.zeros((0, 2))
    route, k = [1], 1
    while k != 0:
        k = pred[k]
        route.append(k)
    return float(dist[1]), points[route[::-1]]


def disc_shortest(occ: np.ndarray, start, goal, radius: float, q: int = ARC_STEPS) -> dict:
    """L <= (the shortest path of a disc of `radius` from start to goal, in cells) <= U, and U's path."""
    lower, _ = _shortest(occ, start, goal, radius, q, upper=False)
    upper, path = _shortest(occ, start, goal, radius, q, upper=True)
    return {"lower": lower, "upper": upper, "upper_path": path.tolist()}


def one_run(job: tuple[str, float, int]) -> dict:
    from hybridplan.pipeline import pipeline_options, run_pipeline

    task, radius, seed = job
    scen = footprint.scenario(task, radius)
    t0 = time.perf_counter()
    front = run_pipeline(scen, pipeline_options(seed=seed))
    feasible = [s for s in front.solutions if s.feasible]
    return {"task": task, "radius": radius, "seed": seed, "wall": time.perf_counter() - t0,
            "feasible": len(feasible), "shortest": min(s.objectives[0] for s in feasible)}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "disc_shortest.json"))
    args = ap.parse_args()
    bounds = {}
    for task, radius in TASKS:
        scen = footprint.scenario(task, radius)
        t0 = time.perf_counter()
        bounds[(task, radius)] = {**disc_shortest(scen.grid.occupancy, scen.start, scen.goal, scen.radius),
                                  "seconds": time.perf_counter() - t0, "radius_cells": scen.radius}
        b = bounds[(task, radius)]
        print(f"{task} R = {radius}: {b['lower']:.3f} <= shortest <= {b['upper']:.3f} cells "
              f"({b['seconds']:.1f} s)", flush=True)
    jobs = [(task, radius, seed) for task, radius in TASKS for seed in args.seeds]
    with ProcessPoolExecutor(args.jobs) as pool:
        runs = list(pool.map(one_run, jobs))
    rows = []
    print("| task | R | disc shortest L .. U (cells) | front's shortest (median) | over L | over U | feasible |")
    print("|---|---|---|---|---|---|---|")
    for task, radius in TASKS:
        b = bounds[(task, radius)]
        mine = [r for r in runs if r["task"] == task and r["radius"] == radius]
        shortest = float(np.median([r["shortest"] for r in mine]))
        row = {"task": task, "radius": radius, "lower": b["lower"], "upper": b["upper"],
               "median_shortest": shortest, "worst_over_lower": max(r["shortest"] for r in mine) / b["lower"],
               "median_over_lower": shortest / b["lower"], "median_over_upper": shortest / b["upper"],
               "median_feasible": float(np.median([r["feasible"] for r in mine]))}
        rows.append(row)
        print(f"| {task} | {radius} m | {b['lower']:.3f} .. {b['upper']:.3f} | {shortest:.3f} | "
              f"{row['median_over_lower']:.4f} (worst {row['worst_over_lower']:.4f}) | "
              f"{row['median_over_upper']:.4f} | {row['median_feasible']:.0f} |")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"version": __version__, "machine": platform.machine(), "seeds": args.seeds,
                               "bounds": [{"task": t, "radius": r, **{k: v for k, v in b.items() if k != "upper_path"}}
                                          for (t, r), b in bounds.items()],
                               "runs": runs, "rows": rows}, indent=1) + "\n")


if __name__ == "__main__":
    main()
