"""The clairvoyant bound (ecas_mj.scenarios.clairvoyant): its ride model, distance lookup and search."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ecas_mj import geometry
from ecas_mj.scenarios.clairvoyant import (BoundConfig, MujocoClearance, RideLimits, bound_class, clairvoyant_bound,
                                           default_lookup, integrate)
from ecas_mj.scenarios.setup import Setup


class StandingCrowd:
    """Pedestrians standing still at ``xy`` (N, 2), facing +x (a stub of sim.crowd.Crowd)."""

    def __init__(self, xy):
        self.xy = np.asarray(xy, float).reshape(-1, 2)
        self.n_slots = len(self.xy)

    def poses(self, t):
        return self.xy.copy(), np.zeros(self.n_slots), np.ones(self.n_slots, bool)


def _setup(xy, area=(0.0, 0.0, 14.0, 5.0)) -> Setup:
    return Setup("test", geometry.box(area), np.array([1.5, 2.5]), np.array([12.5, 2.5]), 3.0, StandingCrowd(xy))


FAST = BoundConfig(beam=60)


def test_ride_model_keeps_the_limits():
    rng = np.random.default_rng(1)
    lim = RideLimits()
    controls = np.column_stack([rng.uniform(-3.5, 1.5, 60), rng.choice([-0.9, 0.9], 60)])
    s = integrate(np.array([0.0, 0.0, 0.0, 3.0, 0.0]), controls, lim=lim)
    v, k = s[:, 3], s[:, 4]
    assert (v >= 0).all() and (v <= lim.v_max + 1e-9).all()
    assert (np.abs(k) <= lim.kappa_max + 1e-9).all()
    assert (v ** 2 * np.abs(k) <= lim.lat_max + 1e-6).all()
    assert (np.abs(np.diff(k)) <= lim.curv_rate_max * 0.05 + 1e-9).all()


def test_empty_scene_is_clear_and_reaches_the_goal():
    r = clairvoyant_bound(_setup(np.zeros((0, 2))), FAST, time_limit=12.0)
    assert r["found"] and r["verified_reached"] and r["verified_inside"]
    assert r["best_clearance_m"] == pytest.approx(1.0)
    assert r["time_to_goal_s"] < 11.0 / 3.0  # the rolling start at 3 m/s, and faster


def test_a_wall_of_pedestrians_across_the_area_leaves_no_ride():
    wall = np.column_stack([np.full(11, 7.0), np.linspace(0.0, 5.0, 11)])  # 0.5 m apart, 0.27 m radius
    r = clairvoyant_bound(_setup(wall), FAST, time_limit=12.0)
    assert not r["found"] and r["best_clearance_m"] is None


def test_one_pedestrian_on_the_axis_is_passed_with_room():
    r = clairvoyant_bound(_setup([[7.0, 2.5]]), FAST, time_limit=12.0)
    assert r["found"] and r["best_clearance_m"] > 0.9  # 2.5 m of room each side


def test_lookup_agrees_with_mj_geomdistance_at_random_poses():
    lookup = default_lookup()
    check = MujocoClearance(1)
    rng = np.random.default_rng(7)
    errors = []
    while len(errors) < 150:
        stance = int(rng.integers(0, 3))
        if stance == 0:
            roll, steer = rng.uniform(-0.4, 0.4), rng.uniform(-0.35, 0.35)
        else:  # a foot down on the side of the lean, at walking pace's small leans
            roll = (1 if stance == 2 else -1) * rng.uniform(0.0, 0.15)
            steer = rng.uniform(-0.35, 0.35)
        x, y, yaw = rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-math.pi, math.pi)
        ang, dist = rng.uniform(0, 2 * math.pi), rng.uniform(0.2, 2.0)
        centre = np.array([x + 0.45 * math.cos(yaw), y + 0.45 * math.sin(yaw)])
        ped = centre + dist * np.array([math.cos(ang), math.sin(ang)])
        ped_yaw = rng.uniform(-math.pi, math.pi)
        foot = (0, -1, 1)[stance]
        d_mj = check.distance(x, y, yaw, roll, steer, foot, ped[None], np.array([ped_yaw]), np.ones(1, bool))
        if d_mj >= 1.0:
            continue
        c, s = math.cos(yaw), math.sin(yaw)
        b = ped - (x, y)
        h = b + lookup.shape["head_forward"] * np.array([math.cos(ped_yaw), math.sin(ped_yaw)])
        d_lu = lookup.distance(np.array([c * b[0] + s * b[1]]), np.array([-s * b[0] + c * b[1]]),
                               np.array([c * h[0] + s * h[1]]), np.array([-s * h[0] + c * h[1]]),
                               np.array([stance]), np.array([roll]), np.array([steer]))[0]
        errors.append(abs(float(d_lu) - d_mj))
    assert max(errors) < 0.02, f"lookup vs mj_geomDistance: max {max(errors):.3f} m"


def test_bound_class_names_the_two_cases():
    assert bound_class({"found": True, "best_clearance_m": 0.4321}) == "a clean ride existed (best clearance 0.43 m)"
    assert bound_class({"found": False, "best_clearance_m": None}) == "none found"
