"""How close to the best possible: the length-clearance front against its exact continuous limit.

    python benchmarks/limit.py [--part clearance|potential] [--seeds 1 2 3] [--jobs 2] [--maps NAME ...]
                               [--trees PATH ...] [--turning-radius R] [--out benchmarks/results/limit.json]

The limit. A path that keeps clearance c from every obstacle cell (a closed unit square) and from the map's
edge is a path among the squares grown by c; its shortest length L(c) is exact in the tangent graph of the
grown squares' arcs (hybridplan/seeding/limit.py), bracketed by two graphs: the relaxed one (tolerance
1e-7, every arc and segment of the true path in it) gives L_low(c) <= L(c), the upper one a path of lines
and arcs that keeps c, L(c) <= L_up(c). The widest level c* any path keeps is bracketed too, [c_lo, c_hi]
(no path keeps more than its ends; below that, bisection on the two graphs). {(L(c), c)} is the exact
length-clearance Pareto front, and L is non-decreasing, so its hypervolume at a reference (L_ref, R) is
bracketed by staircases on levels R = c_0 < ... < c_K = c_lo:
  upper  sum_k (c_{k+1} - c_k) (L_ref - L_low(c_k)) + (c_hi - c_lo) (L_ref - L_low(c_lo)),
  lower  sum_k (c_{k+1} - c_k) (L_ref - L_up(c_{k+1})),
each term clipped at 0; the interval with the widest gap between the two is halved until the gap is under
0.1% of the upper bound (or 160 levels). At R = 0 the lowest level is 1e-6 cell: L(0+) is within 1e-6 x the
path's total turn of it. Independently of this construction, tests/test_limit.py checks the graphs against
the inscribed and circumscribed polygons of benchmarks/disc_shortest.py's bracket on Moving AI maps.

Reported per map (medians over seeds): the front's hypervolume over the limit's upper bound, at the run's
own reference point (1.1 x the longest of the lattice front and of the plain limit's paths; the vehicle's radius
R for the clearance); the safest path's clearance over c_hi; the shortest path over L_low(R), the Euclidean
shortest path (of the disc of radius R); the feasible count; every front's paths re-evaluated
independently, exactly as written (shapely: each written polyline's distance to the obstacle squares and
the map's edge must keep R, and its length is recomputed); wall seconds of the whole command
(`hybridplan pipeline`, report included) and the shares of the limit seeds and the NLP. Under the run's
turning bound r: what the bound costs the limit at most, the staircase of the turning graph's paths (they
keep the level and turn no tighter than r, an upper bound on the shortest such path) on the bracket's
levels, over the limit's upper bound: a lower bound on the share of the limit a vehicle can reach.

Maps: Moving AI maps of four kinds from tests/data (random, room, maze, game), each on the longest
connected query among the first ten of its .scen file; the TurtleBot3 map (tests/data) at R = 0.105 m;
the built-in case_e; three made here (a street grid, a warehouse of racks with 2-cell aisles, a maze with
4-cell corridors). TUNED names the maps the work was tuned on; the others were run once, afterwards.

`--trees A B ...` runs the pipelines of several checkouts (e.g. this one and a worktree of the commit before)
side by side, each map and seed of one right after the other's, the limit computed by this one; the table is
of the first, with its wall time over each other's (the median of the per-seed ratios). `--turning-radius R`
passes the same flag to every pipeline (0: no turning bound), in place of the scenarios' default bound; a tree
from before the turning bound (issue 43, whose command line has no such flag) runs with none.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data"
MOVINGAI = ("random-32-32-20", "room-32-32-4", "maze-32-32-2", "random-64-64-20", "room-64-64-8", "den312d")
MADE = ("street-128", "warehouse-96", "maze-64-w4")
OTHERS = ("turtlebot3", "case_e")
TUNED = ("random-32-32-20", "room-32-32-4", "maze-32-32-2")
MAPS = MOVINGAI + OTHERS + MADE
# The potential's maps: the two built-in cluttered cases and four cluttered maps of benchmarks/lattice.py's
# kinds (single cells, 2 x 2 and 3 x 3 blobs; (side, blocked fraction, blob, seed), start and goal in opposite
# corners), and a Moving AI random map, all with the paper's potential.
BUILT_IN = ("case_b", "case_e")
CLUTTERED = {"clutter-48-s12": (48, 0.12, 1, 11), "clutter-48-b18": (48, 0.18, 2, 12),
             "heldout-56-b16": (56, 0.16, 2, 22), "heldout-64-c18": (64, 0.18, 3, 24)}
POTENTIAL_MAPS = (*BUILT_IN, *CLUTTERED, "random-64-64-20")
REFINED = (3, 5)  # the refined lattices' factors (odd: cell centres stay lattice points)
GAP = 1e-3  # the hypervolume bracket's relative width that ends its refinement
MAX_LEVELS = 160
LOWEST = 1e-6  # the lowest level at R = 0


# --- maps -------------------------------------------------------------------------------------------

def street_map() -> np.ndarray:
    """City blocks of 18 cells between streets 5 wide, some open squares (speed.py's street map, smaller)."""
    from speed import street_map as city

    return city(side=128, block=18, street=5, seed=7, yard_margin=4)


def warehouse_map(side: int = 96, seed: int = 5) -> np.ndarray:
    """Racks two cells deep in rows, aisles of two cells between them (one where a rack is wider), cross
    aisles every 20 cells, and pallets left in some aisles."""
    rng = np.random.default_rng(seed)
    occ = np.zeros((side, side), dtype=bool)
    for y0 in range(6, side - 6, 4):
        occ[y0:y0 + 2, 6:side - 6] = True
    for x0 in range(20, side - 6, 20):
        occ[:, x0:x0 + 3] = False
    for _ in range(40):  # pallets and wider racks
        x, y = int(rng.integers(6, side - 6)), int(rng.integers(6, side - 6))
        occ[y, x:x + int(rng.integers(1, 3))] = True
    occ[:4, :4] = occ[-4:, -4:] = False
    return occ


def maze_map(cells: int = 12, corridor: int = 4, seed: int = 3) -> np.ndarray:
    """A maze (depth-first, from a fixed seed) of `cells` x `cells` rooms `corridor` cells wide, walls one
    cell thick."""
    rng = np.random.default_rng(seed)
    pitch = corridor + 1
    side = cells * pitch + 1
    occ = np.ones((side, side), dtype=bool)
    seen = np.zeros((cells, cells), dtype=bool)
    stack = [(0, 0)]
    seen[0, 0] = True

    def carve(i: int, j: int) -> None:
        occ[1 + j * pitch:1 + j * pitch + corridor, 1 + i * pitch:1 + i * pitch + corridor] = False

    carve(0, 0)
    while stack:
        i, j = stack[-1]
        options = [(i + di, j + dj, di, dj) for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1))
                   if 0 <= i + di < cells and 0 <= j + dj < cells and not seen[j + dj, i + di]]
        if not options:
            stack.pop()
            continue
        ni, nj, di, dj = options[int(rng.integers(len(options)))]
        seen[nj, ni] = True
        carve(ni, nj)
        if di:  # the wall between the two rooms
            x = 1 + max(i, ni) * pitch - 1
            occ[1 + j * pitch:1 + j * pitch + corridor, x] = False
        else:
            y = 1 + max(j, nj) * pitch - 1
            occ[y, 1 + i * pitch:1 + i * pitch + corridor] = False
        stack.append((ni, nj))
    return occ


