"""Crawl speed on the foot with large steering demands (issue #7): replays of closed-loop commands that
used to tip the scooter over its support foot, and full steering held at 0.3-0.8 m/s."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from ecas_mj.sim.rider import LowLevelController
from ecas_mj.sim.world import build_world
from ecas_mj.types import Command

DT = 0.002  # s
EVERY = 25  # physics steps per 20 Hz command
FULL_STEER = 0.35  # rad, the trackers' steering limit (ControlLimits.max_steer)
MAX_ROLL_ON_FOOT = math.radians(7.0)  # rad; before the fix these rides went to 50 deg (fallen)
REPLAYS = Path(__file__).parent / "data" / "low_speed_steering_replays.npz"
# 20 Hz (accel [m/s^2], steer [rad]) commands of three closed-loop runs that fell at crawl speed on the
# foot with |steer| up to 0.35 rad and no pedestrian or kerb touched (ETH/UCY students003 at 175.4 s,
# the crossing scenario with the oracle predictor, zara02 at 199.1 s), with their start (x, y, yaw
# [m, m, rad], speed [m/s]) and drivable area (xmin, ymin, xmax, ymax [m]; its kerbs are real)


def _replay_start(path: Path, name: str):
    """(world at the recorded start on the recorded area, the recorded commands) of replay ``name`` in ``path``."""
    with np.load(path) as data:
        commands = data[name + "_commands"]
        x, y, yaw, v0 = data[name + "_start"]
        area = data[name + "_area"]
    world = build_world(tuple(float(a) for a in area))
    world.reset_scooter(float(x), float(y), float(yaw), speed=float(v0))
    return world, commands


def _replay_names() -> list[str]:
    with np.load(REPLAYS) as data:
        return [str(n) for n in data["names"]]


@pytest.mark.parametrize("straight_below", [0.0, 1.0])
@pytest.mark.parametrize("name", _replay_names())
def test_replayed_crawl_speed_turn_does_not_tip_over_the_foot(name, straight_below):
    # as recorded, and with the handlebar demand straight below straight_below [m/s] (a step to 0
    # there: the steering is not what holds the scooter up on the foot)
    world, commands = _replay_start(REPLAYS, name)
    ctrl = LowLevelController()
    # the recorded commands, then a stop with the last steering held and 2 s standing
    tail = [(-1.0, float(commands[-1, 1]), 0.0)] * int(4.0 / (EVERY * DT))
    sequence = [(float(a), float(s), None) for a, s in commands] + tail
    max_roll_on_foot, steer_on_foot, i = 0.0, 0.0, 0
    for accel, steer, speed in sequence:
        if world.ego_state().speed < straight_below:
            steer = 0.0
        cmd = Command(accel=accel, steer=steer, speed=speed)
        for _ in range(EVERY):
            ctrl.apply(world, cmd)
            world.step()
            i += 1
            assert not world.fallen(), f"{name}: fell at t={i * DT:.2f} s"
        e = world.ego_state()
        if ctrl.foot_down and e.speed < 1.0:
            max_roll_on_foot = max(max_roll_on_foot, abs(e.roll))
            steer_on_foot = max(steer_on_foot, abs(steer))
    if straight_below == 0.0:
        assert steer_on_foot > 0.3  # the replay does reach the case: a large steering demand on the foot
    assert max_roll_on_foot < MAX_ROLL_ON_FOOT, f"{name}: {math.degrees(max_roll_on_foot):.1f} deg on the foot"
    assert ctrl.foot_down and world.ego_state().speed < 0.05


@pytest.fixture(scope="module")
def open_area():
    return build_world((-150.0, -150.0, 150.0, 150.0))


@pytest.mark.parametrize("v_start", [0.0, 2.5])
@pytest.mark.parametrize("sign", [1.0, -1.0])
@pytest.mark.parametrize("v", [0.3, 0.5, 0.8])
def test_full_steering_both_ways_at_crawl_speed_on_the_foot(open_area, v, sign, v_start):
    # reach v (from rest, or slowing from 2.5 m/s), then the full steering demand one way for 2 s and
    # the other way for 2 s, each a step (the hardest a 20 Hz tracker can ask for)
    world = open_area
    world.reset_scooter(0.0, 0.0, 0.0, speed=v_start)
    ctrl = LowLevelController()
    t_hold, max_roll = None, 0.0
    for i in range(int(15.0 / DT)):
        t = i * DT
        if i % EVERY == 0:
            e = world.ego_state()
            if t_hold is None and t > 0.5 and abs(e.speed - v) < 0.03:
                t_hold = t
            steer = 0.0 if t_hold is None else (sign if t < t_hold + 2.0 else -sign) * FULL_STEER
            cmd = Command(accel=0.5 if v_start < v else 1.0, steer=steer, speed=v)
        ctrl.apply(world, cmd)
        world.step()
        assert not world.fallen(), f"fell at t={t:.2f} s (full steering from t={t_hold} s)"
        if t_hold is not None:
            e = world.ego_state()
            max_roll = max(max_roll, abs(e.roll))
            assert ctrl.foot_down and 0.1 < e.speed < 1.0  # still crawling on the foot
            if t > t_hold + 4.0:
                break
    assert t_hold is not None and t > t_hold + 4.0
    assert max_roll < MAX_ROLL_ON_FOOT, f"{math.degrees(max_roll):.1f} deg"


FOOT_CHANGE_REPLAYS = Path(__file__).parent / "data" / "foot_change_replays.npz"
# 20 Hz (accel [m/s^2], steer [rad], speed [m/s], NaN: none) commands of six closed-loop rides of the default
# (time-aware planner + SR-LSTM + MPC, issue #22) among pedestrians who react (ORCA), window seed 100, that
# fell with nobody and no kerb touched. Four pushed off a foot at 1.2-1.5 m/s: the deck tipped away from it,
# the other foot (the rear one) went down at riding pace, landed in a 0.1-0.15 rad lean, carried the rider
# off the rear tyre, and the scooter pivoted on the foot and the front tyre and fell (biwi_hotel@445.7s, up
# to 3 s, students003@138.8s, hard family; students003@140.8s, crowds_zara02@123.3s, wide family). Two stopped
# hard at walking pace (an emergency brake at 1.2 m/s, crowds_zara02@298.8s; crowds_zara02@57.1s, hard
# family): the deck tipped away from the one foot held ready and the other reached the ground too late. A
# seventh (ob_s03_24.7: students003 at 24.7 s, the oracle predictor, the kinodynamic planner, blind replay)
# stopped from an emergency brake at 1.9 m/s in a right turn: the rear foot landed at 0.11 rad, the rear
# tyre lifted and the scooter tipped over the foot and the front tyre at rest. An eighth (cr_nm_1: the crossing
# scenario, seed 1, 0.1 m noise and 20% misses) was pushing off the right foot at 1.25 m/s, the deck leaning
# 0.03 rad left, when the emergency brake fired: the left foot, not held ready (the lean was short of stand_lean),
# travelled 0.25 m, landed at 0.13 rad, and its leg's push lifted the front tyre; the scooter pivoted over the
# foot and the rear tyre and fell at rest.
# Start (x, y, yaw, speed) and drivable area (xmin, ymin, xmax, ymax) as in REPLAYS


def _foot_change_names() -> list[str]:
    with np.load(FOOT_CHANGE_REPLAYS) as data:
        return [str(n) for n in data["names"]]


@pytest.mark.parametrize("name", _foot_change_names())
def test_replayed_foot_change_and_hard_stop_do_not_fall(name):
    # the recorded commands up to where the ride fell, then a stop with the last steering held and 3 s standing
    world, commands = _replay_start(FOOT_CHANGE_REPLAYS, name)
    ctrl = LowLevelController()
    sequence = [Command(accel=float(a), steer=float(s), speed=None if math.isnan(sp) else float(sp))
                for a, s, sp in commands]
    sequence += [Command(accel=-1.0, steer=float(commands[-1, 1]), speed=0.0)] * int(3.0 / (EVERY * DT))
    for k, cmd in enumerate(sequence):
        for _ in range(EVERY):
            ctrl.apply(world, cmd)
            world.step()
        assert not world.fallen(), f"{name}: fell at t={(k + 1) * EVERY * DT:.2f} s"
    assert ctrl.foot_down and abs(world.ego_state().speed) < 0.05
