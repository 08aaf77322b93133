"""Vehicle turning limits: the exact largest curvature of a spline, [vehicle] min_turning_radius (max_curvature)
as a constraint of every stage, the default bound max(R, 0.5 cell), its units, and the exported headings."""

from __future__ import annotations

import json

import numpy as np
import pytest
from helpers import scipy_signed_curvature

from hybridplan.errors import InputError
from hybridplan.io.scenario import Scenario, with_turning_radius
from hybridplan.io.scenario_file import load_scenario, scenario_from_dict
from hybridplan.model.curves import Representation
from hybridplan.model.curves.curvature import exact_max_curvature
from hybridplan.pipeline import PipelineOptions, pipeline_options, run_pipeline, with_turning_bound
from hybridplan.refine.options import RefineOptions


def menger_curvature(path: np.ndarray) -> np.ndarray:
    """Curvature of the circle through each three consecutive points: independent of any spline formula."""
    a, b, c = path[:-2], path[1:-1], path[2:]
    area2 = np.abs((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))
    sides = np.linalg.norm(b - a, axis=1) * np.linalg.norm(c - b, axis=1) * np.linalg.norm(c - a, axis=1)
    return 2.0 * area2 / np.maximum(sides, 1e-300)


@pytest.mark.parametrize("kind", ["bspline", "ppspline"])
def test_max_curvature_matches_the_dense_path(kind):
    rep = Representation(kind, 4, (0.5, 0.5), (30.5, 0.5), 32, 32, monotone=False)
    genes = np.array([[5.0, 10.0, 12.0, 18.0, 20.0, 18.0, 26.0, 10.0], [8.0, 1.0, 14.0, 2.0, 20.0, 1.0, 26.0, 0.5]])
    for g, kappa in zip(genes, rep.max_curvature(genes)):
        assert kappa == pytest.approx(menger_curvature(rep.dense_path(g, 0.01)).max(), rel=1e-3)
    circle_like = Representation("bspline", 1, (0.0, 0.0), (2.0, 0.0), 4, 4, monotone=False)
    # One free point makes a quadratic arc through (0, 0), (1, 1) on the way to (2, 0): y = x - x^2 / 2,
    # whose curvature |y''| / (1 + y'^2)^1.5 is largest at the apex x = 1: exactly 1.
    assert circle_like.max_curvature(np.array([[1.0, 1.0]]))[0] == pytest.approx(1.0, rel=1e-9)


def with_bound(name: str, bound: float | None):
    scen = load_scenario(name)
    data = {"map": {"rows": json.loads(json.dumps(_rows(scen)))},
            "task": {"start": list(scen.start), "goal": list(scen.goal)},
            "objectives": {"safety": scen.safety},
            "representation": {"kind": scen.kind, "control_points": scen.control_points, "monotone": scen.monotone},
            "nsga2": {"pop_size": 40, "generations": 30}}
    # no bound: min_turning_radius = 0 (without a [vehicle] table the pipeline's default bound would hold)
    data["vehicle"] = {"max_curvature": bound} if bound is not None else {"min_turning_radius": 0}
    return scenario_from_dict(data, f"{name}-vehicle.toml", None)


def _rows(scen):
    from hybridplan.io.maps import occupancy_to_rows

    return occupancy_to_rows(scen.grid.occupancy)


def test_a_tight_bound_is_respected_by_every_feasible_front_path():
    bound = 0.25  # a turning radius of 4 cells
    scen = with_bound("case_b", bound)
    free = run_pipeline(with_bound("case_b", None), PipelineOptions(seed_with="rrt", seed=2))
    assert max(s.max_curvature for s in free.solutions) > bound  # the bound binds
    # the descent gets three times the short search's evaluations, so that it moves members here
    front = run_pipeline(scen, PipelineOptions(seed_with="rrt", seed=2, refinement=RefineOptions(work_share=3.0)))
    assert front.run["refinement"]["moves"] > 0
    feasible = [s for s in front.solutions if s.feasible]
    assert feasible and any(s.source == "refined" for s in feasible)
    for sol in feasible:
        assert sol.max_curvature <= bound + 1e-9
        assert menger_curvature(sol.path).max() <= bound * 1.01


