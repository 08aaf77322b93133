"""Collision-free polylines from OMPL's RRT, RRT-Connect, PRM and RRT* on a Grid.

A state is valid iff it lies inside the map and in a free cell, and keeps the vehicle's radius from every
obstacle cell and the map's edge. Motions are checked exactly, by the objective module's own grid walk
(`segment_is_free`) and, with a radius, the segment's exact clearance: a sampled check, even every 0.05
cell, can step over the corner of an obstacle cell that a segment clips. Every plan reseeds OMPL's
generator first and stops on a deterministic condition (first exact solution, or a count of iterations:
PLAN_ITERATIONS for the tree planners, or the caller's smaller remainder of a budget), so the same seed
gives the same paths on a fast machine and a loaded one; a wall-clock cap only guards against a planner
that never finishes, and the plan says when it was what stopped it (`PlanStats.guard`). All OMPL objects
live inside `plan_once`, so they are freed before the interpreter exits (no nanobind leak warnings).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from numba import njit
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from hybridplan.model.cell_walk import segment_is_free
from hybridplan.model.clearance import point_clearance, segment_clearance
from hybridplan.model.grid import Grid

PLANNERS = ("rrt", "rrtconnect", "prm", "rrtstar")
GOAL_TOLERANCE = 1.0  # cells; every plan then ends with a checked straight segment to the exact goal
CHECK_STEP = 0.05  # cells; OMPL's own state-check resolution (motions are checked exactly, below)
# RRT and RRT-Connect stop at their first exact solution, or after this many iterations. On a 1024 x 1024 map
# of rooms a plan takes 100,000-250,000 (1-5 s here); the 5 s wall-clock cap that stopped them before made
# the plans depend on the machine's load. A 64 x 64 map takes 50-1,200.
PLAN_ITERATIONS = 250_000
PLAN_GUARD_SECONDS = 60.0  # a guard only: a plan stopped by it is not reproducible (PlanStats.guard)
RRTSTAR_ITERATIONS = (1000, 3000, 12000)  # successive budgets on the same tree
PRM_SAMPLES = 800  # per round
DUBINS_PLANNERS = ("rrt", "rrtconnect")  # the planners plan_once runs in DubinsStateSpace for a turning bound
DUBINS_SLACK = 1.25  # the Dubins plans turn no tighter than this x the bound (dubins_plan)
DUBINS_GOAL_HEADINGS, DUBINS_GOAL_DISTANCE = 16, 0.5  # the goal poses a Dubins plan may end near, and how near
DUBINS_SPACING = 0.25  # cells between the points of a Dubins plan's polyline
PRM_ROUNDS = 4


def _quiet_ompl() -> None:
    from ompl import util as ou

    ou.setLogLevel(ou.LOG_NONE)


@njit(cache=True, nogil=True)
def point_is_valid(occ, distance, radius, x, y) -> bool:
    """Whether a vehicle of `radius` cells may stand at (x, y): inside the map, in a free cell, and keeping
    the radius from every obstacle cell and the map's edge, exactly (clearance.point_clearance)."""
    h, w = occ.shape
    if not (0.0 <= x < w and 0.0 <= y < h) or occ[int(y), int(x)]:
        return False
    return radius <= 0.0 or point_clearance(occ, distance, x, y, radius) >= radius


def motion_is_valid(occ, distance, radius, x0, y0, x1, y1):
    """Whether a vehicle of `radius` cells may move straight from (x0, y0) to (x1, y1): exactly, by the
    objective module's walk (no obstacle cell, no pinch, on the map) and, with a radius, the segment's
    exact clearance (clearance.segment_clearance; `distance`: Grid.centre_distance). One compiled call:
    OMPL asks it hundreds of thousands of times a plan."""
    if not segment_is_free(occ, x0, y0, x1, y1):
        return False
    return radius <= 0.0 or segment_clearance(occ, distance, x0, y0, x1, y1, radius) >= radius


