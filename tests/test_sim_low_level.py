"""The low-level controller on the MuJoCo scooter: speed cap, braking, stop and go on the foot."""

from __future__ import annotations

import math

import pytest

from ecas_mj.sim.rider import LowLevelConfig, LowLevelController
from ecas_mj.sim.world import build_world
from ecas_mj.types import Command

V_MAX = 20 / 3.6


@pytest.fixture(scope="module")
def world():
    return build_world((-5.0, -4.0, 120.0, 4.0))


def test_speed_is_capped_at_20_kmh(world):
    world.reset_scooter(0.0, 0.0, 0.0, speed=4.5)
    ctrl = LowLevelController()
    top = 0.0
    for _ in range(int(6.0 / 0.002)):
        ctrl.apply(world, Command(accel=3.0, steer=0.0, speed=None))  # asks for ever more speed
        world.step()
        top = max(top, world.ego_state().speed)
    assert top <= V_MAX * 1.05
    assert top > V_MAX * 0.95
    assert not world.fallen()


def test_brakes_from_20_kmh_at_eKFV_rate_without_falling(world):
    world.reset_scooter(0.0, 0.0, 0.0, speed=V_MAX)
    ctrl = LowLevelController()
    t = 0.0
    while world.ego_state().speed > 0.05 and t < 5.0:
        ctrl.apply(world, Command(accel=-LowLevelConfig().max_decel, steer=0.0, speed=0.0))
        world.step()
        t += 0.002
    assert world.ego_state().speed < 0.05
    assert V_MAX / t >= 3.5  # mean deceleration [m/s^2]
    for _ in range(int(1.0 / 0.002)):  # and stands on the foot afterwards
        ctrl.apply(world, Command(accel=0.0, steer=0.0, speed=0.0))
        world.step()
    assert not world.fallen() and ctrl.foot_down


def test_starts_from_rest_lifts_the_foot_and_balances(world):
    world.reset_scooter(0.0, 0.0, 0.0, speed=0.0)
    ctrl = LowLevelController()
    assert not ctrl.foot_down  # not bound yet
    for _ in range(int(5.0 / 0.002)):
        ctrl.apply(world, Command(accel=1.0, steer=0.0, speed=3.0))
        world.step()
    e = world.ego_state()
    assert abs(e.speed - 3.0) < 0.1
    assert not ctrl.foot_down and world.data.qpos[world.q_foot] < 0.05
    assert abs(e.roll) < math.radians(3) and not world.fallen()
