"""The timed speed plan along a path: yields to a crossing pedestrian, waits, goes first, picks a clear path."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from ecas_mj.planning.reference import ReferenceConfig, blend_heading, build_reference_plan, choose_reference
from ecas_mj.planning.speed import SpeedPlanConfig, plan_speed, profile_on_path

DT = 0.4  # s between predicted steps
STEPS = (np.arange(12) + 1) * DT


def straight(length=15.0, n=61):
    xy = np.column_stack([np.linspace(0.0, length, n), np.zeros(n)])
    return xy, xy[:, 0].copy()


def crossing(x, t_cross, speed=1.3):
    """One pedestrian walking +y across the line y = 0 at x, crossing it at t_cross."""
    return np.stack([np.column_stack([np.full(12, x), speed * (STEPS - t_cross)])])


def test_empty_path_rides_at_the_reference_speed():
    xy, s = straight()
    plan = plan_speed(xy, s, np.full(s.size, 3.0), np.zeros((0, 12, 2)), 3.0, 3.0)
    np.testing.assert_allclose(plan.v, 3.0)
    assert not plan.forbidden and math.isinf(plan.min_clearance_m)
    from_rest = plan_speed(xy, s, np.full(s.size, 3.0), np.zeros((0, 12, 2)), 0.0, 3.0)
    assert from_rest.v[0] == 0.0 and from_rest.v[-1] == pytest.approx(3.0)
    assert np.all(np.diff(from_rest.v) <= 1.0 * 0.25 + 1e-9)  # at most 1 m/s^2


def test_yields_to_a_pedestrian_crossing_ahead():
    xy, s = straight()
    # at 3 m/s the scooter would be at x = 6 at t = 2 s, exactly when the pedestrian crosses there
    pred = crossing(6.0, 2.0)
    plan = plan_speed(xy, s, np.full(s.size, 3.0), pred, 3.0, 3.0)
    cfg = SpeedPlanConfig()
    assert not plan.forbidden
    assert plan.min_clearance_m >= cfg.hard_clearance_m
    assert plan.v.min() < 2.0  # it slowed down ...
    assert plan.v[-1] == pytest.approx(3.0)  # ... and rides on once the pedestrian has passed
    # the constant-speed ride would have hit them
    t = plan.t
    p = np.column_stack([np.full(t.size, 6.0), 1.3 * (t - 2.0)])
    scooter = np.column_stack([3.0 * t + 0.435, np.zeros(t.size)])
    assert np.hypot(*(p - scooter).T).min() < 0.5


def test_waits_for_a_slow_crossing_and_then_goes():
    xy, s = straight()
    pred = crossing(3.0, 2.0, speed=0.6)  # a slow pedestrian takes about 4 s to cross 2.4 m
    plan = plan_speed(xy, s, np.full(s.size, 3.0), pred, 0.0, 3.0)
    assert not plan.forbidden
    assert plan.s[np.searchsorted(plan.t, 4.0)] < 3.0 - 0.8  # still short of the crossing at 4 s
    assert plan.s[-1] > 3.0  # past it at the end of the horizon


def test_goes_first_when_there_is_time():
    xy, s = straight()
    pred = crossing(9.0, 5.0)  # the scooter is past x = 9 well before t = 5 s at 3 m/s
    plan = plan_speed(xy, s, np.full(s.size, 3.0), pred, 3.0, 3.0)
    np.testing.assert_allclose(plan.v, 3.0)


def test_puts_off_a_conflict_it_cannot_avoid():
    """Someone walks head-on along the path from 9 m: on this path every plan meets them. Counting
    every forbidden stage alike, riding through at speed is cheapest (fewest stages); weighing a
    conflict soon above one later, the plan brakes to a stop (a re-plan may find a way round)."""
    xy, s = straight()
    pred = np.stack([np.column_stack([9.0 - 1.3 * STEPS, np.zeros(12)])])
    # the decay alone (no depth weight: how deep a stage is inside does not count)
    flat = plan_speed(xy, s, np.full(s.size, 3.0), pred, 3.0, 3.0,
                      SpeedPlanConfig(forbidden_decay_s=math.inf, forbidden_depth_weight=0.0))
    decayed = plan_speed(xy, s, np.full(s.size, 3.0), pred, 3.0, 3.0, SpeedPlanConfig(forbidden_depth_weight=0.0))
    assert flat.forbidden and decayed.forbidden
    assert flat.v.min() > 2.0  # on into them at speed
    assert decayed.v[:8].min() == 0.0  # stopped within 2 s
    assert decayed.min_clearance_m > flat.min_clearance_m
    # the defaults (decay and depth weight) brake to a stop too
    default = plan_speed(xy, s, np.full(s.size, 3.0), pred, 3.0, 3.0)
    assert default.forbidden and default.v[:8].min() == 0.0


def test_with_pedestrians_who_do_not_walk_into_it_the_plan_stops_and_is_clear():
    """The same head-on walker: with ``standing_is_safe`` (pedestrians who wait rather than walk into a
    scooter at rest, RunConfig.yielding) the plan comes to rest before they arrive and stays, and a
    plan at rest is not forbidden; from rest it stays there."""
    xy, s = straight()
    cap = np.full(s.size, 3.0)
    cfg = SpeedPlanConfig(standing_is_safe=True)
    for x0 in (3.0, 4.0):
        pred = np.stack([np.column_stack([x0 - 1.3 * STEPS, np.zeros(12)])])
        for v0 in (0.0, 0.5, 1.0):
            plan = plan_speed(xy, s, cap, pred, v0, 3.0, cfg)
            assert not plan.forbidden and plan.v[4:12].max() == 0.0  # at rest within 1 s, and stays
            assert plan.min_clearance_m >= cfg.hard_clearance_m  # what it passes while moving
            assert plan_speed(xy, s, cap, pred, v0, 3.0).forbidden  # as a pure replay sees it


def test_how_deep_a_forbidden_pass_goes_counts_with_a_depth_weight():
    """A pedestrian walking head-on 0.3 m or 0.8 m beside the path: every plan meets them closer than
    the forbidden 0.95 m. Counting only whether a stage is forbidden, the close pass costs a little more (for a few
    more forbidden stages); with a depth weight it costs clearly more, so a choice among plans that cannot keep clear takes
    the one that keeps furthest off."""
    xy, s = straight()
    cap = np.full(s.size, 3.0)
    cost = {}
    for w in (0.0, 3.0):
        cfg = SpeedPlanConfig(forbidden_depth_weight=w)
        for gap in (0.3, 0.8):
            pred = np.stack([np.column_stack([9.0 - 1.3 * STEPS, np.full(12, gap)])])
            plan = plan_speed(xy, s, cap, pred, 3.0, 3.0, cfg)
            assert plan.forbidden
            cost[w, gap] = plan.cost
    flat, deep = cost[0.0, 0.3] / cost[0.0, 0.8], cost[3.0, 0.3] / cost[3.0, 0.8]
    assert deep > flat + 0.4  # measured: 1.87 against 1.27


def test_profile_on_path_times_match_the_plan():
    xy, s = straight()
    plan = plan_speed(xy, s, np.full(s.size, 3.0), crossing(3.0, 2.5, speed=0.5), 0.0, 3.0)
    v, t = profile_on_path(plan, s, np.full(s.size, 3.0), 1.0, 2.0)
    assert np.all(np.diff(t) > 0) and t[0] == 0.0
    # where the plan moves, a point's time is when the plan passes it (a wait: when it moves on)
    for k in range(1, plan.t.size - 1):
        if plan.v[k - 1] > 0.3 and plan.v[k] > 0.3 and 0.5 < plan.s[k] < s[-1]:
            assert np.interp(plan.s[k], s, t) == pytest.approx(plan.t[k], abs=0.1)
    assert (v >= 0).all() and (v <= 3.0 + 1e-9).all()


def test_curve_cap_is_respected():
    xy, s = straight()
    cap = np.where((s > 4) & (s < 8), 1.5, 3.0)
    plan = plan_speed(xy, s, cap, np.zeros((0, 12, 2)), 3.0, 3.0)
    inside = (plan.s > 4.2) & (plan.s < 7.8)
    assert inside.any() and (plan.v[inside] <= 1.5 + 1e-9).all()


def test_choose_reference_takes_the_clear_detour():
    # a pedestrian stands on the straight line at x = 6; a detour 2 m to the side is clear
    straight_path = np.array([[0.0, 0.0], [12.0, 0.0]])
    u = np.linspace(0.0, 1.0, 49)
    detour = np.column_stack([12.0 * u, 2.0 * np.sin(np.pi * u)])
    standing = np.tile(np.array([6.0, 0.0]), (1, 12, 1))
    cfg = ReferenceConfig(speed_mode="timed", stop_at_goal=False)
    ref, plan, chosen = choose_reference([straight_path, detour], 3.0, standing, cfg, start_speed=3.0)
    assert chosen == 1 and not plan.forbidden
    alone, alone_plan = build_reference_plan(straight_path, 3.0, standing, cfg, start_speed=3.0)
    assert alone_plan.v[-1] == 0.0  # it stops short of the pedestrian and waits
    assert alone.xy.shape == (49 + 2, 2)  # evenly spaced, and the wait's two points
    with pytest.raises(ValueError, match="no candidate"):
        choose_reference([], 3.0, standing, cfg, 3.0)


def test_blend_heading_leaves_along_the_heading_and_rejoins():
    path = np.column_stack([np.linspace(0, 10, 41), np.zeros(41)])
    out = blend_heading(path, math.radians(60), 2.5)
    first = out[1] - out[0]
    assert math.degrees(math.atan2(first[1], first[0])) == pytest.approx(60, abs=5)
    np.testing.assert_allclose(out[-1], path[-1])
    assert np.abs(out[out[:, 0] > 3.0, 1]).max() < 1e-9  # the path itself after the blend


def test_a_forbidden_distance_that_grows_with_the_time_ahead():
    """Someone stands 1.1 m beside the path at x = 6 m, which the scooter reaches about 1.9 s ahead at
    3 m/s. A forbidden distance of 0.6 m growing 0.3 m/s is 1.17 m by then: the plan does not pass
    them at speed. Not growing, it rides past at the reference speed."""
    xy, s = straight()
    pred = np.tile(np.array([6.0, 1.1]), (1, 12, 1))
    growing = SpeedPlanConfig(hard_clearance_m=0.6, clearance_growth_mps=0.3)
    fixed = dataclasses.replace(growing, clearance_growth_mps=0.0)
    np.testing.assert_allclose(growing.forbidden_distance(np.array([0.0, 1.0, 4.0])), [0.6, 0.9, 1.8])
    slow = plan_speed(xy, s, np.full(s.size, 3.0), pred, 3.0, 3.0, growing)
    fast = plan_speed(xy, s, np.full(s.size, 3.0), pred, 3.0, 3.0, fixed)
    assert slow.v.min() < 2.0
    np.testing.assert_allclose(fast.v, 3.0)
    assert not fast.forbidden and 0.6 <= fast.min_clearance_m < 1.17
    times = np.arange(25) * 0.25
    assert np.array_equal(SpeedPlanConfig().forbidden_distance(times), 0.95 + 0.05 * times)


def test_bad_config_is_refused():
    with pytest.raises(ValueError, match="multiple of dv/dt"):
        SpeedPlanConfig(accelerations_mps2=(-1.3, 0.0, 1.0))
    with pytest.raises(ValueError, match="speed_mode"):
        ReferenceConfig(speed_mode="fast")


def test_a_short_stop_is_held_in_the_reference():
    """From a crawl the plan stops within a few centimetres and waits; the reference must hold
    that wait (speed 0, position held) instead of spreading it over its 0.25 m spacing, which a
    tracker rides through at crawl speed."""
    from ecas_mj.control.progress import horizon_arc_lengths, sample
    from ecas_mj.planning.speed import WAIT_STEP_M

    xy, s = straight()
    # a pedestrian stands 2.2 m ahead on the path for 2.4 s, then walks off sideways at 1 m/s
    side = np.maximum(STEPS - 2.4, 0.0)
    pred = np.stack([np.column_stack([np.full(12, 2.2), side])])
    cfg = ReferenceConfig(speed_mode="timed", stop_at_goal=False)
    ref, plan = build_reference_plan(xy, 3.0, pred, cfg, start_speed=0.45)
    assert plan.v[1] == 0.0 and plan.s[1] < 0.1  # at rest within one step, 6 cm on
    rest = int(np.argmax(ref.speed == 0.0))
    assert 0 < rest and ref.s[rest] == pytest.approx(plan.s[1], abs=1e-9)
    assert ref.s[rest + 1] - ref.s[rest] == pytest.approx(WAIT_STEP_M)
    assert ref.t[rest + 1] - ref.t[rest] > 2.0  # the wait, between the two points
    # a tracker's horizon (by the plan's clock) holds at the stop and asks for no speed there
    tau = np.full(30, 0.1)
    s_k = horizon_arc_lengths(ref, 0.0, tau, t_now=0.0)
    _, _, _, v_k = sample(ref, s_k)
    waiting = (np.cumsum(np.r_[0.0, tau]) > 0.4) & (np.cumsum(np.r_[0.0, tau]) < 2.0)
    assert (s_k[waiting] <= ref.s[rest] + WAIT_STEP_M + 1e-9).all()
    assert (v_k[waiting] < 0.05).all()


def test_a_tracker_that_rolls_past_a_stop_point_rides_on():
    """A vehicle that overshoots a wait's stop point (braking lags the plan) is, by its position,
    past the wait: the reference's time stamp there is the wait's end, and its horizon rides on from
    where the vehicle is."""
    from ecas_mj.control.progress import horizon
    from ecas_mj.planning.speed import WAIT_STEP_M

    xy, s = straight()
    side = np.maximum(STEPS - 2.4, 0.0)
    pred = np.stack([np.column_stack([np.full(12, 2.2), side])])
    ref, plan = build_reference_plan(xy, 3.0, pred, ReferenceConfig(speed_mode="timed", stop_at_goal=False), start_speed=0.45)
    ref = dataclasses.replace(ref, start_time=10.0)  # handed over at run time 10 s
    rest = int(np.argmax(ref.speed == 0.0))
    tau = np.full(20, 0.1)
    past = ref.s[rest] + 0.3  # 30 cm past the stop point, 0.5 s into the plan (the wait lasts > 2 s)
    s_on, v_on = horizon(ref, past, tau, t_now=10.5)
    assert s_on[-1] > past + 0.1 and v_on[-1] > 0.1
    assert ref.s[rest + 1] - ref.s[rest] == pytest.approx(WAIT_STEP_M)