def _segment_free(grid: Grid, a: np.ndarray, b: np.ndarray, radius: float) -> bool:
    return bool(motion_is_valid(grid.occupancy, grid.centre_distance, radius, float(a[0]), float(a[1]),
                                float(b[0]), float(b[1])))


@dataclass
class PlanStats:
    """What one plan used: planner iterations (calls of its termination condition: one per iteration of
    RRT, RRT-Connect and RRT*, one per roadmap sample of PRM), and whether the wall-clock guard stopped it."""

    iterations: int = 0
    guard: bool = False


def plan_once(grid: Grid, start: tuple[float, float], goal: tuple[float, float], planner: str, seed: int,
              max_seconds: float = PLAN_GUARD_SECONDS, radius: float = 0.0, max_iterations: int = PLAN_ITERATIONS,
              stats: PlanStats | None = None, turning_radius: float = 0.0) -> np.ndarray | None:
    """One OMPL plan: a simplified polyline (K, 2) from start exactly to goal, or None if none was found.
    Every state and motion of it keeps `radius` cells from obstacles and the map's edge. The tree planners
    stop after `max_iterations`; `max_seconds` is a guard. `stats`, if given, is filled in.
    With a `turning_radius` (cells), RRT and RRT-Connect plan in OMPL's DubinsStateSpace instead (dubins_plan)."""
    stats = PlanStats() if stats is None else stats
    if turning_radius > 0.0 and planner in DUBINS_PLANNERS:
        return dubins_plan(grid, start, goal, seed, max_seconds, radius, max_iterations, stats, turning_radius)
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou

    _quiet_ompl()
    ou.RNG.setSeed(int(seed) % (2**31 - 2) + 1)  # OMPL refuses seed 0
    occ = grid.occupancy
    space = ob.RealVectorStateSpace(2)
    space.setBounds(_map_bounds(grid))
    setup = og.SimpleSetup(space)

    distance = grid.centre_distance

    def is_valid(state) -> bool:
        return point_is_valid(occ, distance, radius, state[0], state[1])

    setup.setStateValidityChecker(is_valid)
    info = setup.getSpaceInformation()
    info.setStateValidityCheckingResolution(CHECK_STEP / space.getMaximumExtent())

    class ExactMotion(ob.MotionValidator):
        def checkMotion(self, a, b) -> bool:  # noqa: N802 (OMPL's name)
            return motion_is_valid(occ, distance, radius, a[0], a[1], b[0], b[1])

    validator = ExactMotion(info)
    info.setMotionValidator(validator)
    s = space.allocState()
    s[0], s[1] = start
    g = space.allocState()
    g[0], g[1] = goal
    setup.setStartAndGoalStates(s, g, GOAL_TOLERANCE)
    deadline = time.perf_counter() + max_seconds  # stats' iterations count every solve() of this plan

    def past_guard() -> bool:
        stats.guard = stats.guard or time.perf_counter() > deadline
        return stats.guard

    if planner == "prm":
        polyline = _prm_query(grid, setup, info, start, goal, past_guard, stats, ob, og, radius)
        if polyline is not None:
            states = []
            for x, y in polyline:
                state = space.allocState()
                state[0], state[1] = float(x), float(y)
                states.append(state)
            path = og.PathGeometric(info, states)
            og.PathSimplifier(info).simplifyMax(path)  # the same simplification as the tree planners
            polyline = np.array([[path.getState(k)[0], path.getState(k)[1]] for k in range(path.getStateCount())])
    else:
        algorithm = {"rrt": og.RRT, "rrtconnect": og.RRTConnect, "rrtstar": og.RRTstar}[planner](info)
        setup.setPlanner(algorithm)
        setup.setup()
        solved = setup.getProblemDefinition()
        if planner == "rrtstar":
            # RRT* hands its solution over only when solve() returns, so it runs a fixed number of
            # iterations, and continues the same tree for more if that ended without an exact path.
            for budget in RRTSTAR_ITERATIONS:
                count = [0]

                def stop(count=count, budget=budget) -> bool:
                    count[0] += 1
                    stats.iterations += 1
                    return count[0] > budget or stats.iterations > max_iterations or past_guard()

                status = setup.solve(ob.PlannerTerminationCondition(stop))
                if setup.haveExactSolutionPath() or stats.iterations > max_iterations or past_guard():
                    break
        else:

            def stop() -> bool:
                stats.iterations += 1
                return solved.hasExactSolution() or stats.iterations > max_iterations or past_guard()

            status = setup.solve(ob.PlannerTerminationCondition(stop))
        if not setup.haveExactSolutionPath() or "Exact" not in str(status):
            return None
        path = setup.getSolutionPath()
        og.PathSimplifier(info).simplifyMax(path)
        polyline = np.array([[path.getState(k)[0], path.getState(k)[1]] for k in range(path.getStateCount())])
    return None if polyline is None else _to_exact_ends(grid, polyline, start, goal, radius)