def cluttered_map(side: int, fraction: float, blob: int, seed: int) -> np.ndarray:
    """benchmarks/lattice.py's cluttered maps: `blob` x `blob` blocks at random until `fraction` is blocked,
    the 3 x 3 corners (start and goal) kept free."""
    rng = np.random.default_rng(seed)
    occ = np.zeros((side, side), dtype=bool)
    while occ.mean() < fraction:
        i, j = rng.integers(0, side - blob + 1, size=2)
        occ[j:j + blob, i:i + blob] = True
    occ[:3, :3] = occ[-3:, -3:] = False
    return occ


def task(name: str, folder: Path, safety: str = "clearance") -> tuple[Path, dict]:
    """(a scenario TOML for `name` with `safety` as its safety measure, and what the limit and the
    refined lattices need: the grid, start, goal in cells, R in cells). The built-in cases with the
    potential are themselves (their own representation, budget and reference point)."""
    from hybridplan.io.maps import load_map, load_scen, occupancy_to_rows
    from hybridplan.io.scenario_file import load_scenario, scenario_from_dict
    from hybridplan.model.grid import Grid

    lines = []
    if safety == "potential" and name in BUILT_IN:
        scen = load_scenario(name)
        path = ROOT / "scenarios" / f"{name}.toml"
        return path, {"grid": scen.grid, "start": scen.start, "goal": scen.goal, "radius": scen.radius}
    if name in CLUTTERED:
        occ = cluttered_map(*CLUTTERED[name])
        h, w = occ.shape
        lines = ["[map]\nrows = [" + ", ".join(f'"{r}"' for r in occupancy_to_rows(occ)) + "]",
                 f"[task]\nstart = [0.5, 0.5]\ngoal = [{w - 0.5}, {h - 0.5}]"]
    elif name in MOVINGAI:
        occ = load_map(DATA / "movingai" / f"{name}.map").occupancy
        grid = Grid(occ)
        queries = [q for q in load_scen(next((DATA / "movingai").glob(f"{name}-*.scen")))[:10]
                   if grid.connected(q.start, q.goal)]
        q = max(queries, key=lambda q: q.optimal_length)
        lines = [f'[map]\nfile = "{DATA / "movingai" / (name + ".map")}"',
                 f"[task]\nstart = {list(q.start)}\ngoal = {list(q.goal)}"]
    elif name in MADE:
        occ = {"street-128": street_map, "warehouse-96": warehouse_map, "maze-64-w4": maze_map}[name]()
        h, w = occ.shape
        start, goal = ((2.5, 2.5), (w - 2.5, h - 2.5)) if name != "maze-64-w4" else ((1.5, 1.5), (w - 1.5, h - 1.5))
        lines = ["[map]\nrows = [" + ", ".join(f'"{r}"' for r in occupancy_to_rows(occ)) + "]",
                 f"[task]\nstart = {list(start)}\ngoal = {list(goal)}"]
    elif name == "turtlebot3":
        lines = [f'[map]\nfile = "{DATA / "ros" / "turtlebot3" / "map.yaml"}"',
                 '[task]\nframe = "map"\nstart = [-2.0, 0.55]\ngoal = [2.0, -0.55]', "[vehicle]\nradius = 0.105"]
    elif name == "case_e":
        scen = load_scenario("case_e")
        lines = [f'[map]\nfile = "{ROOT / "scenarios" / "case_e.map"}"',
                 f"[task]\nstart = {list(scen.start)}\ngoal = {list(scen.goal)}"]
    text = f'name = "{name}"\n' + "\n".join(lines) + f'\n[objectives]\nsafety = "{safety}"\n'
    path = folder / f"{name}-{safety}.toml"
    path.write_text(text)
    scen = scenario_from_dict(__import__("tomllib").loads(text), str(path), folder)
    return path, {"grid": scen.grid, "start": scen.start, "goal": scen.goal, "radius": scen.radius,
                  "resolution": scen.map_frame.resolution if scen.map_frame else None}