def test_no_bound_changes_nothing():
    a = run_pipeline(with_bound("case_a", None), PipelineOptions(seed=4))
    b = run_pipeline(with_bound("case_a", 1e9), PipelineOptions(seed=4))
    assert np.array_equal(a.values, b.values)
    assert all(s.max_curvature is not None and s.max_curvature > 0 for s in a.solutions)


def test_bad_bounds_are_input_errors():
    with pytest.raises(InputError, match="vehicle.max_curvature"):
        scenario_from_dict({"map": {"rows": ["..."]}, "task": {"start": [0.5, 0.5], "goal": [2.5, 0.5]},
                            "vehicle": {"max_curvature": 0}}, "v.toml", None)
    with pytest.raises(InputError, match="vehicle.max_radius"):
        scenario_from_dict({"map": {"rows": ["..."]}, "task": {"start": [0.5, 0.5], "goal": [2.5, 0.5]},
                            "vehicle": {"max_radius": 3}}, "v.toml", None)


def scipy_curvature(kind: str, ctrl: np.ndarray, samples: int = 200_001) -> np.ndarray:
    """|curvature| of the clamped uniform cubic B-spline with control points `ctrl (N, 2)` at `samples`
    parameters, from scipy alone (helpers.scipy_signed_curvature)."""
    assert kind == "bspline"
    return np.abs(scipy_signed_curvature(ctrl, samples))


