"""Walking-pace transitions on the MuJoCo scooter: start from the foot, stop in a turn on either foot,
stop-and-go cycles with random steering (commands at 20 Hz, as a tracker gives them)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ecas_mj.sim.rider import LowLevelController
from ecas_mj.sim.world import build_world
from ecas_mj.types import Command

DT = 0.002  # s
EVERY = 25  # physics steps per 20 Hz command


@pytest.fixture(scope="module")
def world():
    return build_world((-150.0, -150.0, 150.0, 150.0))


def _support_side(world) -> int:
    """-1 if the right foot is the one extended, +1 the left."""
    d = world.data
    return 1 if d.qpos[world.q_foot_left] > d.qpos[world.q_foot] else -1


def test_the_model_holds_nothing_up():
    # no equality constraint (weld, connect) anywhere: the feet and tyres are plain contacts
    world = build_world((-3.0, -3.0, 3.0, 3.0))
    assert world.model.neq == 0


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_starts_from_rest_with_steering_noise_without_swerving(world, seed):
    rng = np.random.default_rng(seed)
    world.reset_scooter(0.0, 0.0, 0.0, speed=0.0)
    ctrl = LowLevelController()
    steer, t_reach, max_y, max_excursion = 0.0, None, 0.0, 0.0
    for i in range(int(6.0 / DT)):
        if i % EVERY == 0:
            steer = float(rng.uniform(-0.05, 0.05))
        e = world.ego_state()
        ctrl.apply(world, Command(accel=1.5 if e.speed < 3.0 else 0.0, steer=steer))
        world.step()
        assert not world.fallen(), f"fell at t={i * DT:.2f} s"
        e = world.ego_state()
        max_y = max(max_y, abs(e.y))
        if 1.0 <= e.speed <= 2.5:  # around the foot-up hand-over
            max_excursion = max(max_excursion, abs(e.steer - steer))
        if t_reach is None and e.speed >= 3.0:
            t_reach = i * DT
        if t_reach is not None and i * DT > t_reach + 1.0:
            break
    assert t_reach is not None and t_reach < 3.0
    assert max_y < 0.3  # m, lateral deviation from the start line
    assert max_excursion < 0.2  # rad, no handlebar jump at the hand-over (the one-foot version: 0.45-0.54)
    assert not ctrl.foot_down and world.data.qpos[world.q_foot] < 0.02 and world.data.qpos[world.q_foot_left] < 0.02


@pytest.mark.parametrize("steer", [0.3, -0.3])
def test_stops_in_a_turn_stands_on_a_foot_and_starts_again(world, steer):
    world.reset_scooter(0.0, 0.0, 0.0, speed=3.0)
    ctrl = LowLevelController()

    def ride(seconds, command, until=None):
        cmd = command(world.ego_state())
        for i in range(int(round(seconds / DT))):
            if i % EVERY == 0:
                cmd = command(world.ego_state())
            ctrl.apply(world, cmd)
            world.step()
            assert not world.fallen(), f"fell (steer {steer:+.1f}, foot down {ctrl.foot_down})"
            if until is not None and until(world.ego_state()):
                return (i + 1) * DT
        return seconds

    ride(2.0, lambda e: Command(0.0, steer, 3.0))
    lean = world.ego_state().roll
    assert lean * steer > 0 and abs(lean) > math.radians(15)  # leaning into the turn
    t_stop = ride(4.0, lambda e: Command(-3.5, steer), until=lambda e: e.speed < 0.02)
    assert t_stop < 2.0  # s, from 3 m/s (the lean is taken out first, so not the full 3.5 m/s^2)
    # stands for 3 s on one foot: a real contact carrying weight, the scooter leaning onto that foot
    for _ in range(6):
        ride(0.5, lambda e: Command(-3.5, steer))
        assert ctrl.foot_down
    side = _support_side(world)
    assert world.foot_load(side) > 100.0  # N
    assert world.foot_load(-side) == 0.0
    assert side * world.ego_state().roll > math.radians(1)
    assert abs(world.ego_state().speed) < 0.05
    # and goes again, in the same turn
    t_go = ride(4.0, lambda e: Command(1.5, steer), until=lambda e: e.speed >= 3.0)
    assert t_go < 3.0
    ride(1.0, lambda e: Command(0.0, steer, 3.0))
    assert not ctrl.foot_down
    assert world.ego_state().roll * steer > 0


@pytest.mark.parametrize("seed", [0, 1])
def test_ten_stop_and_go_cycles_with_random_steering(world, seed):
    rng = np.random.default_rng(seed)
    world.reset_scooter(0.0, 0.0, 0.0, speed=3.0)
    ctrl = LowLevelController()
    clock = {"i": 0, "steer": 0.0, "next": 0.0, "cmd": None}
    feet = set()

    def step(accel, speed):
        t = clock["i"] * DT
        if t >= clock["next"]:
            clock["steer"] = float(rng.uniform(-0.2, 0.2))
            clock["next"] = t + float(rng.uniform(0.5, 1.5))
        if clock["i"] % EVERY == 0:
            clock["cmd"] = Command(accel, clock["steer"], speed)
        ctrl.apply(world, clock["cmd"])
        world.step()
        clock["i"] += 1
        if clock["i"] % 10 == 0:  # a fall takes far longer than 20 ms
            assert not world.fallen(), f"fell at t={clock['i'] * DT:.2f} s"

    for k in range(10):
        for _ in range(int(rng.uniform(1.0, 2.0) / DT)):
            step(0.0, 3.0)
        decel = float(rng.uniform(1.0, 3.5))
        while world.ego_state().speed > 0.02:
            step(-decel, None)
        for _ in range(int(rng.uniform(0.5, 2.0) / DT)):
            step(-decel, None)
        assert ctrl.foot_down
        feet.add(_support_side(world))
        accel = float(rng.uniform(1.0, 2.0))
        for _ in range(int(8.0 / DT)):
            if world.ego_state().speed >= 3.0:
                break
            step(accel, None)
        assert world.ego_state().speed >= 3.0 and not ctrl.foot_down
    assert feet == {-1, 1}  # it stood on either foot, as the lean fell
