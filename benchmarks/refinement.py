"""Refinement: the hypervolume gain of `--refine` over `--no-refine` with the same seed, and the refine
stage's share of the pipeline's time, per map over seeds; several refinement configurations side by side.

    python benchmarks/refinement.py [--maps tuning heldout cases] [--seeds 1 2 3 4 5] [--jobs 2]
                                    [--configs descent nlp:select=all descent:work_share=0.1 ...]

For each map and seed the pipeline runs once without refinement (the front `--no-refine` writes); each
configuration then refines that same front, as `--refine` would (the same seed gives the same front
up to refinement, so this is the `--refine` run's front). The time share is the refine stage's seconds
over the whole pipeline's (seeding, NSGA-II, scoring, refinement), measured in the same process.

Maps (potential safety, rrt seeding, "auto" control points unless the map is a paper case):
- tuning: the six maps the refinement's constants were chosen on (clutter-48-b18, clutter-64-s20,
  random-32-32-20, room-32-32-4, maze-32-32-2, case_e with "auto");
- heldout: maps never used while choosing them: the Moving AI den312d (tests/data), room-64-64-8,
  random-64-64-20; the cluttered clutter-48-s12, clutter-64-b22 and the four heldout-* maps of
  benchmarks/lattice.py; two room maps made here (rooms-48, rooms-64: walls every 8 or 10 cells, one to
  three doors in each);
- cases: case_b and case_e as built in (their own control point counts and budgets).
The hypervolume is exact at the scenario's reference point (outside the paper cases, 1.1 x the worst
length and potential of the lattice front, as in benchmarks/lattice.py), and also at a common
reference made from the two fronts alone (their worst values plus a tenth of their ranges).
Writes results/refinement.json and prints Markdown tables of medians.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
import lattice as lattice_benchmark  # noqa: E402  (the maps and reference-point rule of benchmarks/lattice.py)

TUNING = ("clutter-48-b18", "clutter-64-s20", "random-32-32-20", "room-32-32-4", "maze-32-32-2", "case_e:auto")
HELDOUT = ("den312d", "room-64-64-8", "random-64-64-20", "clutter-48-s12", "clutter-64-b22", "heldout-40-s15",
           "heldout-56-b16", "heldout-64-s10", "heldout-64-c18", "rooms-48", "rooms-64")
CASES = ("case_b", "case_e")
ROOMS = {"rooms-48": (48, 8, 41), "rooms-64": (64, 10, 42)}  # side, room size, seed


def rooms(name: str):
    """A side x side map of square rooms, walls one cell thick, one to three doors (2 cells wide) in each
    wall between two rooms; start and goal in opposite corner rooms."""
    from hybridplan.io.maps import occupancy_to_rows
    from hybridplan.io.scenario_file import scenario_from_dict
    from hybridplan.model.grid import Grid

    side, room, seed = ROOMS[name]
    rng = np.random.default_rng(seed)
    occ = np.zeros((side, side), dtype=bool)
    walls = range(room, side - room // 2, room)  # no room narrower than half the others
    for w in walls:
        occ[:, w] = True
        occ[w, :] = True
    edges = [0, *walls, side]
    for w in walls:  # doors through each wall, one per room it bounds
        for lo, hi in zip(edges[:-1], edges[1:]):
            for _ in range(rng.integers(1, 4)):
                if hi - lo - 1 > 3:
                    d = int(rng.integers(lo + 1, hi - 2))
                    occ[d:d + 2, w] = False
                    d = int(rng.integers(lo + 1, hi - 2))
                    occ[w, d:d + 2] = False
    start, goal = (0.5, 0.5), (side - 0.5, side - 0.5)
    assert Grid(occ).connected(start, goal), name
    data = lattice_benchmark._base(name, occupancy_to_rows(occ), start, goal, "auto")
    return scenario_from_dict(data, name, Path("."))


def scenario(name: str, reference_point=None):
    """The map's scenario; outside the paper cases, with `reference_point` (computed once per map by
    `reference_point(name)`: the lattice front takes longer than a run)."""
    from hybridplan.io.scenario_file import load_scenario

    if name.split(":")[0] in CASES:
        scen = load_scenario(name.split(":")[0])
        return replace(scen, control_points="auto") if name.endswith(":auto") else scen
    if name in ROOMS:
        scen = rooms(name)
    else:
        scen = lattice_benchmark.movingai(name, "auto") if name in lattice_benchmark.MOVINGAI else \
            lattice_benchmark.cluttered(*next(c for c in lattice_benchmark.CLUTTERED + lattice_benchmark.HELDOUT
                                              if c[0] == name), control_points="auto")
    return replace(scen, reference_point=reference_point or reference_point_of(name))


def reference_point_of(name: str):
    """1.1 x the worst length and potential of the map's exact lattice front (None for a paper case)."""
    if name.split(":")[0] in CASES:
        return None
    scen = rooms(name) if name in ROOMS else lattice_benchmark.scenario(name, "fixed")
    return tuple(float(v) for v in 1.1 * lattice_benchmark.lattice_front(scen)[0].max(axis=0))


def parse_config(text: str):
    """"descent" or "nlp", then optional ":key=value,key=value" RefineOptions fields, or module constants
    in capitals (descent.FINE_SPACING, descent.MAX_SUBDIVISIONS, ...)."""
    method, _, rest = text.partition(":")
    fields, constants = {"method": method}, {}
    for item in filter(None, rest.split(",")):
        key, _, value = item.partition("=")
        target = constants if key.isupper() else fields
        target[key] = value if key == "select" else float(value) if "." in value else int(value)
    return fields, constants


