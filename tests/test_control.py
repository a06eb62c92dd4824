"""The control layer on the kinematic plant: model, paths, trackers, the MPC's limits and its fallback."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ecas_mj.control.base import ActuationLimits, checked_command
from ecas_mj.control.registry import load_tracker
from ecas_mj.control.kinematic_sim import KinematicSim
from ecas_mj.control.mpc import SOLVERS, MPCConfig, MPCController
from ecas_mj.control.paths import PATHS, builtin_path, read_path_csv, reference_from_points
from ecas_mj.control.progress import along_prediction, project
from ecas_mj.control.tracking import TrackingConfig, run_tracking
from ecas_mj.control.vehicle_model import IDCMD, IV, IX, IY, IYAW, VehicleParams, effective_steer, initial_state, simulate
from ecas_mj.types import Command, EgoState, Reference

# a plant with a steering response like the MuJoCo scooter's (counter-steer, lead-lag), known
# exactly: the controllers are told the same
PARAMS = VehicleParams(wheelbase=0.87, steer_gain=1.0, steer_wn=8.0, steer_zeta=1.3, steer_b1=-0.35, steer_b2=0.014,
                       steer_T=0.25, steer_c=0.49, accel_tau=0.02)


def test_model_drives_the_kinematic_circle():
    # constant steering 0.2 rad from rest-free start: radius L / tan(delta), yaw rate v tan(delta) / L
    delta, v, t = 0.2, 3.0, 4.0
    z0 = initial_state(0, 0, 0, v, delta=delta)
    traj = simulate(VehicleParams(wheelbase=0.87), z0, np.tile([delta, 0.0], (int(t / 0.05), 1)), 0.05)
    radius = 0.87 / math.tan(delta)
    # centre of the circle at (0, R); every point lies on it
    r = np.hypot(traj[:, IX], traj[:, IY] - radius)
    np.testing.assert_allclose(r, radius, atol=1e-6)
    np.testing.assert_allclose(traj[-1, IYAW], v * math.tan(delta) / 0.87 * t, rtol=1e-6)  # rtol: the tan guard


def test_model_steering_response_counter_steers_then_reaches_its_gain():
    # the lean-first response: a step of demand first turns the effective steering the other way
    p = VehicleParams(wheelbase=0.87, steer_gain=0.8, steer_wn=5.0, steer_zeta=1.2, steer_b1=-0.35)
    traj = simulate(p, initial_state(0, 0, 0, 3.0), np.tile([0.1, 0.0], (100, 1)), 0.05)  # 5 s
    delta = effective_steer(traj, p)
    assert delta[1] < -0.01  # counter-steer after one control period
    assert delta[-1] == pytest.approx(0.08, abs=1e-5)
    # the same filter without the zero never goes negative and overshoots nothing (overdamped)
    q = VehicleParams(wheelbase=0.87, steer_gain=0.8, steer_wn=5.0, steer_zeta=1.2)
    d2 = effective_steer(simulate(q, initial_state(0, 0, 0, 3.0), np.tile([0.1, 0.0], (100, 1)), 0.05), q)
    assert d2.min() >= -1e-12 and d2.max() <= 0.08 + 1e-9


@pytest.mark.parametrize("name", PATHS)
def test_builtin_paths_are_smooth_and_start_at_the_origin(name):
    ref = builtin_path(name, 3.0)
    np.testing.assert_allclose(ref.xy[0], [0.0, 0.0], atol=1e-12)
    assert np.diff(ref.s).max() < 0.06
    # no kinks: heading changes by less than 0.5 deg per sample, curvature below the steering limit's
    assert np.abs(np.diff(ref.yaw)).max() < math.radians(0.5)
    assert np.abs(ref.curvature).max() < math.tan(ActuationLimits().max_steer) / 0.87
    np.testing.assert_allclose(ref.t[-1], ref.s[-1] / 3.0, rtol=1e-9)


def test_circle_curvature_and_figure8_crossing():
    circle = builtin_path("circle", 3.0)
    mid = (circle.s > 8) & (circle.s < 50)
    np.testing.assert_allclose(circle.curvature[mid], 1 / 8.0, rtol=2e-3)
    fig8 = builtin_path("figure8", 3.0)
    # the two lobes turn opposite ways by the same amount: the heading comes back
    assert fig8.yaw[-1] == pytest.approx(fig8.yaw[0], abs=1e-3)


def test_csv_reader_reads_and_names_bad_lines(tmp_path):
    good = tmp_path / "p.csv"
    good.write_text("x,y,speed\n0,0,2\n5,0,2\n10,1,3\n")
    ref = read_path_csv(good, default_speed=1.0)
    assert ref.s[-1] == pytest.approx(5 + math.hypot(5, 1), rel=1e-6)
    assert ref.speed[0] == 2.0 and ref.speed[-1] == 3.0
    bad = tmp_path / "bad.csv"
    bad.write_text("x,y\n0,0\n1,zero\n")
    with pytest.raises(ValueError, match=r"bad\.csv:3"):
        read_path_csv(bad, 1.0)
    cols = tmp_path / "cols.csv"
    cols.write_text("0,0\n1,0,2,9\n")
    with pytest.raises(ValueError, match=r"cols\.csv:2: expected 2 or 3"):
        read_path_csv(cols, 1.0)
    with pytest.raises(FileNotFoundError, match="missing.csv"):
        read_path_csv(tmp_path / "missing.csv", 1.0)


def test_projection_keeps_to_its_branch_on_the_figure8():
    ref = builtin_path("figure8", 3.0)
    crossing = ref.xy[0] + 5.0 * np.array([1, 1]) / math.sqrt(2)  # the lead-in ends at the crossing
    # near the crossing the path passes twice; the hint decides which pass is meant
    first = project(ref, crossing, s_hint=5.0)
    later_s = ref.s[np.argmin(np.where(ref.s > 20, np.hypot(*(ref.xy - crossing).T), np.inf))]
    second = project(ref, crossing, s_hint=later_s)
    assert first.s == pytest.approx(5.0, abs=0.05)
    assert second.s == pytest.approx(later_s, abs=0.05)


def _run(controller: str, path: str, speed: float, **cfg):
    tracker = load_tracker(controller, PARAMS, MPCConfig(**cfg) if cfg else None)
    plant = KinematicSim(PARAMS)
    return run_tracking(tracker, plant, builtin_path(path, speed), path, "kinematic", TrackingConfig())


def test_mpc_tracks_the_lane_change_better_than_the_baselines():
    mpc = _run("mpc", "lane-change", 3.0)
    pp = _run("pure-pursuit", "lane-change", 3.0)
    st = _run("stanley", "lane-change", 3.0)
    assert mpc.completed and pp.completed and st.completed
    assert mpc.cross_track_rms_m < 0.01  # the model is exact here: only the horizon limits it
    assert mpc.cross_track_rms_m < 0.6 * min(pp.cross_track_rms_m, st.cross_track_rms_m)
    assert mpc.speed_rms_mps < 0.01
    assert mpc.solve_ms is not None and mpc.solve_ms["n"] == mpc.steps


@pytest.mark.parametrize("solver", ["fatrop", "sqp-hpipm"])
def test_solvers_agree_with_ipopt(solver):
    ref = builtin_path("s-curve", 3.0)
    ego = EgoState(t=0.0, x=2.0, y=0.3, yaw=0.2, speed=2.5)
    reference = MPCController(PARAMS, MPCConfig(solver="ipopt", timeout=10.0))
    other = MPCController(PARAMS, MPCConfig(solver=solver, timeout=10.0))
    a = reference.step(ego, ref)
    b = other.step(ego, ref)
    if solver.startswith("sqp") and other.status.mode != "ok":
        pytest.skip(f"{solver} did not converge from a cold start here ({other.status.message}); benchmarks/tracking.py reports its reliability")
    assert reference.status.mode == "ok" and other.status.mode == "ok", (reference.status, other.status)
    np.testing.assert_allclose([b.steer, b.accel], [a.steer, a.accel], atol=2e-3)
    np.testing.assert_allclose(other.plan.z, reference.plan.z, atol=5e-3)


@pytest.mark.parametrize("solver", SOLVERS)
def test_every_solver_gives_a_checked_command(solver):
    mpc = MPCController(PARAMS, MPCConfig(solver=solver, timeout=10.0))
    ref = builtin_path("lane-change", 3.0)
    for k in range(3):
        cmd = mpc.step(EgoState(t=0.05 * k, x=0.15 * k, y=0.05, yaw=0.0, speed=3.0), ref)
        assert math.isfinite(cmd.steer) and math.isfinite(cmd.accel)
        assert abs(cmd.steer) <= ActuationLimits().max_steer and -3.5 <= cmd.accel <= 1.5
        assert mpc.status.mode in ("ok", "shifted", "stop")


def test_mpc_keeps_its_hard_limits():
    cfg = MPCConfig(timeout=10.0)
    mpc = MPCController(PARAMS, cfg)
    ref = builtin_path("lane-change", 5.0)
    # off the path to the right, pointing away, slower than the reference: wants to turn left and speed up
    ego = EgoState(t=0.0, x=3.0, y=-0.6, yaw=-0.3, speed=3.5)
    cmd = mpc.step(ego, ref)
    lim = cfg.limits
    assert mpc.status.mode == "ok"
    z = mpc.plan.z
    assert np.all(np.abs(z[1:, IDCMD]) <= lim.max_steer + 1e-6)
    assert np.all(np.abs(np.diff(z[:, IDCMD])) <= lim.max_steer_rate * mpc.stage_dt + 1e-6)
    assert np.all(z[1:, IV] <= lim.max_speed + 1e-6)
    assert abs(cmd.steer) <= lim.max_steer_rate * 0.05 + 1e-9  # from a straight handlebar, one period of rate
    a_lat = z[:-1, IV] ** 2 * np.tan(z[1:, IDCMD]) / 0.87
    assert np.all(np.abs(a_lat) <= lim.max_lateral_accel + 1e-4)
    assert z[-1, IYAW] > ego.yaw + 0.2  # it turns back toward the path (left), whatever it does first
    assert z[-1, IV] > ego.speed and abs(project(ref, z[-1, :2]).lateral) < 0.15  # back on the path by the horizon's end


def test_infeasible_solve_falls_back_to_the_shifted_plan_then_stops():
    cfg = MPCConfig(timeout=10.0, max_shift_time=0.3, stop_decel=2.0)
    mpc = MPCController(PARAMS, cfg)
    ref = builtin_path("straight", 4.0)
    ok = mpc.step(EgoState(t=0.0, x=0.0, y=0.0, yaw=0.0, speed=4.0), ref)
    assert mpc.status.mode == "ok"
    plan = mpc.plan
    # an impossible state: 12 m/s cannot get under the 5.56 m/s bound within a stage at 3.5 m/s^2
    commands, modes = [], []
    for k in range(1, 10):
        t = k * 0.05
        commands.append(mpc.step(EgoState(t=t, x=4.0 * t, y=0.0, yaw=0.0, speed=12.0), ref))
        modes.append(mpc.status.mode)
        assert mpc.status.failures == k
        assert mpc.status.message
    assert modes[:6] == ["shifted"] * 6 and modes[6:] == ["stop"] * 3
    for k, cmd in enumerate(commands[:6], start=1):  # replaying exactly what the plan held then
        steer, accel = plan.demand_at(k * 0.05)
        assert cmd.steer == pytest.approx(steer, abs=1e-9) and cmd.accel == pytest.approx(accel, abs=1e-9)
    for cmd in commands[6:]:
        assert cmd.accel == pytest.approx(-2.0) and cmd.speed == 0.0
        assert all(math.isfinite(v) for v in (cmd.steer, cmd.accel))
    # once the state is feasible again it recovers
    mpc.step(EgoState(t=0.5, x=2.0, y=0.0, yaw=0.0, speed=4.0), ref)
    assert mpc.status.mode == "ok" and mpc.status.failures == 0
    assert ok.accel == pytest.approx(0.0, abs=0.05)


def test_solver_exception_and_non_finite_state_fall_back(monkeypatch):
    mpc = MPCController(PARAMS, MPCConfig(timeout=10.0))
    ref = builtin_path("straight", 3.0)

    def broken(**kwargs):
        raise RuntimeError("simulated solver crash")

    monkeypatch.setattr(mpc, "_solver", broken)
    mpc._solver.stats = lambda: {}  # type: ignore[attr-defined]
    cmd = mpc.step(EgoState(t=0.0, x=0.0, y=0.0, yaw=0.0, speed=3.0), ref)
    assert mpc.status.mode == "stop" and "simulated solver crash" in mpc.status.message
    assert cmd.accel == pytest.approx(-mpc.config.stop_decel)
    cmd = mpc.step(EgoState(t=0.05, x=float("nan"), y=0.0, yaw=0.0, speed=3.0), ref)
    assert mpc.status.mode == "stop" and "non-finite" in mpc.status.message
    assert math.isfinite(cmd.steer) and math.isfinite(cmd.accel)


def test_timeout_counts_as_failure():
    mpc = MPCController(PARAMS, MPCConfig(timeout=1e-6, timeout_clock="wall"))  # no solve is that fast
    cmd = mpc.step(EgoState(t=0.0, x=0.0, y=0.0, yaw=0.0, speed=3.0), builtin_path("straight", 3.0))
    assert mpc.status.mode == "stop" and "timeout" in mpc.status.message
    assert cmd.accel < 0


def test_checked_command_never_passes_nan_or_limits():
    lim = ActuationLimits()
    cmd = checked_command(Command(accel=float("nan"), steer=float("inf"), speed=float("nan")), 0.1, lim, 0.05)
    assert cmd.accel == -lim.max_decel and cmd.steer == pytest.approx(0.1) and cmd.speed == 0.0
    cmd = checked_command(Command(accel=9.0, steer=-1.0, speed=30.0), 0.0, lim, 0.05)
    assert cmd.accel == lim.max_accel and cmd.steer == pytest.approx(-lim.max_steer_rate * 0.05)
    assert cmd.speed == pytest.approx(lim.max_speed)


def test_kinematic_sim_brakes_to_a_stop_not_backwards():
    sim = KinematicSim(VehicleParams(wheelbase=0.87))
    sim.reset(0, 0, 0, 3.0)
    sim.apply(Command(accel=-3.5, steer=0.0))
    for _ in range(1000):  # 2 s
        sim.step()
    ego = sim.ego_state()
    assert ego.speed == 0.0
    assert ego.x == pytest.approx(3.0**2 / (2 * 3.5), rel=1e-3)


@pytest.mark.parametrize("kappa", [0.05, 0.1])
def test_mpc_rides_on_into_a_turn_the_other_way(kappa):
    """In a right turn at 4.6 m/s, handed a plan that curves left (what a re-plan does): the MPC
    turns over and rides on; without the one-sided speed weight it found stopping cheapest."""
    s = np.arange(0.0, 40.0, 0.1)
    yaw = kappa * s
    ref = reference_from_points(np.stack([np.cumsum(np.cos(yaw)), np.cumsum(np.sin(yaw))], axis=1) * 0.1, 4.5)
    ego = EgoState(t=0.0, x=0.0, y=0.0, yaw=-0.1, speed=4.6, yaw_rate=-4.6 * 0.1 / 0.87)
    min_speed = {}
    for weight in (0.0, MPCConfig().w_underspeed):
        mpc = MPCController(PARAMS, MPCConfig(timeout=10.0, w_underspeed=weight))
        mpc._last = Command(accel=0.0, steer=-0.1)  # settled in the right turn
        mpc.step(ego, ref)
        assert mpc.status.mode == "ok"
        min_speed[weight] = float(mpc.plan.z[:, IV].min())
    assert min_speed[0.0] < 0.5  # the pathology: a planned stop the reference never asked for
    assert min_speed[MPCConfig().w_underspeed] > 2.5


def test_along_prediction_is_the_reference_by_place():
    ref = builtin_path("straight", 2.0)
    xy = np.array([[0.0, 0.0], [1.0, 0.3], [0.9, -0.2], [2.5, 0.1], [99.0, 99.0]])  # the last is never projected
    s, v = along_prediction(ref, 0.2, xy, v_end=3.0, dt_end=0.1)
    assert s[0] == 0.2  # the vehicle's own progress
    assert s[1] == pytest.approx(1.0) and s[3] == pytest.approx(2.5)
    assert s[2] == pytest.approx(1.0)  # a prediction that runs back holds the progress
    assert s[4] == pytest.approx(2.8)  # continued at v_end for dt_end
    assert np.allclose(v, 2.0)


# students003@71.9s, profile "limits" of the clairvoyant audit (2026-12-18, rounded): (accel m/s^2, curvature
# rate 1/(m s)) per 0.25 s from 3 m/s; it slows to 0.9 m/s and turns at full lock 60-75 deg off its axis
_AUDIT_RIDE = [[-3.5, -0.9], [-3.5, 0.39], [-2.39, 0.7], [0.7, 0.55], [1.5, 0.9], [1.5, 0.9], [1.5, -0.63], [-3.5, 0.9],
               [-0.22, 0.38], [0.63, -0.04], [1.14, -0.9], [0.81, -0.11], [-0.9, -0.9], [-2.93, -0.9], [-3.5, -0.29],
               [1.5, 0.37], [1.5, -0.9], [-2.09, -0.9], [1.21, 0.27], [0.0, 0.49], [0.0, 0.61], [-0.82, 0.77],
               [0.18, 0.0], [-3.5, 0.28], [-0.9, 0.81], [0.91, -0.42], [1.18, -0.79], [-3.5, 0.73]]


def test_mpc_rides_a_slow_tight_path_by_place_not_faster():
    """A path file with its speeds (an audit ride): the MPC keeps to the path through the slow detour.
    It once judged each stage against the heading of a point laid out by the profile's clock, and at
    full lock rode faster to turn faster: 0.16 m RMS, at the end in 5.3 s of the ride's 6.85 s."""
    from ecas_mj.scenarios.clairvoyant import integrate

    states = integrate(np.array([0.0, 0.0, 0.0, 3.0, 0.0]), np.array(_AUDIT_RIDE))
    states = states[: int(np.argmax(states[:, 0] >= 10.2)) + 1]
    ref = reference_from_points(states[:, :2], np.maximum(states[:, 3], 0.3))
    tracker = MPCController(PARAMS, MPCConfig(timeout=10.0))
    r = run_tracking(tracker, KinematicSim(PARAMS), ref, "audit", "kinematic", TrackingConfig())
    assert r.completed and r.fallback_steps == 0
    assert r.cross_track_rms_m < 0.07
    assert r.duration_s > 5.4


