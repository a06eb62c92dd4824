"""Pedestrians who wait rather than walk into the scooter (sim.yielding.YieldingCrowd)."""

from __future__ import annotations

import numpy as np
import pytest

from ecas_mj.sim.crowd import ScenarioCrowd
from ecas_mj.sim.yielding import YieldConfig, YieldingCrowd
from ecas_mj.types import Scenario

DT = 0.05  # s, the control period at which the loop calls react


def crowd_of(tracks, **cfg) -> tuple[ScenarioCrowd, YieldingCrowd]:
    scenario = Scenario(name="t", bounds=np.array([[0.0, 0.0], [20.0, 0.0], [20.0, 10.0], [0.0, 10.0]]),
                        start=np.array([1.0, 5.0]), goal=np.array([19.0, 5.0]), speed=3.0,
                        pedestrians=[np.asarray(tr, float) for tr in tracks])
    base = ScenarioCrowd(scenario, walk_on=0.0)
    return base, YieldingCrowd(ScenarioCrowd(scenario, walk_on=0.0), YieldConfig(**cfg), t_end=20.0)


def ride(crowd: YieldingCrowd, pose, t_end: float, t0: float = 0.0) -> float:
    """React every control step with the scooter at ``pose`` (x, y, yaw) until t_end; returns the time."""
    t = t0
    while t <= t_end + 1e-9:
        crowd.react(t, *pose)
        t += DT
    return t - DT


def body_gap(p: np.ndarray, pose, cfg: YieldConfig) -> float:
    x, y, yaw = pose
    u = np.array([np.cos(yaw), np.sin(yaw)])
    a, b = np.array([x, y]) + cfg.scooter_extent_m[0] * u, np.array([x, y]) + cfg.scooter_extent_m[1] * u
    w = np.clip((p - a) @ (b - a) / ((b - a) @ (b - a)), 0, 1)
    return float(np.linalg.norm(p - a - w * (b - a))) - cfg.scooter_radius_m - cfg.pedestrian_radius_m


# one pedestrian walking at 1.25 m/s along y = 5, towards a scooter standing at (10, 5) facing +x
HEAD_ON = [[0.0, 16.0, 5.0], [8.0, 6.0, 5.0]]
STANDING = (10.0, 5.0, 0.0)


def test_a_pedestrian_who_cannot_step_aside_stops_short_of_a_standing_scooter_and_waits():
    base, crowd = crowd_of([HEAD_ON], max_sidestep_m=0.0)
    ride(crowd, STANDING, 6.0)
    gaps = []
    t = 0.0
    for t in np.arange(0.0, 6.0, DT):
        ids, xy = crowd.observe(float(t))
        gaps.append(body_gap(xy[0], STANDING, crowd.config))
    # the replay would walk them through the scooter; they keep most of the gap they will not walk into
    _, xy_replay = base.observe(4.6)
    assert body_gap(xy_replay[0], STANDING, crowd.config) < 0
    assert min(gaps) > 0.5 * crowd.config.gap_m
    # they stand: the last second, no motion; their clock is behind by most of the wait
    _, p1 = crowd.observe(5.0)
    _, p2 = crowd.observe(6.0)
    assert np.linalg.norm(p1 - p2) < 1e-9
    assert crowd.waited == {0}
    assert crowd.delay_s() > 2.0
    assert not crowd.overflow


def test_they_walk_on_along_their_own_path_once_the_scooter_has_gone():
    base, crowd = crowd_of([HEAD_ON], max_sidestep_m=0.0)
    t = ride(crowd, STANDING, 4.0)
    lag = crowd.lags(t)[0]
    assert lag > 0.5
    t = ride(crowd, (10.0, 8.0, 0.0), 9.0, t0=t + DT)  # the scooter has moved aside
    lag_after = crowd.lags(t)[0]
    assert lag_after == pytest.approx(crowd.lags(t - 1.0)[0], abs=1e-9)  # walking at the recording's pace again
    # where they are is where the recording had them lag seconds before: on their recorded path
    for tq in (t - 1.0, t - 0.5, t):
        _, xy = crowd.observe(tq)
        _, ref = base.observe(tq - lag_after)
        np.testing.assert_allclose(xy, ref, atol=1e-9)