# --- the limit --------------------------------------------------------------------------------------

def limit_bracket(grid, start, goal, radius: float, reference_length: float) -> dict:
    """The limit front's levels with L_low and L_up, the widest level's bracket, and the hypervolume
    bracket at (reference_length, radius), refined as the module's docstring says."""
    from hybridplan.seeding.limit import convex_corners, shortest_keeping, widest_level

    corners = convex_corners(grid.occupancy)
    c_lo, c_hi = widest_level(grid, start, goal, corners, floor=radius, steps=20)
    base = max(radius, LOWEST)

    def lengths(c: float) -> tuple[float, float]:
        low = shortest_keeping(grid, start, goal, c, relaxed=True, corners=corners)
        up = shortest_keeping(grid, start, goal, c, corners=corners)
        return (low.length if low else math.inf), (up.length if up else math.inf)

    levels = list(np.linspace(base, c_lo, 9))
    values = [lengths(c) for c in levels]
    while True:
        low = np.array([v[0] for v in values])
        up = np.array([v[1] for v in values])
        c = np.array(levels)
        width = np.diff(c)
        upper_terms = np.append(width, c_hi - c_lo) * np.maximum(reference_length - low, 0.0)
        lower_terms = width * np.maximum(reference_length - up[1:], 0.0)
        upper = float(upper_terms.sum() + (base - radius) * max(reference_length - low[0], 0.0))
        lower = float(lower_terms.sum())
        gaps = upper_terms[:-1] - lower_terms
        if upper - lower <= GAP * upper or len(levels) >= MAX_LEVELS:
            break
        k = int(np.argmax(gaps))
        middle = 0.5 * (levels[k] + levels[k + 1])
        levels.insert(k + 1, middle)
        values.insert(k + 1, lengths(middle))
    return {"levels": levels, "low": low.tolist(), "up": up.tolist(), "widest": [c_lo, c_hi],
            "hv_upper": upper, "hv_lower": lower, "euclidean": float(low[0]), "corners": len(corners)}