def test_the_exact_largest_curvature_of_known_curves():
    one = np.empty(1)
    # C(t) = (t, t^2): curvature 2 / (1 + 4 t^2)^1.5, largest at t = 0: 2
    parabola = np.array([[[[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [0.0, 0.0]]]])
    assert exact_max_curvature(parabola, one)[0] == pytest.approx(2.0, rel=1e-12)
    # the same parabola from t = -1 to 1 (C(s) = (s - 1, (s - 1)^2) on s in [0, 2], rescaled): its vertex is
    # inside the span, where no end sees it
    inner = np.array([[[[-1.0, 1.0], [2.0, -4.0], [0.0, 4.0], [0.0, 0.0]]]])
    assert exact_max_curvature(inner, one)[0] == pytest.approx(2.0, rel=1e-12)
    line = np.array([[[[0.0, 0.0], [1.0, 2.0], [0.0, 0.0], [0.0, 0.0]]]])
    assert exact_max_curvature(line, one)[0] == 0.0
    # three coincident control points: the curve stops there (zero speed) and turns back, a cusp
    rep = Representation("bspline", 5, (0.0, 0.0), (10.0, 0.0), 12, 12, monotone=False)
    cusp = np.array([[3.0, 4.0, 6.0, 6.0, 6.0, 6.0, 6.0, 6.0, 8.0, 1.0]])
    assert rep.max_curvature(cusp)[0] == np.inf


def test_the_exact_largest_curvature_bounds_scipy_s_derivatives():
    rng = np.random.default_rng(3)
    rep = Representation("bspline", 8, (0.5, 0.5), (19.5, 19.5), 20, 20, monotone=False)
    genes = rng.uniform(1.0, 19.0, size=(40, rep.n_var))
    exact = rep.max_curvature(genes)
    for g, kappa in zip(genes, exact):
        dense = scipy_curvature("bspline", rep.control_points(g[None])[0]).max()
        assert kappa >= dense * (1.0 - 1e-12)  # no sample is above the exact maximum
        if kappa < 1e3:  # away from near-cusps, whose peaks are narrower than the samples' spacing
            assert kappa <= dense * (1.0 + 1e-4)


def small_clutter(task: dict | None = None, representation: dict | None = None, **vehicle) -> Scenario:
    rng = np.random.default_rng(11)
    occ = rng.random((24, 24)) < 0.16
    occ[:2, :2] = occ[-2:, -2:] = False
    rows = ["".join("@" if v else "." for v in row) for row in occ[::-1]]
    data = {"name": "clutter-24", "map": {"rows": rows},
            "task": {"start": [0.5, 0.5], "goal": [23.5, 23.5], **(task or {})},
            "nsga2": {"pop_size": 40, "generations": 40}}
    if representation:
        data["representation"] = representation
    if vehicle:
        data["vehicle"] = vehicle
    return scenario_from_dict(data, "clutter-24.toml", None)


@pytest.fixture(scope="module")
def default_front():
    scen = small_clutter()
    if not scen.grid.connected(scen.start, scen.goal):
        pytest.fail("the test map must connect start and goal")
    return run_pipeline(scen, pipeline_options(seed=1))


def test_a_default_front_has_no_cusp_and_turns_no_tighter_than_half_a_cell(default_front):
    vehicle = default_front.scenario["vehicle"]
    assert vehicle["min_turning_radius"] == 0.5 and vehicle["max_curvature"] == 2.0
    assert vehicle["turning_source"].startswith("the default")
    feasible = [s for s in default_front.solutions if s.feasible]
    assert len(feasible) >= 10
    for sol in feasible:
        kappa = scipy_curvature(default_front.scenario["representation"]["kind"], sol.control_points)
        assert np.all(np.isfinite(kappa)) and kappa.max() <= 2.0 * (1.0 + 1e-9)
        assert sol.max_curvature <= 2.0 and sol.max_curvature >= kappa.max() * (1.0 - 1e-9)


def test_exported_headings_change_by_at_most_the_bound(default_front):
    from hybridplan.io.export import poses

    step = 0.1  # poses 0.1 cell apart along the curve (the last pair closer)
    for sol, (_, yaw) in zip(default_front.solutions, poses(default_front, step)):
        turn = np.abs(np.angle(np.exp(1j * np.diff(yaw))))
        # |d yaw| = |integral of the curvature along the arc| <= the path's largest curvature (at most the
        # bound, 2 per cell) x the arc between poses
        assert len(turn) > 100 and sol.max_curvature <= 2.0
        assert np.all(turn <= sol.max_curvature * step * (1.0 + 1e-3))


def test_the_paper_s_method_keeps_no_bound_unless_the_scenario_sets_one():
    paper = run_pipeline(load_scenario("case_a"), pipeline_options("paper", seed=1, pop_size=20, generations=5))
    assert paper.scenario["max_curvature"] is None and paper.scenario["vehicle"]["min_turning_radius"] == 0.0
    bounded = run_pipeline(small_clutter(min_turning_radius=2.0),
                           pipeline_options("paper", seed=1, pop_size=20, generations=5))
    assert bounded.scenario["vehicle"]["max_curvature"] == 0.5


def test_turning_radius_units_on_a_ros_map(tmp_path, test_data):
    from helpers import turtlebot3_scenario

    text = turtlebot3_scenario(tmp_path, test_data).read_text()
    metres = tmp_path / "metres.toml"
    metres.write_text(text.replace("radius = 0.105", "radius = 0.105\nmin_turning_radius = 0.25"))
    scen = load_scenario(str(metres))
    assert scen.turning_radius == pytest.approx(0.25 / 0.05) and scen.max_curvature == pytest.approx(0.2)
    inverse = tmp_path / "inverse.toml"
    inverse.write_text(text.replace("radius = 0.105", "radius = 0.105\nmax_curvature = 4.0"))  # per metre
    assert load_scenario(str(inverse)).turning_radius == pytest.approx(0.25 / 0.05)
    both = tmp_path / "both.toml"
    both.write_text(text.replace("radius = 0.105", "radius = 0.105\nmax_curvature = 4.0\nmin_turning_radius = 0.25"))
    with pytest.raises(InputError, match="min_turning_radius.*max_curvature"):
        load_scenario(str(both))
    # the default on this map: R = 0.105 m is 2.1 cells, more than half a cell
    plain = tmp_path / "plain.toml"
    plain.write_text(text)
    assert with_turning_bound(load_scenario(str(plain)), True).turning_radius == pytest.approx(2.1)
    flag = with_turning_radius(load_scenario(str(plain)), 0.5)  # --turning-radius 0.5 (metres here)
    assert with_turning_bound(flag, True).max_curvature == pytest.approx(0.1)


def test_a_burger_that_turns_no_tighter_than_a_quarter_metre(tmp_path, test_data):
    """The TurtleBot3 world (0.05 m a cell), R = 0.105 m, min_turning_radius = 0.25 m: at least 20 feasible
    paths, each with curvature at most 4 per metre (scipy's derivatives) and keeping R."""
    from helpers import turtlebot3_scenario

    text = turtlebot3_scenario(tmp_path, test_data).read_text()
    bounded = tmp_path / "bounded.toml"
    bounded.write_text(text.replace("radius = 0.105", "radius = 0.105\nmin_turning_radius = 0.25"))
    front = run_pipeline(load_scenario(str(bounded)), pipeline_options(seed=1))
    assert front.scenario["vehicle"]["max_curvature_m"] == pytest.approx(4.0)
    feasible = [s for s in front.solutions if s.feasible]
    assert len(feasible) >= 20
    for sol in feasible:
        per_metre = scipy_curvature("bspline", sol.control_points).max() / 0.05
        assert per_metre <= 4.0 * (1.0 + 1e-9)
        assert sol.clearance >= 0.105 / 0.05


def test_paths_leave_and_arrive_along_the_task_s_headings():
    from scipy.interpolate import BSpline

    from hybridplan.io.export import poses

    north, east = np.pi / 2, 0.0
    front = run_pipeline(small_clutter({"start_yaw": north, "goal_yaw": east}), pipeline_options(seed=1))
    assert front.scenario["start_yaw"] == north and front.scenario["goal_yaw"] == east
    feasible = [s for s in front.solutions if s.feasible]
    assert len(feasible) >= 5
    for sol in feasible:  # the tangents by scipy's derivatives at the two ends, and the bound held
        n = len(sol.control_points)
        knots = np.concatenate([np.zeros(3), np.linspace(0.0, 1.0, n - 2), np.ones(3)])
        d1 = BSpline(knots, sol.control_points, 3).derivative(1)(np.array([0.0, 1.0]))
        assert np.arctan2(d1[0, 1], d1[0, 0]) == pytest.approx(north, abs=1e-9)
        assert np.arctan2(d1[1, 1], d1[1, 0]) == pytest.approx(east, abs=1e-9)
        assert scipy_curvature("bspline", sol.control_points).max() <= 2.0 * (1.0 + 1e-9)
    for _, yaw in poses(front, None):
        assert yaw[0] == north and yaw[-1] == east


def test_bad_headings_are_input_errors():
    with pytest.raises(InputError, match="task.start_yaw"):
        small_clutter({"start_yaw": "north"})
    with pytest.raises(InputError, match="task.goal_yaw.*bspline"):
        small_clutter({"goal_yaw": 0.5}, {"kind": "ppspline"})
    with pytest.raises(InputError, match="control_points >= 2"):
        small_clutter({"start_yaw": 0.5, "goal_yaw": 0.5}, {"control_points": 1})


def test_a_wide_turn_seeds_from_ompl_s_dubins_plans(tmp_path, test_data, monkeypatch):
    """At 0.5 m (10 cells) on the TurtleBot3 world, without the smoothed fits (which fit its plane plans within
    that bound: the next test), with the refits aimed as under a narrow bound (0.9 of it; the wide turn's
    0.8 fits one too) and the limit's paths turning round corners at their levels (its turning graph's fit
    within the bound: checked at the end), no plan fits within the bound: the seeding plans again in OMPL's
    DubinsStateSpace, whose plans turn no tighter than 1.25 x the bound, and the front is feasible."""
    from helpers import turtlebot3_scenario

    from hybridplan import pipeline
    from hybridplan.seeding import stage
    from hybridplan.seeding.planners import DUBINS_SLACK, plan_once

    monkeypatch.setattr(stage, "SMOOTHING_SCALES", ())
    monkeypatch.setattr(stage, "WIDE_TURN_AIM", stage.CURVATURE_AIM)
    turn_margin = pipeline.LIMIT_TURN_MARGIN
    monkeypatch.setattr(pipeline, "LIMIT_TURN_MARGIN", 0.0)

    text = turtlebot3_scenario(tmp_path, test_data).read_text()
    wide = tmp_path / "wide.toml"
    wide.write_text(text.replace("radius = 0.105", "radius = 0.105\nmin_turning_radius = 0.5"))
    scen = load_scenario(str(wide))
    plan = plan_once(scen.grid, scen.start, scen.goal, "rrt", 7, radius=scen.radius, turning_radius=10.0)
    assert plan is not None
    # three points of a Dubins arc lie on its circle (curvature 1 / (1.25 x 10)); of a line, none; the last
    # point is the exact goal, joined by a straight segment
    assert menger_curvature(plan[:-1]).max() <= 1.0 / (DUBINS_SLACK * 10.0) * (1.0 + 1e-6)
    front = run_pipeline(scen, pipeline_options(seed=1))
    dubins = front.run["seeding"]["dubins"]
    assert dubins["why"] == "no seed turned within the bound" and dubins["feasible"] >= 1
    feasible = [s for s in front.solutions if s.feasible]
    assert len(feasible) >= 5
    for sol in feasible:
        assert scipy_curvature("bspline", sol.control_points).max() / 0.05 <= 2.0 * (1.0 + 1e-9)
    # the limit's turning paths (circles just over the bound) fit within it: no fallback is needed
    monkeypatch.setattr(pipeline, "LIMIT_TURN_MARGIN", turn_margin)
    front = run_pipeline(scen, pipeline_options(seed=1))
    limit = front.run["seeding"]["limit"]
    assert limit["turning_radius"] > 10.0 and limit["feasible"] >= 1 and front.run["seeding"]["dubins"] is None
    feasible = [s for s in front.solutions if s.feasible]
    assert len(feasible) >= 5
    for sol in feasible:
        assert scipy_curvature("bspline", sol.control_points).max() / 0.05 <= 2.0 * (1.0 + 1e-9)


def test_a_grid_plan_smoothed_to_a_wide_turn_fits_within_it_without_a_refit():
    """A lattice-like plan with a right-angle corner in an L-shaped hall, and a turning radius of 3 cells: its
    plain fit follows the corner too tightly; the fit of the plan smoothed to the radius turns within the bound
    (scipy's derivatives of the control points), clears the walls and keeps the plan's class, with no hinged
    refit (retries 0)."""
    from hybridplan.seeding.homotopy import representative_points, signature
    from hybridplan.seeding.stage import ClassPath, fit_seed, polyline_length

    occ = np.zeros((30, 30), dtype=bool)
    occ[8:30, 8:30] = True  # the hall: the bottom 8 rows and the left 8 columns
    rows = ["".join("@" if c else "." for c in row) for row in occ[::-1]]
    data = {"map": {"rows": rows}, "task": {"start": [28.5, 4.0], "goal": [4.0, 28.5]},
            "representation": {"monotone": False, "control_points": 16}, "vehicle": {"min_turning_radius": 3.0}}
    scen = scenario_from_dict(data, "hall", None)
    rep, model = scen.representation(), scen.objective_model()
    plan = np.array([[28.5, 4.0], [4.0, 4.0], [4.0, 28.5]])  # the grid plan's corner
    centres = representative_points(scen.grid)
    plain = rep.fit(plan)
    assert rep.max_curvature(plain[None])[0] > 1.0 / 3.0
    seed = fit_seed(rep, model, scen.grid, ClassPath(signature(plan, centres), plan, polyline_length(plan)), centres)
    assert seed.feasible and seed.same_class and seed.retries == 0
    ctrl = rep.control_points(seed.genes[None])[0]
    assert scipy_curvature("bspline", ctrl).max() <= 1.0 / 3.0
