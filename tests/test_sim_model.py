"""Menagerie-style model checks: every scene compiles, steps under random controls without a
warning, every element is named; the scooter's numbers match its README and constants."""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

from ecas_mj.sim import constants as C
from ecas_mj.sim.world import build_mjcf, build_world, compile_mjcf

ASSET_SCENES = sorted(Path(C.ASSETS).glob("**/scene*.xml"))


def _world_model() -> mujoco.MjModel:
    return compile_mjcf(build_mjcf((-3.0, -3.0, 12.0, 3.0), n_pedestrians=3))


MODELS = {str(p.relative_to(C.ASSETS)): (lambda p=p: mujoco.MjModel.from_xml_path(str(p))) for p in ASSET_SCENES}
MODELS["world (build_world)"] = _world_model


def test_assets_have_a_scene():
    assert any(p.parent.name == "scooter" for p in ASSET_SCENES)


@pytest.mark.parametrize("name", sorted(MODELS))
def test_steps_two_seconds_with_random_controls_without_warnings(name):
    model = MODELS[name]()
    data = mujoco.MjData(model)
    if model.nkey:
        mujoco.mj_resetDataKeyframe(model, data, 0)
    rng = np.random.default_rng(0)
    lo, hi = model.actuator_ctrlrange[:, 0], model.actuator_ctrlrange[:, 1]
    limited = model.actuator_ctrllimited.astype(bool)
    assert limited.all(), "every actuator must have a ctrlrange"
    for _ in range(int(round(2.0 / model.opt.timestep))):
        data.ctrl[:] = rng.uniform(lo, hi)
        mujoco.mj_step(model, data)
    warnings = {mujoco.mjtWarning(i).name: int(w.number) for i, w in enumerate(data.warning) if w.number}
    assert not warnings, f"{name}: MuJoCo warnings {warnings}"
    assert np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel))


@pytest.mark.parametrize("name", sorted(MODELS))
def test_every_element_is_named(name):
    model = MODELS[name]()
    kinds = {
        "body": (model.nbody, mujoco.mjtObj.mjOBJ_BODY, 1),  # body 0 is the world
        "joint": (model.njnt, mujoco.mjtObj.mjOBJ_JOINT, 0),
        "geom": (model.ngeom, mujoco.mjtObj.mjOBJ_GEOM, 0),
        "actuator": (model.nu, mujoco.mjtObj.mjOBJ_ACTUATOR, 0),
        "camera": (model.ncam, mujoco.mjtObj.mjOBJ_CAMERA, 0),
    }
    for kind, (n, obj, first) in kinds.items():
        unnamed = [i for i in range(first, n) if not mujoco.mj_id2name(model, obj, i)]
        assert not unnamed, f"{name}: unnamed {kind}s {unnamed}"


def test_world_has_the_named_cameras():
    model = _world_model()
    names = {model.camera(i).name for i in range(model.ncam)}
    assert {"chase", "top"} <= names


def test_scooter_numbers_match_the_readme_and_constants():
    model = mujoco.MjModel.from_xml_path(str(C.SCOOTER_SCENE_XML))
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    mujoco.mj_forward(model, data)
    deck = model.body(C.DECK).id
    rider = [model.body(C.RIDER).id, model.body(C.SUPPORT_LEG).id, model.body(C.SUPPORT_LEG_LEFT).id]
    total = model.body_subtreemass[deck]
    rider_mass = sum(model.body_mass[b] for b in rider)
    np.testing.assert_allclose(total, C.TOTAL_MASS, atol=0.01)
    np.testing.assert_allclose(rider_mass, 75.0, atol=0.01)
    assert 12.0 <= total - rider_mass <= 15.0
    front = data.xpos[model.body(C.FRONT_WHEEL).id]
    rear = data.xpos[model.body(C.REAR_WHEEL).id]
    np.testing.assert_allclose(front[0] - rear[0], C.WHEELBASE, atol=1e-9)
    assert 0.85 <= C.WHEELBASE <= 0.90
    np.testing.assert_allclose(rear[2], C.WHEEL_RADIUS, atol=2e-3)  # standing on its tyres
    np.testing.assert_allclose(model.geom(f"{C.FRONT_WHEEL.split('_')[0]}_tyre").size[0], C.WHEEL_RADIUS, atol=1e-12)
    axis = model.jnt_axis[model.joint(C.STEER_JOINT).id]
    np.testing.assert_allclose(math.atan2(-axis[0], axis[2]), C.HEAD_ANGLE, atol=1e-4)
    # trail: the steering axis through the front axle meets the ground ahead of the contact point
    trail = C.WHEEL_RADIUS * math.tan(C.HEAD_ANGLE)
    assert 0.015 < trail < 0.03
    # centre of mass of scooter + rider: ahead of the rear axle, believable height
    com = data.subtree_com[deck]
    assert 0.35 < com[0] - rear[0] < 0.5
    assert 0.9 < com[2] < 1.1


@pytest.mark.parametrize("geom,joint,centre,axis", [
    (C.SUPPORT_FOOT_GEOM, C.FOOT_JOINT, C.FOOT_CENTRE_0, C.FOOT_AXIS),
    (C.SUPPORT_FOOT_LEFT_GEOM, C.FOOT_LEFT_JOINT, C.FOOT_LEFT_CENTRE_0, C.FOOT_LEFT_AXIS),
])
def test_support_foot_constants_match_the_model(geom, joint, centre, axis):
    model = mujoco.MjModel.from_xml_path(str(C.SCOOTER_XML))
    np.testing.assert_allclose(model.geom(geom).pos, centre, atol=1e-12)
    np.testing.assert_allclose(model.jnt_axis[model.joint(joint).id], axis, atol=1e-6)
    np.testing.assert_allclose(model.geom(geom).size[0], C.FOOT_RADIUS, atol=1e-12)
    assert model.geom(geom).condim[0] == 1  # normal force only


@pytest.mark.parametrize("side", [-1, 1])
def test_world_foot_extension_puts_the_foot_on_the_ground(side):
    world = build_world((-3.0, -3.0, 5.0, 3.0))
    q_foot = world.q_foot_left if side > 0 else world.q_foot
    foot = world.geom_support_foot_left if side > 0 else world.geom_support_foot
    q = world.qadr_root
    for lean, roll in ((0.0, 0.0), (-0.07, 0.0), (0.05, 0.0), (0.07 * side, 0.1 * side), (0.0, -0.05 * side)):
        world.reset_scooter(0.0, 0.0, 0.0, speed=0.0, foot_down=False)
        d = world.data
        # the scooter's frame sits on the ground under the rear axle: rolled about the contact line
        # (positive roll = left = a rotation about -x)
        d.qpos[q + 3 : q + 7] = [math.cos(-roll / 2), math.sin(-roll / 2), 0.0, 0.0]
        d.qpos[world.q_lean] = lean
        d.qpos[q_foot] = world.foot_ground_extension(lean, roll, side)
        mujoco.mj_forward(world.model, d)
        np.testing.assert_allclose(d.geom_xpos[foot][2], C.FOOT_RADIUS, atol=1e-6)
        assert d.geom_xpos[foot][1] * side > 0.2  # beside the wheels, on its own side