def turning_limit(grid, start, goal, radius: float, turning_radius: float, reference_length: float,
                  levels: list[float]) -> dict:
    """What the turning bound costs the limit, at most: at each of the bracket's `levels`, the turning
    graph's path (hybridplan/seeding/limit.py: it keeps the level and turns no tighter than
    `turning_radius`), an upper bound on the shortest such path's length; their staircase at (reference_length,
    radius), a lower bound on the hypervolume of the limit under the bound."""
    from hybridplan.seeding.limit import CANDIDATE_LEVEL, convex_corners, joined_pairs, shortest_keeping

    corners = convex_corners(grid.occupancy)
    candidates = joined_pairs(grid, start, goal, radius + CANDIDATE_LEVEL, corners)
    lengths = []
    for c in levels:
        path = shortest_keeping(grid, start, goal, c, corners=corners, candidates=candidates,
                                turning_radius=turning_radius)
        lengths.append(path.length if path else math.inf)
    up = np.array(lengths)
    lower = float((np.diff(levels) * np.maximum(reference_length - up[1:], 0.0)).sum())
    return {"turning_radius": turning_radius, "up": lengths, "hv_lower": lower}


def refined_lattice(grid, start, goal, factor: int) -> np.ndarray:
    """(K, 2) natural (length, potential) of the exact front of the lattice refined `factor` times: the
    16-connected lattice of the centres of cells 1 / factor wide, moves through no obstacle cell and no
    pinch, each costed by the exact line integral of the paper's cell-constant potential (the map's field
    on the refined cells: a field constant on each cell is so on its parts, so the integral is the same);
    BOA* with no label limit (hybridplan/seeding/lattice.py). With an odd factor the cell centres are
    points of it, so its front is at least as good as the plain lattice's."""
    from hybridplan.model.grid import Grid
    from hybridplan.seeding.lattice import build_lattice, exact_front

    block = np.ones((factor, factor))
    fine = Grid(np.kron(grid.occupancy, block).astype(bool))
    lattice = build_lattice(fine, np.kron(grid.potential, block))
    scaled = lambda p: (p[0] * factor, p[1] * factor)  # noqa: E731
    return exact_front(lattice, scaled(start), scaled(goal), max_labels=1 << 40).values / factor


# --- the runs ---------------------------------------------------------------------------------------

def run_pipeline(job: tuple) -> dict:
    """One `hybridplan pipeline` command of the scenario file, from the tree on PYTHONPATH; its front. The job:
    (scenario file, tree, seed, output folder[, turning radius: --turning-radius, when not None])."""
    toml, tree, seed, out, *turning = job
    env = {**os.environ, "PYTHONPATH": tree}
    # a tree from before the turning bound (issue 43) has no such flag, and no bound: it runs as it is
    bounded = "--turning-radius" in Path(tree, "hybridplan", "cli.py").read_text()
    flags = ["--turning-radius", str(turning[0])] if turning and turning[0] is not None and bounded else []
    t0 = time.perf_counter()
    # from the tree's own folder: `-m` puts the working folder first on the path
    done = subprocess.run([sys.executable, "-m", "hybridplan", "pipeline", toml, "--seed", str(seed), "--out", out,
                           "--quiet", *flags], env=env, capture_output=True, text=True, cwd=tree)
    wall = time.perf_counter() - t0
    if done.returncode not in (0, 3):
        raise RuntimeError(f"{toml} seed {seed}: exit {done.returncode}: {done.stderr[-2000:]}")
    front = json.loads(Path(out, "front.json").read_text())
    return {"seed": seed, "wall": wall, "front": front}


