"""`control_points = "auto"`: the representation sized to the map, from the lattice front's plans.

The planner tries the counts of AUTO_LADDER in turn and takes the first at which the curve can follow
the front: the least-squares fits of SIZING_PLANS lattice paths spread along it (the shortest and the
safest among them) each stay within DEVIATION of their path, and the path within DEVIATION of the fit
(two-way, on samples 0.05 cell apart). A curve within half a cell of a path through free cell centres
keeps to the cells that path uses, so the seeding stage's obstacle-aware fit has the room to make it
feasible; DEVIATION is tighter than that, since the search needs room to move past the lattice paths
as well as to follow them (below). Fewer genes make a smaller search space, so the smallest such count
is the one wanted; a count too small to follow the routes the front needs cannot reach them however
long the search runs (benchmarks/README.md, lattice seeding). When no count on the ladder passes, the
last one is used and the reason says so.

On a long route every count's fit costs about as much as the cap's (a fit's work follows its samples, one a
cell), and the climb fitted each count in turn to find that none passed: 6 s of a 1024 x 1024 map's seeding,
10 s of a 2048 x 2048 one's, 23 s at 4096 x 4096. There the cap is tried first, on the first test plan: if
even it strays more than CAP_FAILS_BY x DEVIATION, the cap is taken without climbing (the deviation falls
with the count, if not strictly: on the maps measured, no count passed below a cap that strayed twice the
bound; benchmarks/README.md, "Fits on long routes"); otherwise the ladder is climbed as on any map.
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np
from scipy.spatial import cKDTree

from hybridplan.io.scenario import AUTO_LADDER_TOP, Scenario
from hybridplan.model.curves import Representation, resample_polyline
from hybridplan.seeding.lattice_seeds import LatticePlans
from hybridplan.seeding.stage import polyline_length

AUTO_LADDER = (4, 6, 8, 12, 16, 20, 24, 32, 48, 64, AUTO_LADDER_TOP)
SIZING_PLANS = 5
# Cells. It was 0.5 with a fit that stopped 40-50% further from the plans than today's (tangent-distance
# rounds, session 8): at 0.5 the closer fit chose fewer points (random-32-32-20 8 instead of 12: 0.78-0.89
# of the lattice front against 1.00-1.04). 0.3 keeps the counts 0.5 chose before on case_b, case_e and
# clutter-64-s20 and gives random-32-32-20, which gains from more, 16 (benchmarks/README.md, "The fit").
DEVIATION = 0.3
FALLBACK = 8  # with no lattice path to size from (no x-monotone route, say)
# A parametric curve whose shortest test plan is this long (cells) is tried at the cap first; 1000 leaves
# every map up to 256 x 256 (corner to corner 360 cells) climbing as before.
CAP_FIRST_ROUTE, CAP_FAILS_BY = 1000.0, 2.0
_STEP = 0.05


def _sampled(polyline) -> tuple[np.ndarray, cKDTree]:
    """A lattice path sampled about 0.05 cell apart, and its nearest-point tree (built once per path)."""
    path = resample_polyline(polyline, max(int(polyline_length(polyline) / _STEP) + 1, 2))
    return path, cKDTree(path)


def deviation(rep: Representation, genes, path: np.ndarray, tree: cKDTree) -> float:
    """The two-way largest distance between the curve of `genes` and a path sampled by `_sampled`."""
    curve = rep.dense_path(genes, _STEP)
    return float(max(tree.query(curve)[0].max(), cKDTree(curve).query(path)[0].max()))


def _ladder(scenario: Scenario) -> tuple[tuple[int, ...], str]:
    """(the counts to try, what caps them, for the reason). A y(x) curve (the monotone PP-spline) spreads
    its waypoints along x, and it cannot follow a lattice path's vertical moves closely at any count: on
    case_a (16 x 16) its deviation was 0.32-0.44 at 12, 16, 20, 24 and 48 waypoints (3.9, 1.6 and 6.1 at
    32, 64 and 96; a fit at 96 took 13 s), so the ladder climbed to the cap and seeding took 4 minutes.
    Waypoints closer than a cell in x follow nothing a grid map holds, so its ladder stops at one per cell
    of the x extent."""
    if not replace(scenario, control_points=AUTO_LADDER[0]).representation().y_of_x:
        return AUTO_LADDER, ""
    extent = abs(scenario.goal[0] - scenario.start[0])
    within = tuple(c for c in AUTO_LADDER if c <= extent) or AUTO_LADDER[:1]
    if within == AUTO_LADDER:
        return AUTO_LADDER, ""
    return within, f" for a y(x) curve (one waypoint per cell of the task's x extent, {extent:g})"


def size_representation(scenario: Scenario, plans: LatticePlans, more: tuple[np.ndarray, ...] = ()) -> Scenario:
    """The scenario with `control_points` chosen on AUTO_LADDER and the choice recorded in
    `representation_choice` (chosen, reason, the largest deviation at each count tried, seconds). `more`:
    other plans the curve must follow as well (the limit's, which keep their clearance only where the
    curve follows them: the lattice front of a max-min measure can be a single path)."""
    started = time.perf_counter()
    if not plans.polylines:
        return replace(scenario, control_points=FALLBACK, representation_choice={
            "control_points": "auto", "chosen": FALLBACK, "tried": [],
            "reason": f"no lattice path to size from; the fallback {FALLBACK}", "seconds": 0.0})
    tests = [(plans.polylines[k], *_sampled(plans.polylines[k])) for k in plans.spread(SIZING_PLANS)]
    tests += [(plan, *_sampled(plan)) for plan in more]
    ladder, cap = _ladder(scenario)
    cap_rep = replace(scenario, control_points=ladder[-1]).representation()
    plan, path, tree = tests[0]  # the shortest plan
    # (a y(x) curve's deviation jumps about with the count: it always climbs)
    if not cap_rep.y_of_x and polyline_length(plan) >= CAP_FIRST_ROUTE:
        worst = deviation(cap_rep, cap_rep.fit(plan), path, tree)
        if worst > CAP_FAILS_BY * DEVIATION:
            reason = (f"the cap: at {ladder[-1]} free points a fit of a lattice path still strays {worst:.2f} cell "
                      f"from it (wanted {DEVIATION}; on a route this long the cap is tried first, and at more than "
                      f"{CAP_FAILS_BY:g}x that no smaller count was tried)")
            tried = [{"control_points": ladder[-1], "deviation": round(worst, 3)}]
            return _chosen(scenario, ladder[-1], tried, reason, started)
    tried = []
    for count in ladder:
        rep = replace(scenario, control_points=count).representation()
        worst = 0.0
        for plan, path, tree in tests:  # the first plan it cannot follow settles this count
            worst = max(worst, deviation(rep, rep.fit(plan), path, tree))
            if worst > DEVIATION:
                break
        tried.append({"control_points": count, "deviation": round(worst, 3)})
        if worst <= DEVIATION:
            what = f"{len(tests) - len(more)} lattice paths spread along the front" + (
                f" and {len(more)} of the limit's" if more else "")
            reason = (f"the smallest count on the ladder whose least-squares fits of {what} stay within "
                      f"{DEVIATION} cell of them (largest {worst:.2f})")
            break
    else:
        reason = (f"the cap{cap}: at {count} free points a fit of a lattice path still strays {worst:.2f} cell "
                  f"from it (wanted {DEVIATION})")
    return _chosen(scenario, count, tried, reason, started)


def _chosen(scenario: Scenario, count: int, tried: list[dict], reason: str, started: float) -> Scenario:
    return replace(scenario, control_points=count, representation_choice={
        "control_points": "auto", "chosen": count, "tried": tried, "reason": reason,
        "seconds": round(time.perf_counter() - started, 4)})
