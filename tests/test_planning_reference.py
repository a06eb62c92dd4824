"""The reference for the tracker: even spacing, smoothing, speed limits, time stamps."""

from __future__ import annotations

import numpy as np
import pytest

from ecas_mj.types import SPEED_LIMIT
from ecas_mj.planning.evaluate import plan_scenario
from ecas_mj.planning.reference import ReferenceConfig, build_reference, smooth
from ecas_mj.types import Reference
from ecas_mj.data import DT, PRED_LEN
from ecas_mj.scenarios import get_scenario


def test_straight_path_reference():
    path = np.array([[0.0, 0.0], [7.0, 0.0], [20.0, 0.0]])
    ref = build_reference(path, 4.0, config=ReferenceConfig(spacing_m=0.25))
    assert isinstance(ref, Reference)
    np.testing.assert_allclose(np.diff(ref.s), 0.25, atol=1e-9)
    np.testing.assert_allclose(ref.xy[[0, -1]], [[0, 0], [20, 0]], atol=1e-9)
    np.testing.assert_allclose(ref.yaw, 0.0, atol=1e-9)
    np.testing.assert_allclose(ref.curvature, 0.0, atol=1e-9)
    assert ref.speed.max() == pytest.approx(4.0)
    assert ref.speed[-1] == 0.0  # at rest on the goal
    assert np.all(np.diff(ref.t) > 0)
    # time stamps integrate the profile: ds / mean speed between points
    np.testing.assert_allclose(np.diff(ref.t), 0.25 / (0.5 * (ref.speed[1:] + ref.speed[:-1])), rtol=1e-9)
    # braking at the end respects the deceleration limit: v^2 = 2 a d before the goal
    d_to_goal = ref.s[-1] - ref.s
    assert np.all(ref.speed <= np.sqrt(2 * 2.0 * d_to_goal) + 1e-9)
    with pytest.raises(ValueError):
        ref.speed[0] = 1.0  # read-only


def test_speed_is_capped_at_20_kmh_and_start_speed_is_honoured():
    ref = build_reference(np.array([[0.0, 0.0], [50.0, 0.0]]), 9.0, start_speed=0.0)
    assert ref.speed.max() <= SPEED_LIMIT + 1e-9
    assert ref.speed.max() == pytest.approx(SPEED_LIMIT)
    assert ref.speed[0] == 0.0
    assert np.all(np.diff(ref.speed[:20] ** 2) <= 2 * 1.0 * 0.25 + 1e-9)  # accel limit 1 m/s^2


def test_tight_turns_slow_down_to_the_lateral_acceleration_limit():
    radius = 4.0
    a = np.linspace(0, np.pi, 200)
    arc = np.column_stack([radius * np.sin(a), radius * (1 - np.cos(a))])
    path = np.vstack([np.column_stack([np.linspace(-10, 0, 40)[:-1], np.zeros(39)]), arc])
    cfg = ReferenceConfig(lateral_accel_mps2=1.5)
    ref = build_reference(path, 5.0, config=cfg)
    mid = (ref.s > ref.s[-1] - np.pi * radius + 2.0) & (ref.s < ref.s[-1] - 2.0)
    np.testing.assert_allclose(ref.curvature[mid], 1 / radius, rtol=0.05)
    assert ref.speed[mid].max() <= np.sqrt(1.5 * radius) * 1.05
    assert ref.speed[ref.s < 5.0].max() > 4.0  # full speed on the straight before it


def test_slower_near_pedestrians_where_they_are_at_that_time():
    path = np.array([[0.0, 0.0], [30.0, 0.0]])
    speed = 4.0
    t = 0.4 * np.arange(1, 13)
    # one pedestrian standing 0.5 m beside the path at x = 12 m; one far away
    pred = np.stack([np.column_stack([np.full(12, 12.0), np.full(12, 0.5)]),
                     np.column_stack([np.full(12, 12.0), np.full(12, 30.0)])])
    free = build_reference(path, speed)
    near = build_reference(path, speed, pred)
    at = np.argmin(np.abs(near.s - 12.0))
    assert near.speed[at] < 0.5 * free.speed[at]
    assert near.speed[at] >= ReferenceConfig().min_speed_mps - 1e-9
    assert near.t[-1] > free.t[-1]
    np.testing.assert_allclose(near.speed[near.s < 3.0], free.speed[free.s < 3.0])  # unchanged far from it
    del t


def test_smoothing_keeps_the_ends_and_straight_lines():
    line = np.column_stack([np.linspace(0, 10, 41), np.linspace(0, 5, 41)])
    np.testing.assert_allclose(smooth(line, 3.0), line, atol=1e-9)
    zig = line + np.column_stack([np.zeros(41), 0.2 * (-1.0) ** np.arange(41)])
    out = smooth(zig, 3.0)
    np.testing.assert_allclose(out[[0, -1]], zig[[0, -1]])
    assert np.abs(np.diff(out[5:-5, 1], 2)).max() < 0.2 * np.abs(np.diff(zig[5:-5, 1], 2)).max()


@pytest.mark.parametrize("planner", ["paper", "temporal"])
def test_a_planned_path_becomes_a_smooth_reference(planner):
    sc = get_scenario("crossing")
    result, _ = plan_scenario(sc, planner, 0)
    ref = build_reference(result.path, sc.speed, sc.prediction(0.0, PRED_LEN, DT))
    assert ref.xy.shape[0] == ref.speed.shape[0] >= 2
    assert np.isfinite(ref.xy).all() and np.isfinite(ref.t).all()
    assert ref.speed.max() <= min(sc.speed, SPEED_LIMIT) + 1e-9
    lateral = ref.speed**2 * np.abs(ref.curvature)
    assert lateral.max() <= 1.5 + 1e-6


def test_bad_paths_are_refused():
    with pytest.raises(ValueError, match="NaN or infinite"):
        build_reference(np.array([[0.0, 0.0], [np.nan, 1.0]]), 3.0)
    with pytest.raises(ValueError, match="positive"):
        build_reference(np.array([[0.0, 0.0], [1.0, 1.0]]), 0.0)
    with pytest.raises(ValueError, match=r"\(M >= 1, 2\)"):
        build_reference(np.zeros((3, 3)), 3.0)
