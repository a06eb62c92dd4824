"""The world: resets, ego state, pedestrians (hidden, posed, touching), and the rider's balance."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from ecas_mj.control.low_level import LowLevelController
from ecas_mj.sim.world import as_polygon, build_world
from ecas_mj.types import Command


@pytest.fixture(scope="module")
def world():
    return build_world((-5.0, -4.0, 40.0, 4.0), n_pedestrians=4)


def _ride(world, command, seconds, ctrl=None):
    ctrl = ctrl or LowLevelController()
    for _ in range(int(round(seconds / world.model.opt.timestep))):
        ctrl.apply(world, command)
        world.step()
    return ctrl


def test_area_polygon_checks():
    np.testing.assert_allclose(as_polygon((0, 0, 2, 1)), [[0, 0], [2, 0], [2, 1], [0, 1]])
    cw = np.array([[0, 0], [0, 1], [2, 1], [2, 0]], float)
    assert np.allclose(as_polygon(cw), cw[::-1])  # made counter-clockwise
    with pytest.raises(ValueError, match="convex"):
        as_polygon([[0, 0], [2, 0], [1, 0.2], [2, 2], [0, 2]])
    with pytest.raises(ValueError, match="xmax > xmin"):
        as_polygon((1, 0, 0, 1))


def test_kerbs_surround_the_area(world):
    names = [world.model.geom(i).name for i in range(world.model.ngeom)]
    assert sum(n.startswith("kerb_") for n in names) == 4


@pytest.mark.parametrize("x,y,yaw,speed", [(0.0, 0.0, 0.0, 0.0), (3.0, -1.5, 2.5, 4.0), (10.0, 2.0, -1.0, 1.2)])
def test_reset_and_ego_state(world, x, y, yaw, speed):
    world.reset_scooter(x, y, yaw, speed)
    e = world.ego_state()
    # below walking pace it stands leaning onto its right foot; above, upright
    roll = world.config.foot_roll if speed < world.config.foot_down_below else 0.0
    np.testing.assert_allclose([e.x, e.y, e.yaw, e.speed, e.roll, e.steer, e.t], [x, y, yaw, speed, roll, 0, 0], atol=1e-9)


def test_pedestrians_hidden_and_posed(world):
    xy = np.array([[1.0, 0.0], [2.0, 1.0], [3.0, -1.0], [4.0, 2.0]])
    yaw = np.array([0.0, math.pi / 2, -1.0, 3.0])
    visible = np.array([True, False, True, False])
    world.set_pedestrians(xy, yaw, visible)
    mujoco.mj_forward(world.model, world.data)
    for i in range(4):
        pos = world.data.xpos[world.model.body(f"ped_{i}").id]
        if visible[i]:
            np.testing.assert_allclose(pos, [*xy[i], 0.0], atol=1e-12)
            quat = world.data.xquat[world.model.body(f"ped_{i}").id]
            np.testing.assert_allclose(2 * math.atan2(quat[3], quat[0]), yaw[i], atol=1e-9)
        else:
            assert pos[2] < -10.0
    with pytest.raises(ValueError, match=r"\(4, 2\)"):
        world.set_pedestrians(xy[:3], yaw[:3], visible[:3])


def test_pedestrian_contact_is_a_real_contact(world):
    world.reset_scooter(0.0, 0.0, 0.0, speed=0.0)
    far = np.full((4, 2), 30.0)
    visible = np.zeros(4, bool)
    world.set_pedestrians(far, np.zeros(4), visible)
    _ride(world, Command(0.0, 0.0, 0.0), 0.2)
    assert world.pedestrian_contacts().size == 0
    xy = far.copy()
    xy[2] = [0.45, 0.35]  # overlapping the deck and the rider's legs
    visible[2] = True
    world.set_pedestrians(xy, np.zeros(4), visible)
    world.step()
    assert list(world.pedestrian_contacts()) == [2]


def test_standing_still_on_the_foot(world):
    world.set_pedestrians(np.full((4, 2), 30.0), np.zeros(4), np.zeros(4, bool))
    world.reset_scooter(0.0, 0.0, 0.0, speed=0.0)
    ctrl = _ride(world, Command(0.0, 0.0, 0.0), 3.0)
    assert ctrl.foot_down
    assert not world.fallen()
    assert abs(world.ego_state().roll) < math.radians(3)
    # the support is a real contact of the foot on the floor carrying weight
    d = world.data
    forces = []
    for i in range(d.ncon):
        c = d.contact[i]
        if {int(c.geom1), int(c.geom2)} == {world.geom_floor, world.geom_support_foot}:
            f = np.zeros(6)
            mujoco.mj_contactForce(world.model, d, i, f)
            forces.append(f[0])
    assert forces and max(forces) > 100.0  # N


def test_rides_straight_and_turns_upright():
    world = build_world((-10.0, -10.0, 30.0, 30.0))
    world.reset_scooter(0.0, 0.0, 0.0, speed=4.0)
    ctrl = _ride(world, Command(0.0, 0.0, 4.0), 3.0)
    e = world.ego_state()
    assert not world.fallen() and not ctrl.foot_down
    assert abs(e.roll) < math.radians(2) and abs(e.speed - 4.0) < 0.1
    # a left turn of radius 8 m: leans left, yaw rate near v / R
    steer = math.atan(0.87 / 8.0)
    _ride(world, Command(0.0, steer, 4.0), 3.0, ctrl)
    e = world.ego_state()
    assert not world.fallen()
    np.testing.assert_allclose(e.yaw_rate, 4.0 / 8.0, rtol=0.15)
    np.testing.assert_allclose(e.roll, math.atan(4.0**2 / (9.81 * 8.0)), atol=math.radians(3))