def one_map_seed(job) -> list[dict]:
    from hybridplan import pipeline
    from hybridplan.model.metrics import natural_hypervolume
    from hybridplan.pipeline import PipelineOptions, refine_front, run_pipeline
    from hybridplan.refine import descent
    from hybridplan.refine.options import RefineOptions
    from hybridplan.seeding.homotopy import ClassRegistry

    name, seed, configs, reference = job
    scen = scenario(name, reference)
    plain = run_pipeline(scen, PipelineOptions(seed_with="rrt", seed=seed, refine=False))
    before_s = sum(plain.run["seconds"].values())
    sized = replace(scen, control_points=plain.scenario["representation"]["control_points"])
    senses = plain.senses
    rows = []
    for text in configs:
        fields, constants = parse_config(text)
        saved = {k: getattr(descent, k) for k in constants}
        for k, v in constants.items():  # the pipeline reads these from descent at import: set both
            setattr(descent, k, v)
            if hasattr(pipeline, k):
                setattr(pipeline, k, v)
        t0 = time.perf_counter()
        _, refined, summary = refine_front(sized, plain.solutions, ClassRegistry(), RefineOptions(**fields),
                                           plain.run["evaluations"])
        refine_s = time.perf_counter() - t0
        for k, v in saved.items():
            setattr(descent, k, v)
            if hasattr(pipeline, k):
                setattr(pipeline, k, v)
        after = np.array([s.objectives for s in refined])
        both = np.vstack([plain.values, after])
        common = both.max(axis=0) + 0.1 * np.ptp(both, axis=0)
        hv = {ref: (natural_hypervolume(plain.values, senses, point), natural_hypervolume(after, senses, point))
              for ref, point in (("scenario", plain.reference_point), ("common", common))}
        rows.append({"map": name, "seed": seed, "config": text, "members": len(plain.solutions),
                     "control_points": summary.get("control_points"), "iterations": summary.get("iterations"),
                     "gain": {ref: (a1 / a0 - 1.0) if a0 > 0 else None for ref, (a0, a1) in hv.items()},
                     "hv": hv, "refine_s": refine_s, "pipeline_s": before_s + refine_s,
                     "share": refine_s / (before_s + refine_s)})
    return rows


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--maps", nargs="+", default=["tuning", "heldout", "cases"])
    ap.add_argument("--only", nargs="+", help="map names instead of --maps")
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4, 5])
    ap.add_argument("--configs", nargs="+", default=["descent"])
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "refinement.json"))
    args = ap.parse_args()
    groups = {"tuning": TUNING, "heldout": HELDOUT, "cases": CASES}
    names = args.only or [n for g in args.maps for n in groups[g]]
    rows = []
    with ProcessPoolExecutor(args.jobs) as pool:
        references = dict(zip(names, pool.map(reference_point_of, names)))
        jobs = [(n, s, args.configs, references[n]) for n in names for s in args.seeds]
        for result in pool.map(one_map_seed, jobs):
            for r in result:
                rows.append(r)
                print(json.dumps({k: r[k] for k in ("map", "seed", "config", "gain", "share", "refine_s",
                                                    "control_points")}), flush=True)
    from hybridplan._version import __version__

    meta = {"hybridplan": __version__, "python": platform.python_version(), "date": time.strftime("%Y-%m-%d %H:%M"),
            "command": "python benchmarks/refinement.py " + " ".join(sys.argv[1:])}
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"meta": meta, "runs": rows}, indent=1))
    print_tables(rows, names, args.configs)


def _pct(values) -> str:
    values = [v for v in values if v is not None]
    return f"{100 * np.median(values):+.2f}%" if values else "-"


def print_tables(rows, names, configs) -> None:
    print("\nMedian over seeds: HV gain of --refine over --no-refine (scenario reference / common reference),"
          " smallest gain, refine share of the pipeline's time (median / largest), free control points")
    print("| map | config | gain | gain (common ref) | smallest | share | largest share | n |")
    print("|---|---|---|---|---|---|---|---|")
    for name in names:
        for config in configs:
            g = [r for r in rows if r["map"] == name and r["config"] == config]
            if not g:
                continue
            gains = [r["gain"]["scenario"] for r in g if r["gain"]["scenario"] is not None]
            n = g[0]["control_points"]
            n_text = f"{n['search']} -> {n['front']}" if n else "-"
            print(f"| {name} | {config} | {_pct(gains)} | {_pct([r['gain']['common'] for r in g])} | "
                  f"{(100 * min(gains)) if gains else float('nan'):+.2f}% | {np.median([r['share'] for r in g]):.3f} | "
                  f"{max(r['share'] for r in g):.3f} | {n_text} |")
    for config in configs:
        for group, members in (("tuning", TUNING), ("heldout", HELDOUT), ("cases", CASES)):
            g = [r for r in rows if r["config"] == config and r["map"] in members]
            if not g:
                continue
            gains = {m: [r["gain"]["scenario"] for r in g if r["map"] == m and r["gain"]["scenario"] is not None]
                     for m in members}
            per_map = [np.median(v) for v in gains.values() if v]
            print(f"{config} {group}: median over maps of the per-map median gain {100 * np.median(per_map):+.2f}%, "
                  f"smallest run gain {100 * min(r['gain']['scenario'] or 0 for r in g):+.2f}%, "
                  f"largest share {max(r['share'] for r in g):.3f}")


if __name__ == "__main__":
    main()
