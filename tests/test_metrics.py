"""nuPlan-style scoring of contacts, time to collision and comfort (ecas_mj.metrics)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ecas_mj.metrics import COMFORT, classify_contact, comfort, min_time_to_collision
from test_loop import small_config  # (tests/ is on the path)
from ecas_mj.loop import run

STOP = 0.3  # m/s, episode.moving_speed
EAST = {"x": 0.0, "y": 0.0, "yaw": 0.0, "speed": 3.0, "yaw_rate": 0.0}  # rear axle at the origin, riding +x


def scooter(**kw):
    return {**EAST, **kw}


@pytest.mark.parametrize("point, state, v_ped, kind, at_fault", [
    ((0.5, 0.35), scooter(speed=0.0), (0.0, -1.2), "stopped-scooter", False),  # walked into a standing scooter
    ((1.2, 0.0), scooter(), (0.0, 0.0), "stopped-pedestrian", True),  # rode into someone standing
    ((1.2, 0.1), scooter(), (-1.0, 0.0), "active-front", True),  # head-on, both moving
    ((-0.3, 0.0), scooter(speed=1.0), (2.0, 0.0), "active-rear", False),  # caught up from behind
    ((0.5, 0.35), scooter(), (0.0, -1.2), "active-lateral", False),  # walked into its side, it rode straight
    ((0.5, 0.35), scooter(yaw_rate=0.6), (1.0, 0.0), "active-lateral", True),  # it turned into them (left)
    ((0.5, -0.35), scooter(yaw_rate=0.6), (1.0, 0.0), "active-lateral", False),  # turning away from them
])
def test_contacts_are_classed_by_where_they_touch_and_who_moves(point, state, v_ped, kind, at_fault):
    c = classify_contact(point, state, v_ped, STOP)
    assert (c["class"], c["at_fault"]) == (kind, at_fault)
    heading = np.array([math.cos(state["yaw"]), math.sin(state["yaw"])])
    rel = np.asarray(point) - [state["x"], state["y"]]
    v_point = state["speed"] * heading + state["yaw_rate"] * np.array([-rel[1], rel[0]])
    assert c["energy_mps"] == pytest.approx(float(np.hypot(*(v_point - np.asarray(v_ped)))))


def test_the_classes_turn_with_the_scooter():
    north = scooter(yaw=math.pi / 2, x=2.0, y=1.0)
    assert classify_contact((2.0, 2.2), north, (0.0, -1.0), STOP)["class"] == "active-front"
    assert classify_contact((2.35, 1.5), north, (0.0, -1.0), STOP)["class"] == "active-lateral"


class Walkers:
    """A crowd of pedestrians walking at constant velocity: observe(t) -> ids, positions."""

    def __init__(self, starts, velocities):
        self.p0, self.v = np.asarray(starts, float), np.asarray(velocities, float)

    def observe(self, t):
        return np.arange(len(self.p0)), self.p0 + self.v * t


def ride(speed=3.0, n=41, dt=0.05):
    t = np.arange(n) * dt
    return {"t": t, "x": speed * t, "y": np.zeros(n), "yaw": np.zeros(n), "speed": np.full(n, speed)}


def test_time_to_collision_is_the_first_overlap_of_the_projections():
    # a pedestrian standing on the line 10 m ahead of the rear axle: the capsule's front (1.0 m + 0.35 m)
    # reaches their body (0.27 m) when the axle has ridden 10 - 1.62 m at 3 m/s, 2.79 s at t = 0
    crowd = Walkers([[10.0, 0.0]], [[0.0, 0.0]])
    ttc = min_time_to_collision(ride(), crowd, STOP)
    assert ttc == pytest.approx(2.79 - 2.0, abs=0.11)  # the least over the ride: at its last sample, t = 2 s
    beside = Walkers([[10.0, 3.0]], [[0.0, 0.0]])  # 3 m to the side: never
    assert math.isinf(min_time_to_collision(ride(), beside, STOP))
    standing = ride(speed=0.0)  # a scooter at rest has no time to collision
    assert math.isinf(min_time_to_collision(standing, crowd, STOP))


def _every_pedestrian_ttc(rear, yaw, speed, xy, velocity, horizon_s, touching_ahead):
    """time_to_collision's projection with no one left out (the code before it culled the far ones)."""
    from ecas_mj.geometry import segment_distance
    from ecas_mj.types import FOOTPRINT_EXTENT_M, FOOTPRINT_RADIUS_M, PEDESTRIAN_RADIUS
    taus = np.arange(0.0, horizon_s + 1e-9, 0.1)
    h = np.array([math.cos(yaw), math.sin(yaw)])
    axle = rear + speed * taus[:, None] * h
    peds = xy[:, None, :] + velocity[:, None, :] * taus[None, :, None]
    overlap = segment_distance(peds, (axle + FOOTPRINT_EXTENT_M[0] * h)[None],
                               (axle + FOOTPRINT_EXTENT_M[1] * h)[None]) < FOOTPRINT_RADIUS_M + PEDESTRIAN_RADIUS
    if touching_ahead and (overlap[:, 0] & ((xy - rear) @ h > FOOTPRINT_EXTENT_M[1])).any():
        return 0.0
    overlap = overlap[~overlap[:, 0]]
    hits = overlap.any(axis=1)
    return float(taus[np.argmax(overlap[hits], axis=1)].min()) if hits.any() else math.inf