def _map_bounds(grid: Grid):
    """OMPL's bounds of a state's position: the map, [0, width] x [0, height] cells."""
    from ompl import base as ob

    bounds = ob.RealVectorBounds(2)
    bounds.setLow(0, 0.0)
    bounds.setHigh(0, float(grid.width))
    bounds.setLow(1, 0.0)
    bounds.setHigh(1, float(grid.height))
    return bounds


def _to_exact_ends(grid: Grid, polyline: np.ndarray, start, goal, radius: float) -> np.ndarray | None:
    """A plan's polyline from the exact start, ending with a checked straight segment to the exact goal (the
    planners stop within a tolerance of it); None if that segment is blocked."""
    polyline[0] = start
    if np.linalg.norm(polyline[-1] - np.asarray(goal)) > 1e-9:
        if not _segment_free(grid, polyline[-1], np.asarray(goal, dtype=np.float64), radius):
            return None
        polyline = np.vstack([polyline, goal])
    return polyline


def dubins_setup(grid: Grid, start, goal, turning_radius: float, keep: float, check_step: float):
    """(OMPL's SimpleSetup, its SpaceInformation) of a forward-only car in DubinsStateSpace, turning no tighter
    than `turning_radius` cells: from the start heading straight at the goal to within DUBINS_GOAL_DISTANCE
    (the space's distance) of the goal at one of DUBINS_GOAL_HEADINGS headings; a state is valid in a free
    cell keeping `keep` cells from obstacles and the map's edge (exactly), and OMPL checks the arcs and lines
    between states every `check_step`. No planner set (dubins_plan's RRT; benchmarks/drivable.py's RRT*)."""
    import math

    from ompl import base as ob
    from ompl import geometric as og

    occ, distance = grid.occupancy, grid.centre_distance
    space = ob.DubinsStateSpace(float(turning_radius), False)
    space.setBounds(_map_bounds(grid))
    setup = og.SimpleSetup(space)

    def is_valid(state) -> bool:
        return point_is_valid(occ, distance, keep, state.getX(), state.getY())

    setup.setStateValidityChecker(is_valid)
    info = setup.getSpaceInformation()
    info.setStateValidityCheckingResolution(check_step / space.getMaximumExtent())
    first = space.allocState()
    first.setX(float(start[0]))
    first.setY(float(start[1]))
    first.setYaw(math.atan2(goal[1] - start[1], goal[0] - start[0]))
    goals = ob.GoalStates(info)
    for k in range(DUBINS_GOAL_HEADINGS):
        g = space.allocState()
        g.setX(float(goal[0]))
        g.setY(float(goal[1]))
        g.setYaw(-math.pi + 2.0 * math.pi * k / DUBINS_GOAL_HEADINGS)
        goals.addState(g)
    goals.setThreshold(DUBINS_GOAL_DISTANCE)
    setup.setStartState(first)
    setup.setGoal(goals)
    return setup, info