def test_a_pedestrian_steps_round_a_standing_scooter_and_back_onto_their_path():
    base, crowd = crowd_of([HEAD_ON])
    ride(crowd, STANDING, 8.0)
    cfg = crowd.config
    times = np.arange(0.0, 8.0, DT)
    xy = np.array([crowd.observe(float(t))[1][0] for t in times])
    gaps = np.array([body_gap(p, STANDING, cfg) for p in xy])
    assert crowd.stepped_aside == {0} and crowd.waited == set() and crowd.delay_s() == 0.0
    assert gaps.min() > 0.9 * cfg.gap_m  # past it, not through it
    aside = np.abs(xy[:, 1] - 5.0)
    assert 0.5 < aside.max() <= cfg.max_sidestep_m + 1e-9
    # across their path no faster than the sidestep speed, at the recording's pace along it
    assert np.abs(np.diff(xy[:, 1])).max() <= cfg.sidestep_speed_mps * DT + 1e-9
    np.testing.assert_allclose(xy[:, 0], base._positions_at(times)[:, 0, 0], atol=1e-9)
    # past the scooter they walk back onto their path
    np.testing.assert_allclose(crowd.observe(7.9)[1], base.observe(7.9)[1], atol=1e-9)


def test_hemmed_in_a_pedestrian_stays_aside_and_waits():
    # a step of up to 0.5 m does not clear a scooter lying along their path: they wait
    base, crowd = crowd_of([HEAD_ON], max_sidestep_m=0.5)
    ride(crowd, STANDING, 6.0)
    assert 0 in crowd.waited and crowd.delay_s() > 1.0
    gaps = [body_gap(crowd.observe(float(t))[1][0], STANDING, crowd.config) for t in np.arange(0.0, 6.0, DT)]
    assert min(gaps) > 0.5 * crowd.config.gap_m


def test_someone_who_passes_clear_or_walks_away_never_waits():
    passing = [[0.0, 16.0, 8.0], [8.0, 6.0, 8.0]]  # 3 m to the side of the scooter
    leaving = [[0.0, 11.5, 5.0], [8.0, 19.5, 5.0]]  # 1.5 m ahead of it, walking away
    base, crowd = crowd_of([passing, leaving])
    ride(crowd, STANDING, 7.9)
    assert crowd.waited == set() and crowd.stepped_aside == set() and crowd.delay_s() == 0.0
    for t in (0.0, 3.0, 7.9):
        np.testing.assert_allclose(crowd.observe(t)[1], base.observe(t)[1], atol=1e-12)


def test_the_true_future_holds_their_lag_and_the_bodies_follow_their_clock():
    base, crowd = crowd_of([HEAD_ON, [[0.0, 2.0, 1.0], [8.0, 2.0, 9.0]]], max_sidestep_m=0.0)
    t = ride(crowd, STANDING, 4.0)
    lag = crowd.lags(t)[0]
    # the future asked at t (the oracle predictor): the recording from where they stand, at its pace
    for ahead in (0.4, 2.0, 4.8):
        ids, xy = crowd.observe(t + ahead)
        b_ids, b_xy = base.observe(t + ahead - lag)
        row = int(np.nonzero(ids == 0)[0][0])
        np.testing.assert_allclose(xy[row], b_xy[int(np.nonzero(b_ids == 0)[0][0])], atol=1e-12)
    # the mocap bodies: the waiting one is drawn in an extra slot where observe has them, and hidden in its own
    xy, _, visible = crowd.poses(t)
    slots = crowd.slot_ids(t)
    assert xy.shape == (crowd.n_slots, 2) and crowd.n_slots == base.n_slots + crowd.config.extra_slots
    assert list(slots[: base.n_slots]) == [-1, 1]
    extra = int(np.nonzero(slots == 0)[0][0])
    assert extra >= base.n_slots and visible[extra] and not visible[0]
    np.testing.assert_allclose(xy[extra], crowd.observe(t)[1][crowd.observe(t)[0] == 0][0], atol=1e-12)
    np.testing.assert_allclose(xy[1], base.poses(t)[0][1], atol=1e-12)  # the other walks on as recorded
    assert crowd.slot_colours()[extra] == 0  # drawn in the colour of the replay slot they left


def test_with_no_body_to_draw_them_a_pedestrian_walks_on_as_recorded():
    base, crowd = crowd_of([HEAD_ON], extra_slots=0, max_sidestep_m=0.0)
    ride(crowd, STANDING, 5.0)
    assert crowd.overflow == {0} and crowd.delay_s() == 0.0
    np.testing.assert_allclose(crowd.observe(5.0)[1], base.observe(5.0)[1], atol=1e-12)


def test_config_is_checked():
    with pytest.raises(ValueError, match="look_ahead_s"):
        YieldConfig(look_ahead_s=0.0)
    with pytest.raises(ValueError, match="scooter_extent_m"):
        YieldConfig(scooter_extent_m=(1.0, 0.0))