def recheck(front: dict, grid, radius: float) -> dict:
    """Every written path re-evaluated by shapely, independently of the planner: its length, its distance to
    the obstacle squares and to the map's edge, and whether it is feasible as written (it keeps R, with
    1e-9 slack, and no stretch of it lies inside a square: at R = 0 a path may touch a square, not cross)."""
    import shapely

    jj, ii = np.nonzero(grid.occupancy)
    boxes = shapely.box(ii, jj, ii + 1.0, jj + 1.0)
    tree = shapely.STRtree(boxes)
    lengths, clearances, ok = [], [], []
    for s in front["solutions"]:
        path = np.asarray(s["path"], dtype=float)
        line = shapely.linestrings(path)
        near = tree.query(line, predicate="dwithin", distance=max(radius, 0.0) + 2.0)
        to_squares = min((float(shapely.distance(line, boxes[k])) for k in near), default=math.inf)
        inside = sum(float(shapely.intersection(line, boxes[k]).length) for k in near if
                     shapely.distance(line, boxes[k]) == 0.0)
        # the distance to the map's edge is linear along a segment: least at a vertex
        edge = float(min(path[:, 0].min(), grid.width - path[:, 0].max(), path[:, 1].min(),
                         grid.height - path[:, 1].max()))
        clear = min(to_squares, edge)
        lengths.append(float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum()))
        clearances.append(clear)
        ok.append(clear >= radius - 1e-9 and edge >= 0.0 and inside <= 1e-9)
    return {"lengths": lengths, "clearances": clearances, "feasible_as_written": ok}


def summarise_run(name: str, run: dict, bracket: dict, info: dict) -> dict:
    from hybridplan.model.metrics import natural_hypervolume

    front = run["front"]
    values = np.array([[s["objectives"]["length"], s["objectives"]["clearance"]] for s in front["solutions"]
                       if s["feasible"]])
    reference = [front["reference_point"]["length"], front["reference_point"]["clearance"]]
    hv = natural_hypervolume(values, ("min", "max"), reference) if len(values) else 0.0
    checked = recheck(front, info["grid"], info["radius"])
    seconds = front["run"]["seconds"]
    seeding = front["run"].get("seeding") or {}
    limit = seeding.get("limit") or {}
    refinement = front["run"].get("refinement") or {}
    return {
        "map": name, "seed": run["seed"], "wall": run["wall"], "feasible": int(len(values)),
        "hv": hv, "hv_over_limit": hv / bracket["hv_upper"] if bracket["hv_upper"] > 0 else float("nan"),
        "turning_limit_over_limit": bracket["turning"]["hv_lower"] / bracket["hv_upper"] if "turning" in bracket
        and bracket["hv_upper"] > 0 else float("nan"),
        "safest_over_limit": float(values[:, 1].max() / bracket["widest"][1]) if len(values) else 0.0,
        "shortest_over_euclidean": float(values[:, 0].min() / bracket["euclidean"]) if len(values) else math.inf,
        # under a turning bound: over the turning graph's shortest path (it keeps the lowest level), at most
        # the bound's shortest, so a ratio below 1 beats that graph
        "shortest_over_turning": float(values[:, 0].min() / bracket["turning"]["up"][0]) if len(values) and
        "turning" in bracket else math.nan,
        "all_feasible_as_written": bool(all(checked["feasible_as_written"])),
        "rechecked_smallest_clearance": float(min(checked["clearances"])) if checked["clearances"] else math.nan,
        "rechecked_length_error": float(max((abs(a - b) for a, b in zip(checked["lengths"], values[:, 0])),
                                            default=0.0)),
        "seconds": seconds,
        "limit_seconds": float(limit.get("seconds", 0.0)) + float(limit.get("seconds_fitting", 0.0)),
        "nlp_seconds": float((refinement.get("nlp") or {}).get("seconds", 0.0))
        + float((refinement.get("limit_members") or {}).get("seconds", 0.0)),
        "reference": reference,
    }


