"""The planners: the paper's scenarios, escapes from a local minimum, unreachable goals, bad input, the time index."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from ecas_mj.cli import main
from ecas_mj.planning import make_planner
from ecas_mj.planning.base import check_inputs, plan_straight, timed_clearance
from ecas_mj.planning.descent import APFConfig, plan_paper
from ecas_mj.planning.evaluate import plan_scenario
from ecas_mj.planning.base import predicted_positions
from ecas_mj.planning.temporal import (TemporalConfig, TimedPedestrians, plan_temporal,
                                       remove_loops, walk_gradient)
from ecas_mj import geometry
from ecas_mj.planning import potential
from ecas_mj.data import DT, PRED_LEN
from ecas_mj.scenarios import get_scenario

PLANNERS = {"paper": plan_paper, "temporal": plan_temporal}
WIDE = np.array([[0.0, 0.0], [30.0, 0.0], [30.0, 10.0], [0.0, 10.0]])  # m
NOBODY = np.zeros((0, 12, 2))


def _check_path(path: np.ndarray, start, goal, bounds, reached: bool, max_step: float = 1.0) -> None:
    assert np.isfinite(path).all()
    np.testing.assert_allclose(path[0], start, atol=1e-9)
    if reached:
        np.testing.assert_allclose(path[-1], goal, atol=1e-9)
    steps = np.hypot(*np.diff(path, axis=0).T)
    assert steps.max() <= max_step + 1e-9
    normals, offsets = geometry.halfplanes(geometry.convex_polygon(bounds))
    assert geometry.inside(path, normals, offsets, -1e-9).all()


@pytest.mark.parametrize("scenario", ["parallel", "crossing"])
@pytest.mark.parametrize("planner", ["paper", "temporal"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_both_planners_reach_the_goal_in_the_paper_scenarios(scenario, planner, seed):
    sc = get_scenario(scenario)
    result, summary = plan_scenario(sc, planner, seed)
    assert result.reached_goal
    _check_path(result.path, sc.start, sc.goal, sc.bounds, True)
    assert summary["min_clearance_m"] is not None and summary["path_length_m"] < 3 * summary["straight_distance_m"]


@pytest.mark.parametrize("scenario", ["parallel", "crossing"])
def test_the_paper_scenarios_are_real_tests_and_the_time_aware_plan_keeps_clear(scenario):
    sc = get_scenario(scenario)
    _, straight = plan_scenario(sc, "straight")
    assert straight["min_clearance_m"] < 0.5  # riding straight runs into a pedestrian
    _, temporal = plan_scenario(sc, "temporal")
    assert temporal["min_clearance_m"] > 0.8
    assert temporal["path_length_m"] < 1.1 * temporal["straight_distance_m"]


def _cup() -> np.ndarray:
    """A concave arc of static points facing the start, centred on the straight line: pure
    descent into it stops at its bottom, a local minimum."""
    t = np.linspace(-1.2, 1.2, 25)
    return np.column_stack([14.0 + 1.5 * np.cos(t), 5.0 + 1.5 * np.sin(t)])


@pytest.mark.parametrize("seed", range(5))
def test_paper_planner_escapes_a_constructed_local_minimum_by_perturbation(seed):
    start, goal, cup = np.array([3.0, 5.0]), np.array([27.0, 5.0]), _cup()
    result = plan_paper(start, goal, NOBODY, WIDE, cup, rng=np.random.default_rng(seed))
    assert result.reached_goal
    assert result.escapes >= 1
    # the first indirect point is the cup's minimum: on the line, just inside the arc's mouth
    first = result.indirect_points[0]
    assert 12.5 < first[0] < 14.5 and abs(first[1] - 5.0) < 0.3
    _check_path(result.path, start, goal, WIDE, True)
    assert np.hypot(*(result.path[:, None] - cup[None]).transpose(2, 0, 1)).min() >= 0.3 - 1e-9
    # without the perturbation there is no way out: the walk alone ends in the cup
    stuck = plan_paper(start, goal, NOBODY, WIDE, cup, APFConfig(escape_min_m=1e-3, escape_max_m=1e-3, escape_limit_m=1e-3,
                                                                max_iterations=400), np.random.default_rng(seed))
    assert not stuck.reached_goal and stuck.path[-1][0] < 14.5


@pytest.mark.parametrize("planner", ["paper", "temporal"])
def test_an_unreachable_goal_ends_at_the_iteration_limit_with_the_best_path(planner):
    wall = np.column_stack([np.full(51, 15.0), np.linspace(0.0, 10.0, 51)])  # across the whole width
    start, goal = np.array([3.0, 5.0]), np.array([27.0, 5.0])
    cfg = (APFConfig if planner == "paper" else TemporalConfig)(max_iterations=300)
    result = PLANNERS[planner](start, goal, NOBODY, WIDE, wall, cfg, np.random.default_rng(0))
    assert not result.reached_goal
    assert result.iterations == 300
    _check_path(result.path, start, goal, WIDE, False)
    assert result.path[:, 0].max() < 15.0 - 0.3  # never through the wall
    to_goal = np.hypot(*(result.path - goal).T)
    assert to_goal[-1] == pytest.approx(to_goal.min(), abs=0.05)  # it ends where it got closest
    assert to_goal[-1] < 13.0


@pytest.mark.parametrize("planner", ["straight", "paper", "temporal"])
def test_bad_input_is_a_clear_error(planner):
    plan = make_planner(planner)
    start, goal = np.array([3.0, 5.0]), np.array([27.0, 5.0])
    pred = np.tile(np.array([[10.0, 5.0]]), (2, 12, 1))
    with pytest.raises(ValueError, match=r"start \[-1.0, 5.0\] m is outside the drivable area"):
        plan(np.array([-1.0, 5.0]), goal, pred, WIDE)
    with pytest.raises(ValueError, match="goal .* outside the drivable area"):
        plan(start, np.array([27.0, 11.0]), pred, WIDE)
    with pytest.raises(ValueError, match="goal must be finite"):
        plan(start, np.array([np.nan, 1.0]), pred, WIDE)
    bad = pred.copy()
    bad[1, 4:6] = np.nan
    with pytest.raises(ValueError, match=r"prediction\[1\] is NaN at steps \[4, 5\] of 12 only"):
        plan(start, goal, bad, WIDE)
    with pytest.raises(ValueError, match=r"shape \(N pedestrians, T >= 1 steps, 2\), got \(2, 12, 3\)"):
        plan(start, goal, np.zeros((2, 12, 3)), WIDE)
    inf = pred.copy()
    inf[0, 3, 0] = np.inf
    with pytest.raises(ValueError, match=r"prediction\[0\] step 3 is infinite"):
        plan(start, goal, inf, WIDE)
    with pytest.raises(ValueError, match="not convex"):
        plan(start, goal, pred, np.array([[0, 0], [30, 0], [15, 2], [30, 10], [0, 10]], dtype=float))
    if planner != "straight":
        with pytest.raises(ValueError, match=r"goal \[27.0, 5.0\] m lies inside static obstacle 1"):
            plan(start, goal, pred, WIDE, np.array([[20.0, 5.0], [27.1, 5.0]]))


def test_a_grid_too_large_for_memory_is_refused_before_allocation():
    huge = np.array([[0.0, 0.0], [10_000.0, 0.0], [10_000.0, 10_000.0], [0.0, 10_000.0]])
    with pytest.raises(ValueError, match=r"potential grid of 100001 x 100001 cells .* MiB, above the limit"):
        plan_paper(np.array([1.0, 1.0]), np.array([50.0, 50.0]), NOBODY, huge)
    with pytest.raises(ValueError, match="above the limit max_grid_bytes = 1 MiB"):
        plan_paper(np.array([3.0, 5.0]), np.array([27.0, 5.0]), NOBODY, WIDE, config=APFConfig(max_grid_bytes=2**20))


@pytest.mark.parametrize("planner", ["paper", "temporal"])
def test_a_missing_pedestrian_is_ignored_and_the_seed_fixes_the_plan(planner):
    sc = get_scenario("crossing")
    pred = sc.prediction(0.0, PRED_LEN, DT)
    with_gap = np.concatenate([pred[:3], np.full((1, 12, 2), np.nan), pred[3:]])
    plan = PLANNERS[planner]
    a = plan(sc.start, sc.goal, pred, sc.bounds, rng=np.random.default_rng(7), speed=sc.speed)
    b = plan(sc.start, sc.goal, with_gap, sc.bounds, rng=np.random.default_rng(7), speed=sc.speed)
    np.testing.assert_allclose(a.path, b.path, atol=1e-12)
    assert (a.escapes, a.iterations) == (b.escapes, b.iterations)


def test_the_time_aware_planner_rides_through_where_a_pedestrian_has_already_been():
    """One pedestrian crosses the whole way early: the paper's field walls the sidewalk along
    the trail; the time-aware one knows the pedestrian is gone when the scooter arrives."""
    times = 0.4 * np.arange(1, 13)
    pred = np.column_stack([np.full(12, 9.0), 10.0 - 2.0 * times])[None]  # x = 9 m, from y = 9.2 down, 2 m/s
    start, goal = np.array([3.0, 5.0]), np.array([27.0, 5.0])
    speed = 1.5  # m/s: the scooter gets to x = 9 m after 4 s, when the pedestrian is at y = 2 m
    temporal = plan_temporal(start, goal, pred, WIDE, speed=speed)
    paper = plan_paper(start, goal, pred, WIDE)
    assert temporal.reached_goal

    def positions(t):
        return predicted_positions(pred, t, 0.4)[:, :, :].transpose(1, 0, 2)

    assert timed_clearance(temporal.path, speed, positions) > 1.5
    straightness = np.hypot(*np.diff(temporal.path, axis=0).T).sum() / 24.0
    assert straightness < 1.02
    # the paper's planner treats the whole trail as a wall: stuck in front of it, it wanders
    assert paper.escapes >= 1
    assert np.hypot(*np.diff(paper.path, axis=0).T).sum() > 1.5 * straightness * 24.0


def test_predicted_positions_interpolate_and_extrapolate_in_time():
    pred = np.stack([0.4 * np.arange(1, 13), np.zeros(12)], axis=1)[None] * np.array([2.0, 1.0])  # x = 2 t
    t = np.array([0.0, 0.2, 1.0, 4.8, 6.0])
    np.testing.assert_allclose(predicted_positions(pred, t, 0.4)[0, :, 0], 2 * t, atol=1e-12)


def test_walk_gradient_is_the_gradient_of_the_time_indexed_potential():
    sc = get_scenario("crossing")
    cfg = TemporalConfig()
    static = np.array([[8.0, 6.0], [8.3, 6.2]])
    inp = check_inputs(sc.start, sc.goal, sc.prediction(0.0, PRED_LEN, DT), sc.bounds, static, cfg.static_obstacle_radius_m)
    peds = TimedPedestrians(inp.prediction, cfg, 20.0)
    grad = walk_gradient(inp, peds, cfg, sc.speed)

    def u(q, s):
        q = np.asarray(q)[None]
        val = potential.attractive_potential(q, inp.goal, cfg.attractive_gain)
        val = val + potential.boundary_potential(q, inp.normals, inp.offsets, cfg.boundary_gain,
                                                 cfg.boundary_alpha_m, cfg.boundary_influence_m)
        for d in (peds.nearest(q, np.array([s / sc.speed]))[0], np.hypot(*(static - q[0]).T).min(keepdims=True)):
            val = val + potential.obstacle_potential(d, cfg.obstacle_gain, cfg.influence_radius_m, cfg.min_distance_m)
        return float(val[0])

    h = 1e-6
    for x, y, s in ((10.9, 4.3, 7.0), (7.6, 5.5, 5.0), (12.0, 0.6, 9.0), (5.0, 4.0, 3.0)):
        g = grad(x, y, s)
        fd = ((u([x + h, y], s) - u([x - h, y], s)) / (2 * h), (u([x, y + h], s) - u([x, y - h], s)) / (2 * h))
        np.testing.assert_allclose(g, fd, rtol=1e-4, atol=1e-5)


def test_remove_loops_cuts_a_self_intersection():
    path = np.array([[0, 0], [4, 0], [4, 2], [2, 2], [2, -1], [2, -2], [6, -2]], dtype=float)
    out = remove_loops(path)
    np.testing.assert_allclose(out, [[0, 0], [2, 0], [2, -1], [2, -2], [6, -2]], atol=1e-12)
    np.testing.assert_allclose(remove_loops(path[:3]), path[:3])


def test_straight_planner_and_registry():
    path = plan_straight(np.array([1.0, 1.0]), np.array([4.0, 5.0]), NOBODY, WIDE).path
    np.testing.assert_allclose(path[[0, -1]], [[1, 1], [4, 5]], atol=1e-12)
    assert np.hypot(*np.diff(path, axis=0).T).max() <= 0.25 + 1e-12
    assert make_planner("temporal").name == "temporal"
    with pytest.raises(ValueError, match="unknown planner 'astar'"):
        make_planner("astar")


def test_cli_plan_writes_json_and_plot(tmp_path):
    out, png = tmp_path / "plan.json", tmp_path / "plan.png"
    assert main(["plan", "--scenario", "crossing", "--planner", "temporal", "--seed", "3", "--json", str(out), "--plot", str(png)]) == 0
    data = json.loads(out.read_text())
    assert {"path", "reached_goal", "iterations", "escapes", "min_clearance_m", "plan_time_ms"} <= set(data)
    assert data["reached_goal"] and len(data["path"][0]) == 2 and data["min_clearance_m"] > 0.8
    import matplotlib.image as mpimg

    img = mpimg.imread(png)
    assert img.shape[0] > 400 and img.shape[1] > 800 and img[..., :3].std() > 0.05  # not blank


def test_cli_plan_bad_scenario_file_is_one_clear_line(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"bounds": {"x": [0, 10], "y": [0, 4]}, "start": [1, 2], "goal": [9, 2], "speed": 3.0,
                               "pedestrians": [[[0, 5, 1], [0.4, "x", 1]]]}))
    proc = subprocess.run([sys.executable, "-m", "ecas_mj.cli", "plan", "--scenario-file", str(bad)],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert f"{bad}: field 'pedestrians[0][1]': expected a finite number, got 'x'" in proc.stderr
    assert "Traceback" not in proc.stderr


# --- the social-force baseline (planning.social_force) -------------------------------------------------------

from ecas_mj.planning.social_force import SocialForceConfig, plan_social_force  # noqa: E402
from ecas_mj.types import FOOTPRINT_RADIUS_M, PEDESTRIAN_RADIUS  # noqa: E402


def test_social_force_planner_reaches_the_goal_straight_when_nobody_is_there():
    start, goal = np.array([2.0, 5.0]), np.array([20.0, 5.0])
    result = plan_social_force(start, goal, NOBODY, WIDE, speed=3.0)
    _check_path(result.path, start, goal, WIDE, reached=True, max_step=SocialForceConfig().max_step_m)
    assert np.abs(result.path[:, 1] - 5.0).max() < 0.05  # the area's edges (5 m away) hardly push
    assert len(result.info["speed_mps"]) == len(result.path)
    np.testing.assert_allclose(result.info["speed_mps"], 3.0, atol=0.05)


@pytest.mark.parametrize("walking", [(0.0, 0.0), (-1.2, 0.0)], ids=["standing", "head-on"])
def test_social_force_planner_goes_round_a_pedestrian_on_the_straight_line(walking):
    """A pedestrian standing on the line (or walking at the scooter along it): the scooter's walk in the model
    passes them with its body clear of theirs at the time it passes."""
    start, goal = np.array([2.0, 5.0]), np.array([20.0, 5.0])
    v = np.array(walking)
    pred = (np.array([9.0, 5.05]) + np.arange(1, PRED_LEN + 1)[:, None] * DT * v)[None]
    result = plan_social_force(start, goal, pred, WIDE, speed=3.0)
    path, speed = result.path, result.info["speed_mps"]
    _check_path(path, start, goal, WIDE, reached=True, max_step=SocialForceConfig().max_step_m)
    t = np.r_[0.0, np.cumsum(np.hypot(*np.diff(path, axis=0).T) / np.maximum(speed[1:], 0.1))]
    ped = predicted_positions(pred, t, DT)[0]
    passing = np.hypot(*(path - ped).T).min()
    assert passing > FOOTPRINT_RADIUS_M + PEDESTRIAN_RADIUS + 0.1, passing
    assert np.abs(path[:, 1] - 5.0).max() > 0.5  # round them, not through
    weak = plan_social_force(start, goal, pred, WIDE, None, SocialForceConfig(social_factor=0.0), speed=3.0)
    assert np.abs(weak.path[:, 1] - 5.0).max() < 0.05  # (it is the social force that does it)


def test_social_force_planner_is_registered_and_runs_in_the_planning_stage():
    planner = make_planner("social-force")
    assert isinstance(planner.config, SocialForceConfig)
    result = planner([2.0, 5.0], [20.0, 5.0], NOBODY, WIDE, speed=2.0)
    assert result.reached_goal and result.plan_time_ms > 0