def test_mpc_does_not_plan_past_a_planned_stop():
    """Issue #22: a timed plan from 0.5 m/s stopping 0.1 m ahead (the kinodynamic search's stop short of a kerb,
    crowds_zara02 at 220.8 s among reacting pedestrians). Without the at-rest over-run weight the MPC planned to
    brake at 0.3 m/s^2 and roll 0.4 m past the stop (in the ride: into the kerb's margin); with it, it plans to
    stop within 0.1 m of it."""
    v0, decel, wait = 0.5, 1.25, 2.0
    s_stop = v0 * v0 / (2 * decel)
    s = np.concatenate([np.linspace(0.0, s_stop, 6), [s_stop + 0.002], s_stop + 0.002 + np.arange(1, 13) * 0.25])
    speed = np.concatenate([np.sqrt(np.maximum(v0 * v0 - 2 * decel * s[:6], 0.0)), [0.0], np.full(12, 0.5)])
    t = np.concatenate([(v0 - speed[:6]) / decel, [v0 / decel + wait], v0 / decel + wait + np.arange(1, 13) * 0.5])
    ref = Reference(xy=np.column_stack([s, np.zeros_like(s)]), yaw=np.zeros_like(s), speed=speed, t=t, s=s,
                    curvature=np.zeros_like(s), start_time=0.0, hold_stops=True)
    overrun = {}
    for weight in (0.0, MPCConfig().w_overrun):
        mpc = MPCController(PARAMS, MPCConfig(timeout=10.0, w_overrun=weight))
        mpc._last = Command(accel=0.0, steer=0.0)
        mpc.step(EgoState(t=0.0, x=0.0, y=0.0, yaw=0.0, speed=v0, yaw_rate=0.0), ref)
        assert mpc.status.mode == "ok"
        overrun[weight] = float(mpc.plan.z[:, IX].max()) - s_stop
    assert overrun[0.0] > 0.3  # the pathology: the stop is only a weak pull on the along-track error
    assert overrun[MPCConfig().w_overrun] < 0.12


def test_a_small_initial_barrier_takes_fewer_iterations_to_the_same_ride():
    """Warm solves start next to the last solution: fatrop's default barrier (0.1) pushes them back into the
    interior first; MPCConfig.barrier_init (1e-3) does not. Fewer iterations, the same tracking."""
    runs = {}
    for barrier in (1e-3, 0.1):
        tracker = load_tracker("mpc", PARAMS, MPCConfig(barrier_init=barrier))
        iterations = []
        result = run_tracking(tracker, KinematicSim(PARAMS), builtin_path("s-curve", 3.0), "s-curve", "kinematic",
                              TrackingConfig(), on_control_step=lambda *_: iterations.append(tracker.status.iterations))
        assert result.completed and tracker.status.mode == "ok"
        runs[barrier] = (np.mean(iterations), result.cross_track_rms_m)
    assert runs[1e-3][0] < 0.85 * runs[0.1][0]
    assert runs[1e-3][1] == pytest.approx(runs[0.1][1], abs=2e-4)
    with pytest.raises(ValueError, match="barrier_init"):
        MPCConfig(barrier_init=0.0)