def potential_part(args, trees: list[str], work: Path) -> dict:
    """The paper's potential: each front against the exact fronts of the lattices refined REFINED times, at
    the run's own reference point, and against the other trees' fronts of the same map and seed."""
    from hybridplan.model.metrics import natural_hypervolume

    maps = args.maps if args.maps != list(MAPS) else list(POTENTIAL_MAPS)
    tasks = {name: task(name, work, "potential") for name in maps}
    jobs = [(str(tasks[name][0]), tree, seed, str(work / f"{name}-potential-{seed}-{k}"))
            for name in maps for seed in args.seeds for k, tree in enumerate(trees)]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(args.jobs) as pool:
        runs = dict(zip([(j[0], j[1], j[2]) for j in jobs], pool.map(run_pipeline, jobs)))
    print(f"pipelines: {time.perf_counter() - t0:.0f} s", flush=True)
    rows, refined = [], {}
    senses = ("min", "min")

    def values(front: dict) -> np.ndarray:
        return np.array([[s["objectives"]["length"], s["objectives"]["potential"]] for s in front["solutions"]
                         if s["feasible"]]).reshape(-1, 2)

    for name in maps:
        toml, info = tasks[name]
        t1 = time.perf_counter()
        refined[name] = {f: refined_lattice(info["grid"], info["start"], info["goal"], f) for f in (1, *REFINED)}
        print(f"{name}: refined lattices {time.perf_counter() - t1:.0f} s "
              f"({', '.join(f'{f}x {len(v)} paths' for f, v in refined[name].items())})", flush=True)
        for seed in args.seeds:
            mine = runs[(str(toml), trees[0], seed)]
            front = mine["front"]
            reference = [front["reference_point"]["length"], front["reference_point"]["potential"]]
            hv = natural_hypervolume(values(front), senses, reference)
            fine = (front["run"].get("refinement") or {}).get("fine_lattice") or {}
            row = {"map": name, "seed": seed, "wall": mine["wall"], "feasible": len(values(front)),
                   "shortest": float(values(front)[:, 0].min()), "reference": reference,
                   # the refined lattice's paths and fits (pipeline._with_fine_lattice), of the command's wall
                   "fine_lattice_share": float(fine.get("seconds", 0.0)) / mine["wall"],
                   **{f"hv_over_{f}x": hv / natural_hypervolume(v, senses, reference)
                      for f, v in refined[name].items()},
                   **{f"shortest_over_{f}x": float(values(front)[:, 0].min() / v[:, 0].min())
                      for f, v in refined[name].items()}}
            for tree in trees[1:]:
                other = runs[(str(toml), tree, seed)]
                row[f"hv_over_{Path(tree).name}"] = hv / natural_hypervolume(values(other["front"]), senses, reference)
                row[f"wall_over_{Path(tree).name}"] = mine["wall"] / other["wall"]
            rows.append(row)
    others = [Path(t).name for t in trees[1:]]
    print("| map | HV / 1x lattice | HV / 3x lattice | HV / 5x lattice | shortest / 3x's | feasible | wall s |"
          " refined lattice share |" + "".join(f" HV / {o}'s | wall / {o}'s |" for o in others))
    print("|---|---|---|---|---|---|---|---|" + "---|---|" * len(others))
    for name in maps:
        mine = [r for r in rows if r["map"] == name]
        med = {key: float(np.median([r[key] for r in mine])) for key in mine[0] if key not in ("map", "reference")}
        print(f"| {name} | {med['hv_over_1x']:.3f} | {med['hv_over_3x']:.3f} "
              f"(min {min(r['hv_over_3x'] for r in mine):.3f}) | {med['hv_over_5x']:.3f} | "
              f"{med['shortest_over_3x']:.4f} | {med['feasible']:.0f} | {med['wall']:.1f} | "
              f"{100 * med['fine_lattice_share']:.0f}% |"
              + "".join(f" {med[f'hv_over_{o}']:.3f} | {med[f'wall_over_{o}']:.2f} |" for o in others))
    return {"rows": rows, "refined": {k: {str(f): v.tolist() for f, v in d.items()} for k, d in refined.items()}}


