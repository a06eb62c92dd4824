"""The world: resets, ego state, pedestrians (hidden, posed, touching), and the rider's balance."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from ecas_mj.sim.rider import LowLevelController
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


def test_contact_bookkeeping_ids(world):
    m = world.model
    scooter = set(world.scooter_geom_ids.tolist())
    for g in range(m.ngeom):
        name = m.geom(g).name
        assert (g in scooter) == name.startswith("scooter/"), name
        slot = world.pedestrian_of_geom(g)
        if name.startswith("ped_"):
            assert slot == int(name.split("_")[1]) == world.geom_pedestrian[g]
            assert g in world.pedestrian_geom_ids(slot)
        else:
            assert slot is None and world.geom_pedestrian[g] == -1
    collision = world.scooter_collision_geom_ids
    assert set(collision.tolist()) <= scooter
    assert all(m.geom_contype[g] or m.geom_conaffinity[g] for g in collision)
    assert {m.geom(g).name for g in collision} >= {"scooter/front_tyre", "scooter/torso_collision"}
    assert [len(world.pedestrian_geom_ids(i)) for i in range(4)] == [3] * 4
    # the private names loop.py used still work and agree
    np.testing.assert_array_equal(np.nonzero(world._scooter_geom)[0], world.scooter_geom_ids)
    np.testing.assert_array_equal(world._ped_of_geom, world.geom_pedestrian)
    for arr in (world.scooter_geom_ids, world.scooter_collision_geom_ids, world.scooter_geom_mask, world.geom_pedestrian):
        with pytest.raises(ValueError):
            arr[0] = arr[0]  # read-only
    with pytest.raises(IndexError):
        world.pedestrian_of_geom(m.ngeom)
    with pytest.raises(IndexError):
        world.pedestrian_geom_ids(4)


def test_pedestrians_touch_only_the_scooter_and_rider_and_carry_no_mass(world):
    m = world.model
    ped_geoms = np.nonzero(world.geom_pedestrian >= 0)[0]
    for g in ped_geoms:
        for other in range(m.ngeom):
            can = bool(m.geom_contype[g] & m.geom_conaffinity[other]) or bool(m.geom_contype[other] & m.geom_conaffinity[g])
            if can:
                assert world.scooter_geom_mask[other], (m.geom(g).name, m.geom(other).name)
    # the body and the head of each pedestrian can touch the rider (the nose is visual only)
    torso = m.geom("scooter/torso_collision").id
    for i in range(4):
        touching = [g for g in world.pedestrian_geom_ids(i) if m.geom_contype[g] & m.geom_conaffinity[torso]]
        assert {m.geom(g).name for g in touching} == {f"ped_{i}_body", f"ped_{i}_head"}
        assert m.body_mass[m.body(f"ped_{i}").id] == 0.0


def test_set_pedestrians_checks_shapes_and_ignores_hidden_values(world):
    xy = np.array([[1.0, 0.0], [np.nan, np.nan], [3.0, -1.0], [4.0, 2.0]])
    yaw = np.array([0.0, np.nan, 1.0, np.inf])
    visible = np.array([True, False, True, True])
    world.set_pedestrians(xy, yaw, visible)
    pos, quat = world.data.mocap_pos[world.ped_mocap], world.data.mocap_quat[world.ped_mocap]
    assert np.all(np.isfinite(pos)) and np.all(np.isfinite(quat))
    np.testing.assert_allclose(pos[1], [0.0, 0.0, -world.config.pedestrian.hidden_depth])
    np.testing.assert_allclose(quat[3], [1.0, 0.0, 0.0, 0.0])  # a non-finite yaw faces +x
    np.testing.assert_allclose(pos[2], [3.0, -1.0, 0.0])
    with pytest.raises(ValueError, match=r"\(4,\)"):
        world.set_pedestrians(xy, yaw[:3], visible)


def test_kerb_contact_when_riding_into_the_kerb():
    world = build_world((0.0, 0.0, 6.0, 4.0), 0)
    low = LowLevelController()
    world.reset_scooter(3.0, 2.0, 0.0, speed=2.0)  # 2 m/s towards the kerb at x = 6 m
    touched_at = None
    for _ in range(int(2.0 / world.model.opt.timestep)):
        if touched_at is None and world.kerb_contact():
            touched_at = world.ego_state().x
        low.apply(world, Command(accel=0.0, steer=0.0))
        world.step()
    # first touch with the rear axle near x = 5 m: the front tyre (0.98 m ahead) reaches the kerb
    assert touched_at is not None and 4.5 < touched_at < 5.2
    world.reset_scooter(3.0, 2.0, 0.0, speed=0.0)
    mujoco.mj_forward(world.model, world.data)
    assert not world.kerb_contact()  # standing in the middle (a foot down on the floor, not a kerb)


def test_a_pedestrian_slot_can_take_another_slots_colour(world):
    from ecas_mj.sim.world import PEDESTRIAN_PALETTE

    n = world.n_pedestrians
    body = [world.model.geom(f"ped_{i}_body").id for i in range(n)]
    colour = np.arange(n)
    colour[-1] = 0  # the last slot drawn like the first
    world.set_pedestrian_colours(colour)
    np.testing.assert_allclose(world.model.geom_rgba[body[-1], :3], PEDESTRIAN_PALETTE[0])
    np.testing.assert_allclose(world.model.geom_rgba[body[0], :3], world.model.geom_rgba[body[-1], :3])
    with pytest.raises(ValueError, match="colour must be"):
        world.set_pedestrian_colours(np.zeros(n + 1, dtype=int))
    world.set_pedestrian_colours(np.arange(n))  # as built


def test_a_large_crowd_fits_the_model():
    """2000 mocap pedestrians (MuJoCo's default arena runs out in the collision broad phase near 1500)."""
    import mujoco

    from ecas_mj.sim.world import build_world

    n = 2000
    world = build_world((0.0, 0.0, 30.0, 30.0), n)
    xy = np.random.default_rng(0).uniform(0.0, 30.0, (n, 2))
    world.set_pedestrians(xy, np.zeros(n), np.ones(n, bool))
    for _ in range(3):
        mujoco.mj_step(world.model, world.data)
    assert np.isfinite(world.data.qpos).all()