def test_time_to_collision_leaves_out_only_those_who_cannot_reach_the_capsule():
    from ecas_mj.control.emergency import time_to_collision
    rng = np.random.default_rng(0)
    found = set()
    for _ in range(3000):
        n = int(rng.integers(1, 25))
        xy, velocity = rng.uniform(-8, 8, (n, 2)), rng.normal(0, 1.5, (n, 2))
        rear, yaw, speed = rng.uniform(-1, 1, 2), float(rng.uniform(-4, 4)), float(rng.uniform(-1, 6))
        horizon_s, ahead = float(rng.choice([0.5, 5.0])), bool(rng.integers(2))
        ttc = time_to_collision(rear, yaw, speed, xy, velocity, horizon_s, touching_ahead=ahead)
        assert ttc == _every_pedestrian_ttc(rear, yaw, speed, xy, velocity, horizon_s, ahead)
        found.add(math.isinf(ttc))
    assert found == {True, False}


def test_comfort_counts_the_time_over_the_standing_rider_limits():
    dt = 0.05
    gentle = comfort(np.linspace(3.0, 2.0, 60), np.zeros(60), dt)  # 1 m/s in 3 s
    assert gentle["uncomfortable_s"] == 0.0 and gentle["max_decel_mps2"] == pytest.approx(1 / 2.95, rel=0.05)
    hard = comfort(np.r_[np.full(20, 4.0), np.linspace(4.0, 0.0, 15), np.zeros(25)], np.zeros(60), dt)
    assert hard["max_decel_mps2"] > COMFORT["decel_mps2"] and hard["uncomfortable_s"] > 0.3


def test_a_run_reports_at_fault_contacts_beside_the_raw_ones(tmp_path):
    # the scooter rides straight at someone standing on its line: a contact, the scooter's fault
    cfg = small_config(tmp_path, [[[0.0, 7.0, 3.0], [20.0, 7.0, 3.02]]], planner="straight", time_limit=4.0,
                       planning__reference__speed_mode="constant", control__emergency__enabled=False)
    m = run(cfg).metrics
    assert m["n_collisions"] >= 1 and m["n_at_fault"] >= 1
    first = m["collisions"][0]
    assert first["class"] == "stopped-pedestrian" and first["at_fault"] and first["energy_mps"] > 1.0
    assert sum(m["contact_classes"].values()) == m["n_collisions"] and not m["success_no_at_fault"]
    assert m["min_ttc_s"] is not None and m["min_ttc_s"] < 0.95 and not m["ttc_within_bound"]


def test_the_emergency_brake_fires_before_a_contact_and_takes_most_of_its_energy(tmp_path):
    """The same ride straight at a standing pedestrian, the speed plan off: with the emergency brake the scooter
    brakes 0.5 s before it would touch them (logged), and touches them, if at all, far slower."""
    from ecas_mj.config import with_overrides

    cfg = small_config(tmp_path, [[[0.0, 7.0, 3.0], [20.0, 7.0, 3.02]]], planner="straight", time_limit=4.0,
                       planning__reference__speed_mode="constant", control__emergency__enabled=False)
    off = run(cfg).metrics
    on = run(with_overrides(cfg, {"control.emergency.enabled": True})).metrics
    assert off["emergency_brakes"] == 0 and on["emergency_brakes"] >= 1
    first = on["emergency"][0]
    assert first["ttc_s"] < 0.5 and first["speed_mps"] > 2.0
    hit_off = off["collisions"][0]["energy_mps"]
    hit_on = on["collisions"][0]["energy_mps"] if on["collisions"] else 0.0
    assert hit_on < 0.5 * hit_off


def test_side_flips_count_plans_that_turn_to_the_other_side():
    from ecas_mj.metrics import side_flips

    start, goal = np.array([0.0, 0.0]), np.array([20.0, 0.0])
    x = np.linspace(0.0, 6.0, 31)

    def path(side):
        return np.column_stack([x, side * 0.3 * x])  # 3 m along: about 0.9 m to one side

    log = [{"path": path(s)} for s in (1, 1, 0, 1, -1, -1, 0, 1)] + [{"path": None}]
    assert side_flips(log, start, goal) == 2  # left -> right, right -> (straight) -> left
    assert side_flips([{"path": path(1)}, {"path": path(0.05)}], start, goal) == 0  # a small move is straight on


def test_the_emergency_brake_holds_a_stop_for_someone_ahead_but_not_for_someone_walking_into_its_side():
    """At rest, someone touching the capsule ahead of its front end keeps the brake on (riding on would push into
    them); someone walking into its side does not (riding on is the way out of their path: crossing seed 1 with
    0.1 m noise and 20% misses, the brake held the stopped scooter 11 s while a walker pushed it 1 m aside)."""
    from ecas_mj.control.emergency import EmergencyBrake, EmergencyConfig
    from ecas_mj.types import Command, EgoState

    def held(xy, velocity):
        brake = EmergencyBrake(EmergencyConfig())
        brake.see(0.0, np.array([xy]), np.array([velocity]))  # seen at walking pace, then at rest
        brake.step(EgoState(t=0.0, x=0.0, y=0.0, yaw=0.0, speed=0.6), Command(accel=0.0, steer=0.0))
        out = brake.step(EgoState(t=0.05, x=0.0, y=0.0, yaw=0.0, speed=0.0), Command(accel=1.0, steer=0.0))
        return out.accel < 0.0

    assert held([1.4, 0.0], [0.0, 0.0])  # standing just ahead of the front, touching it
    assert not held([0.5, 0.55], [0.0, -1.0])  # touching the deck's side, walking into it
    assert not held([0.5, 3.0], [0.0, 0.0])  # nobody near