def figure(path: Path, name: str = "room-64-64-8", seed: int = 1) -> None:
    """The README's figure: a clearance front on a held-out map beside its limit, on the map and in
    objective space (the limit's bracket L_low .. L_up at each level, and the widest level)."""
    import matplotlib

    matplotlib.use("Agg")
    import tomllib

    import matplotlib.pyplot as plt

    from hybridplan.io.scenario_file import scenario_from_dict
    from hybridplan.pipeline import pipeline_options, run_pipeline
    from hybridplan.seeding.limit import limit_plans

    folder = Path(tempfile.mkdtemp(prefix="hybridplan-limit-figure-"))
    toml, info = task(name, folder)
    scen = scenario_from_dict(tomllib.loads(toml.read_text()), str(toml), folder)
    front = run_pipeline(scen, pipeline_options(seed=seed))
    feasible = [s for s in front.solutions if s.feasible]
    values = np.array([s.objectives for s in feasible])
    bracket = limit_bracket(info["grid"], info["start"], info["goal"], info["radius"], front.reference_point[0])
    plans = limit_plans(info["grid"], info["start"], info["goal"], info["radius"])
    fig, (ax, axf) = plt.subplots(1, 2, figsize=(11, 5), gridspec_kw={"width_ratios": [1, 1.1]})
    occ = info["grid"].occupancy
    ax.imshow(occ, origin="lower", extent=(0, occ.shape[1], 0, occ.shape[0]), cmap="Greys", vmin=0, vmax=1.4,
              interpolation="nearest")
    colours = plt.cm.viridis(np.linspace(0.0, 1.0, len(feasible)))
    for s, colour in zip(feasible, colours):
        ax.plot(s.path[:, 0], s.path[:, 1], color=colour, linewidth=0.6)
    for polyline in plans.polylines:
        ax.plot(polyline[:, 0], polyline[:, 1], color="#D55E00", linewidth=0.8, linestyle=(0, (2, 2)))
    ax.plot(*info["start"], "k^")
    ax.plot(*info["goal"], "k*", markersize=10)
    ax.set(aspect="equal", title=f"{name}: {len(feasible)} paths (colour: clearance), the limit's (dashed)")
    levels = np.array(bracket["levels"])
    axf.fill_betweenx(levels, bracket["low"], bracket["up"], color="#D55E00", alpha=0.4)
    axf.plot(bracket["up"], levels, color="#D55E00", linewidth=1.0, label="the limit L(c) (exact; its bracket)")
    axf.axhline(bracket["widest"][1], color="#D55E00", linestyle=":", linewidth=0.8,
                label=f"the widest any path keeps: {bracket['widest'][1]:.3f}")
    axf.scatter(values[:, 0], values[:, 1], s=10, c=colours, zorder=3, label="the front, exactly as written")
    from hybridplan.model.metrics import natural_hypervolume

    natural = natural_hypervolume(values, ("min", "max"), front.reference_point)
    upper = bracket["hv_upper"]
    axf.set(xlabel="length (cells)", ylabel="clearance (cells)",
            title=f"hypervolume {natural / upper:.3f} of the limit's (at the reference point)")
    axf.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--part", choices=("clearance", "potential"), default="clearance")
    ap.add_argument("--figure", help="write the README's figure (a front beside its limit) to this PNG instead")
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--maps", nargs="+", default=list(MAPS))
    ap.add_argument("--trees", nargs="+", default=[str(ROOT)],
                    help="checkouts whose pipelines run, side by side (default: this one); the first is the one "
                         "the table is of, each other's wall time is set beside it")
    ap.add_argument("--turning-radius", type=float, default=None,
                    help="the pipelines' --turning-radius (0: no turning bound); default: the scenarios' own bound")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "limit.json"))
    args = ap.parse_args()
    if args.figure:
        figure(Path(args.figure))
        return
    work = Path(tempfile.mkdtemp(prefix="hybridplan-limit-"))
    trees = [str(Path(t).resolve()) for t in args.trees]
    if args.part == "potential":
        result = potential_part(args, trees, work)
        out = Path(args.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps({"machine": platform.machine(), "trees": trees, "seeds": args.seeds, **result},
                                  indent=1) + "\n")
        return
    tasks = {name: task(name, work) for name in args.maps}
    # every tree's run of a map and seed one after another, so that they meet the same load
    jobs = [(str(tasks[name][0]), tree, seed, str(work / f"{name}-{seed}-{k}"), args.turning_radius)
            for name in args.maps for seed in args.seeds for k, tree in enumerate(trees)]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(args.jobs) as pool:
        runs = dict(zip([(j[0], j[1], j[2]) for j in jobs], pool.map(run_pipeline, jobs)))
    print(f"pipelines: {time.perf_counter() - t0:.0f} s", flush=True)
    rows, brackets, walls = [], {}, {}
    for name in args.maps:
        toml, info = tasks[name]
        mine = [runs[(str(toml), trees[0], seed)] for seed in args.seeds]
        walls[name] = {tree: [runs[(str(toml), tree, seed)]["wall"] for seed in args.seeds] for tree in trees}
        reference_length = max(r["front"]["reference_point"]["length"] for r in mine)
        t1 = time.perf_counter()
        bracket = limit_bracket(info["grid"], info["start"], info["goal"], info["radius"], reference_length)
        bracket["seconds"] = time.perf_counter() - t1
        turning = mine[0]["front"]["scenario"]["vehicle"].get("min_turning_radius") or 0.0
        if turning:
            bracket["turning"] = turning_limit(info["grid"], info["start"], info["goal"], info["radius"], turning,
                                               reference_length, bracket["levels"])
        brackets[name] = bracket
        for run in mine:  # every run's reference length is the same (it is derived before the search)
            assert abs(run["front"]["reference_point"]["length"] - reference_length) < 1e-9 * reference_length
            rows.append(summarise_run(name, run, bracket, info))
        turned = (f"; under the turning bound ({bracket['turning']['turning_radius']:g} cell) at least "
                  f"{bracket['turning']['hv_lower'] / bracket['hv_upper']:.4f} of it" if "turning" in bracket else "")
        print(f"{name}: limit {bracket['hv_lower'] / bracket['hv_upper']:.4f} of its upper bound "
              f"({len(bracket['levels'])} levels, {bracket['seconds']:.1f} s), widest "
              f"{bracket['widest'][0]:.4f}..{bracket['widest'][1]:.4f}{turned}", flush=True)
    print_table(rows, args.maps, walls, trees)
    for other in trees[1:]:
        print_time_split(rows, args.maps, walls, other)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    from hybridplan._version import __version__

    out.write_text(json.dumps({"version": __version__, "machine": platform.machine(), "trees": trees,
                               "seeds": args.seeds, "rows": rows, "walls": walls,
                               "limits": {k: {key: v for key, v in b.items()} for k, b in brackets.items()}},
                              indent=1) + "\n")