def dubins_plan(grid: Grid, start: tuple[float, float], goal: tuple[float, float], seed: int, max_seconds: float,
                radius: float, max_iterations: int, stats: PlanStats, turning_radius: float) -> np.ndarray | None:
    """plan_once's RRT in OMPL's DubinsStateSpace (dubins_setup), turning no tighter than DUBINS_SLACK x
    `turning_radius` cells; states keep `radius` exactly, the arcs and lines between them are checked every
    CHECK_STEP (the fit's judge decides exactly). The simplified path, interpolated every DUBINS_SPACING
    cell, ends at the exact goal as plan_once's plans do. The slack leaves the fitted B-spline room: where an
    arc meets a line the curvature jumps, and a C2 curve that follows it overshoots the arc's."""
    import math

    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou

    _quiet_ompl()
    ou.RNG.setSeed(int(seed) % (2**31 - 2) + 1)
    setup, info = dubins_setup(grid, start, goal, DUBINS_SLACK * float(turning_radius), radius, CHECK_STEP)
    setup.setPlanner(og.RRT(info))  # RRT-Connect would need a single goal state
    setup.setup()
    solved = setup.getProblemDefinition()
    deadline = time.perf_counter() + max_seconds

    def stop() -> bool:
        stats.iterations += 1
        stats.guard = stats.guard or time.perf_counter() > deadline
        return solved.hasExactSolution() or stats.iterations > max_iterations or stats.guard

    setup.solve(ob.PlannerTerminationCondition(stop))
    if not setup.haveExactSolutionPath():
        return None
    path = setup.getSolutionPath()
    og.PathSimplifier(info).simplifyMax(path)
    path.interpolate(max(2, int(math.ceil(path.length() / DUBINS_SPACING))))
    polyline = np.array([[path.getState(k).getX(), path.getState(k).getY()] for k in range(path.getStateCount())])
    return _to_exact_ends(grid, polyline, start, goal, radius)


def _prm_query(grid, setup, info, start, goal, past_guard, stats, ob, og, radius) -> np.ndarray | None:
    """Grow PRM's roadmap by a fixed number of samples per round, and answer the query on it here.

    PRM.solve() looks for a solution in a second thread while the roadmap grows, so how far it grows
    depends on timing; growing by count and searching the roadmap (Dijkstra) ourselves repeats
    exactly. Rounds continue until start and goal connect, up to PRM_ROUNDS.
    """
    prm = og.PRM(info)
    setup.setPlanner(prm)
    setup.setup()
    for _ in range(PRM_ROUNDS):
        count = [0]

        def stop(count=count) -> bool:
            count[0] += 1
            stats.iterations += 1
            return count[0] > PRM_SAMPLES or past_guard()

        prm.growRoadmapPtc(ob.PlannerTerminationCondition(stop))
        polyline = _roadmap_path(grid, prm, info, start, goal, ob, radius)
        if polyline is not None or past_guard():
            return polyline
    return None


def _roadmap_path(grid, prm, info, start, goal, ob, radius) -> np.ndarray | None:
    data = ob.PlannerData(info)
    prm.getPlannerData(data)
    n = data.numVertices()
    if n == 0:
        return None
    pts = np.array([[data.getVertex(k).getState()[0], data.getVertex(k).getState()[1]] for k in range(n)])
    rows, cols, weights = [], [], []
    for k in range(n):
        for m in data.getEdges(k):
            rows.append(k)
            cols.append(m)
            weights.append(float(np.linalg.norm(pts[k] - pts[m])))
    # Start (index n) and goal (n + 1) join the roadmap through free straight links to near milestones.
    ends = np.array([start, goal], dtype=np.float64)
    for e, end in enumerate(ends):
        near = np.argsort(np.linalg.norm(pts - end, axis=1))[:30]
        for k in near:
            if _segment_free(grid, end, pts[k], radius):
                d = float(np.linalg.norm(pts[k] - end))
                rows += [n + e, k]
                cols += [k, n + e]
                weights += [d, d]
    graph = coo_matrix((weights, (rows, cols)), shape=(n + 2, n + 2)).tocsr()
    dist, pred = dijkstra(graph, indices=n, return_predecessors=True)
    if not np.isfinite(dist[n + 1]):
        return None
    order = [n + 1]
    while order[-1] != n:
        order.append(int(pred[order[-1]]))
    return np.vstack([pts, ends])[order[::-1]].copy()
