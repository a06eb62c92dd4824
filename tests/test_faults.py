"""Fault injection (ecas_mj.faults): each injected failure gets its fallback, is logged, and the ride goes on."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ecas_mj.control.base import ActuationLimits
from ecas_mj.faults import FaultConfig, advance
from ecas_mj.loop import run
from ecas_mj.perception import Perception, PerceptionConfig
from ecas_mj.types import Command

from test_loop import small_config

WALKER = [[[0.0, 7.0, 0.5], [6.0, 7.0, 5.5]]]  # crosses the sidewalk ahead of the scooter


def test_advance_moves_an_old_prediction_along_its_own_positions():
    pred = np.stack([np.c_[np.arange(1, 13) * 0.4, np.zeros(12)]])  # 1 m/s along x, 0.4 s steps
    out, found = advance(pred, np.array([7]), np.array([7, 9]), 0.4, 0.4)
    assert found.tolist() == [True, False]
    np.testing.assert_allclose(out[0, :, 0], np.arange(2, 14) * 0.4, atol=1e-12)  # one step on, the last continued
    assert np.isnan(out[1]).all()


def test_braking_is_limited_in_a_lean():
    lim = ActuationLimits()
    assert lim.decel_limit(0.0) == lim.max_decel == lim.decel_limit(-lim.lean_roll)
    assert lim.decel_limit(2 * lim.lean_roll) == pytest.approx(lim.lean_decel)
    assert lim.decel_limit(-0.5) == pytest.approx(lim.lean_decel)
    assert lim.max_decel > lim.decel_limit(1.5 * lim.lean_roll) > lim.lean_decel
    cmd = lim.in_lean(Command(accel=-3.5, steer=0.1), 0.3)
    assert cmd.accel == pytest.approx(-lim.lean_decel) and cmd.steer == 0.1
    assert lim.in_lean(Command(accel=1.0, steer=0.0), 0.3).accel == 1.0  # accelerating is not limited


def test_fault_config_is_checked():
    with pytest.raises(ValueError, match="faults.predictor"):
        FaultConfig(predictor="sometimes")
    with pytest.raises(ValueError, match="mpc_fail_steps"):
        FaultConfig(mpc_fail_steps=-1)
    assert FaultConfig(start_s=1.0, duration_s=2.0).active(1.0) and not FaultConfig(start_s=1.0, duration_s=2.0).active(3.0)


@pytest.mark.parametrize("fault, response", [("raise", "cv-fallback"), ("nan", "cv-fallback"), ("late", "stale-prediction")])
def test_a_failing_predictor_falls_back_and_the_ride_goes_on(tmp_path, fault, response):
    cfg = small_config(tmp_path, WALKER, predictor="cv", faults__predictor=fault, faults__start_s=0.4,
                       faults__duration_s=1.2)
    m = run(cfg).metrics
    # re-plans every 0.4 s from 0.4 s to 1.6 s (exclusive): three
    assert m["fault_responses"] == {f"prediction:{response}": 3}
    assert all(0.4 - 1e-9 <= f["t"] < 1.6 for f in m["faults"])
    assert m["outcome"] == "goal"


def test_a_planner_that_keeps_failing_ends_in_a_controlled_stop(tmp_path):
    cfg = small_config(tmp_path, [], faults__planner="raise", faults__start_s=0.4, faults__duration_s=60.0,
                       faults__hold_s=0.8, time_limit=6.0)
    result = run(cfg)
    m, r = result.metrics, result.records
    kinds = [f["response"] for f in m["faults"]]
    assert kinds[:2] == ["hold", "hold"] and set(kinds[2:]) == {"stop"}  # 0.4 and 0.8 s held, then a stop
    assert m["outcome"] == "time limit" and not m["fallen"]
    stopped = r["t"] > 0.4 + 0.8 + 2.5 / 2.0 + 1.0  # once it has had time to brake from 2.5 m/s at 2 m/s^2
    assert np.abs(r["speed"][stopped]).max() < 0.15
    braking = (r["t"] > 1.25) & (r["speed"] > 0.3)
    assert braking.any() and r["accel_cmd"][braking].max() <= -1.9  # at the stop's deceleration (2 m/s^2)


def test_failing_mpc_solves_take_its_fallback_for_exactly_those_steps(tmp_path):
    cfg = small_config(tmp_path, [], faults__mpc_fail_steps=30, faults__start_s=1.0)
    result = run(cfg)
    m = result.metrics
    control = [f for f in m["faults"] if f["stage"] == "control"]
    assert len(control) == 30 and control[0]["t"] == pytest.approx(1.0)
    modes = [f["response"] for f in control]
    assert modes[0] == "shifted" and modes[-1] == "stop"  # the last plan replayed for max_shift_time, then a stop
    assert m["outcome"] == "goal" and not m["fallen"]
    after = result.records["tracker_mode"][result.records["t"] > 1.0 + 30 * 0.05 + 1e-9]
    assert set(after.tolist()) == {"ok"}  # solves succeed again once the fault is over


def test_an_occluded_pedestrian_is_missed_for_the_whole_burst():
    class One:
        def observe(self, t):
            return np.array([3]), np.array([[1.0, 0.0]])

    cfg = PerceptionConfig(occlusion_prob=0.3, occlusion_s=1.0, tracks=PerceptionConfig().tracks.__class__(enabled=False))
    perception = Perception(cfg, np.random.default_rng(1))
    seen = [len(perception.detect(One(), 0.1 * k, np.zeros(2))[0]) for k in range(200)]
    runs, count = [], 0
    for s in seen:  # (a burst still running at the end is not counted)
        if s == 0:
            count += 1
        elif count:
            runs.append(count)
            count = 0
    assert runs and min(runs) >= 10  # at 0.1 s steps, every occlusion hides them for at least 1 s


def test_latency_is_made_up_for_by_the_tracks():
    class Walker:
        def observe(self, t):
            return np.array([1]), np.array([[1.2 * t, 0.0]])

    late = Perception(PerceptionConfig(latency_s=0.3), np.random.default_rng(0))
    assert late.filter is not None  # tracks on: the perception is not perfect
    raw = Perception(PerceptionConfig(latency_s=0.3, tracks=PerceptionConfig().tracks.__class__(enabled=False)),
                     np.random.default_rng(0))
    for k in range(30):
        t = 0.4 * k
        _, xy_late = late.detect(Walker(), t, np.zeros(2))
        _, xy_raw = raw.detect(Walker(), t, np.zeros(2))
    assert xy_raw[0, 0] == pytest.approx(1.2 * (t - 0.3))  # as detected, 0.3 s old
    assert abs(xy_late[0, 0] - 1.2 * t) < 0.02  # the filter's velocity brings it to now
    assert math.isfinite(xy_late[0, 1])


def test_the_lean_limit_keeps_a_recorded_fall_upright():
    """The 20 Hz commands of a loop ride that fell with nobody near (braking 3.5 m/s^2 at a 15 deg lean,
    4.8 m/s), replayed on the MuJoCo scooter: as asked it falls; with the braking a lean allows it does not."""
    from pathlib import Path

    from ecas_mj.sim.plant import ScooterPlant

    rec = np.load(Path(__file__).parent / "data" / "lean_braking_replay.npz")
    limits = ActuationLimits()

    def ride(limited):
        plant = ScooterPlant((-60.0, -60.0, 60.0, 60.0))
        plant.reset(*rec["start"])
        every = int(round(0.05 / plant.physics_dt))
        for k in range(int(round((rec["t"][-1] + 1.0) / plant.physics_dt))):
            if k % every == 0:
                ego = plant.ego_state()
                j = min(k // every, len(rec["t"]) - 1)
                cmd = Command(accel=float(rec["accel"][j]), steer=float(rec["steer"][j]))
                plant.apply(limits.in_lean(cmd, ego.roll) if limited else cmd)
                if plant.fallen():
                    return True
            plant.step()
        return False

    assert ride(limited=False)
    assert not ride(limited=True)