def print_table(rows: list[dict], maps: list[str], walls: dict, trees: list[str]) -> None:
    others = " | ".join(f"wall vs {Path(t).name}" for t in trees[1:])
    print("| map | HV / limit's upper bound | safest / widest | shortest / Euclidean | shortest / turning graph's | "
          "feasible | all feasible as written | wall s | limit share | NLP share | the bound's limit, at least |"
          f"{' ' + others + ' |' if others else ''}")
    print("|---|---|---|---|---|---|---|---|---|---|---|" + "---|" * (len(trees) - 1))
    for name in maps:
        mine = [r for r in rows if r["map"] == name]
        med = {k: float(np.median([r[k] for r in mine])) for k in
               ("hv_over_limit", "safest_over_limit", "shortest_over_euclidean", "shortest_over_turning", "feasible",
                "wall")}
        share = float(np.median([r["limit_seconds"] / r["wall"] for r in mine]))
        nlp = float(np.median([r["nlp_seconds"] / r["wall"] for r in mine]))
        tuned = " (tuned on)" if name in TUNED else ""
        print(f"| {name}{tuned} | {med['hv_over_limit']:.3f} (min {min(r['hv_over_limit'] for r in mine):.3f}) | "
              f"{med['safest_over_limit']:.3f} | {med['shortest_over_euclidean']:.4f} | "
              f"{med['shortest_over_turning']:.4f} | {med['feasible']:.0f} | "
              f"{all(r['all_feasible_as_written'] for r in mine)} | {med['wall']:.1f} | {share:.0%} | {nlp:.0%} | "
              f"{mine[0]['turning_limit_over_limit']:.4f} |"
              + "".join(f" {np.median(np.array(walls[name][trees[0]]) / np.array(walls[name][t])):.2f} |"
                        for t in trees[1:]))


def print_time_split(rows: list[dict], maps: list[str], walls: dict, other: str) -> None:
    """The first tree's wall time (its `rows`) over `other`'s, map by map, split in two: the limit's seeds and the
    NLP (what the clearance's own stages took, `limit_seconds` + `nlp_seconds`) over the other's wall, and the rest
    of the command over it; then the median and the ratio of the totals. Medians over the seeds, each seed's ratio of
    the two runs side by side."""
    print(f"\n| map | wall / {Path(other).name}'s | limit seeds + NLP / its wall | the rest / its wall |")
    print("|---|---|---|---|")
    ratios, ours_total, theirs_total = [], 0.0, 0.0
    for name in maps:
        runs = sorted((r for r in rows if r["map"] == name), key=lambda r: r["seed"])
        theirs = np.array(walls[name][other])
        ours = np.array([r["wall"] for r in runs])
        new = np.array([r["limit_seconds"] + r["nlp_seconds"] for r in runs])
        ratios.append(float(np.median(ours / theirs)))
        ours_total, theirs_total = ours_total + float(ours.sum()), theirs_total + float(theirs.sum())
        print(f"| {name} | {ratios[-1]:.2f} | {np.median(new / theirs):.2f} | {np.median((ours - new) / theirs):.2f} |")
    print(f"median {np.median(ratios):.2f}, over all maps' time {ours_total / theirs_total:.2f}; "
          f"above 1.3 on {sum(r > 1.3 for r in ratios)} of {len(ratios)}")


if __name__ == "__main__":
    main()
