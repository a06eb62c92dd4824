"""The MPC on the MuJoCo scooter: lane-change tracking bound, fallback under a forced solver failure,
the identified model still fitting the scooter, the tuning script and the track command."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from conftest import REPO
from ecas_mj.cli import main
from ecas_mj.control.registry import load_tracker
from ecas_mj.testbench.identification import open_loop_check
from ecas_mj.control.paths import builtin_path
from ecas_mj.control.tracking import TrackingConfig, run_tracking
from ecas_mj.testbench.tracking import track
from ecas_mj.control.vehicle_model import load_schedule


def test_mpc_follows_the_lane_change_on_the_mujoco_scooter():
    result = track("lane-change", "mpc", 3.0, plant="mujoco")
    assert result.completed, result.reason
    assert result.cross_track_rms_m <= 0.05  # the acceptance bar (measured: ~0.01 m)
    assert result.cross_track_max_m <= 0.12
    assert result.heading_rms_rad <= 0.05
    assert result.speed_rms_mps <= 0.05
    assert max(abs(r) for r in result.trajectory["roll"]) < 0.3  # a 1.5 m lane change, no wild leaning


def test_forced_solver_failure_replays_the_plan_then_stops_the_scooter(monkeypatch):
    from ecas_mj.control.mpc import MPCConfig
    from ecas_mj.sim.plant import TRACKING_AREA, ScooterPlant

    # no wall-clock deadline: on a loaded machine a slow solve would count as a failure before fail_from
    tracker = load_tracker("mpc", config=MPCConfig(timeout_clock="none"))
    plant = ScooterPlant(TRACKING_AREA)
    fail_from = 2.0  # s: from this control step on, every solver call crashes
    real_solver = tracker._solver
    broken = {"now": False}

    class Broken:
        def __call__(self, **kwargs):
            if broken["now"]:
                raise RuntimeError("forced failure")
            return real_solver(**kwargs)

        def stats(self):
            return real_solver.stats()

    monkeypatch.setattr(tracker, "_solver", Broken())
    log = []

    def on_step(t, ego, command, trk):
        log.append((t, ego.speed, ego.roll, command.accel, command.steer, trk.status.mode, trk.status.failures))
        broken["now"] = t + 0.05 >= fail_from - 1e-9

    ref = builtin_path("straight", 3.0)
    run_tracking(tracker, plant, ref, "straight", "mujoco", TrackingConfig(time_margin=0.0), on_control_step=on_step)
    t = np.array([r[0] for r in log])
    modes = [r[5] for r in log]
    assert all(m == "ok" for m, tt in zip(modes, t) if tt < fail_from - 1e-9)
    after = [(tt, m) for tt, m in zip(t, modes) if tt >= fail_from - 1e-9]
    shift_window = tracker.config.max_shift_time
    assert [m for tt, m in after if tt <= fail_from + shift_window - 0.05] == ["shifted"] * sum(1 for tt, _ in after if tt <= fail_from + shift_window - 0.05)
    assert all(m == "stop" for tt, m in after if tt > fail_from + shift_window + 0.05)
    # every command finite and inside the limits; braking at the controlled-stop rate
    lim = tracker.config.limits
    for _, _, _, accel, steer, _, _ in log:
        assert math.isfinite(accel) and math.isfinite(steer)
        assert -lim.max_decel <= accel <= lim.max_accel and abs(steer) <= lim.max_steer
    stop_acc = [r[3] for r in log if r[5] == "stop" and r[1] > 0.3]
    assert stop_acc and all(a == pytest.approx(-tracker.config.stop_decel) for a in stop_acc)
    # the scooter comes to a stop upright (the rider puts a foot down) rather than falling
    assert log[-1][1] < 0.2
    assert max(abs(r[2]) for r in log) < 0.35
    assert not plant.fallen()


def test_identified_model_still_predicts_the_scooter():
    # guards the committed parameters against a changed scooter or low-level layer: rerun
    # scripts/identify_vehicle.py when this fails
    check = open_loop_check({"scheduled": load_schedule()}, np.random.default_rng(7), segments=6)
    assert check["scheduled"]["final_mean_m"] < 0.25
    assert check["scheduled"]["heading_final_mean_rad"] < 0.08


def test_tuning_script_runs_a_few_trials(tmp_path):
    out = tmp_path / "tuned.json"
    proc = subprocess.run([sys.executable, str(REPO / "scripts" / "tune_mpc.py"), "--trials", "2", "--minutes", "2",
                           "--plant", "kinematic", "--suite", "small", "--out", str(out)],
                          capture_output=True, text=True, timeout=300, cwd=REPO)
    assert proc.returncode == 0, proc.stderr[-2000:]
    record = json.loads(out.read_text())
    assert record["tuning"]["trials"] == 2
    assert np.isfinite(record["tuning"]["best_objective"])
    assert "run longer" in proc.stdout
    from ecas_mj.control.mpc import load_mpc_config

    cfg = load_mpc_config(out)  # the written config is what the track command reads
    assert cfg.horizon == 20


def test_track_command_writes_the_json_report(tmp_path, capsys):
    csv = tmp_path / "path.csv"
    xs = np.arange(0.0, 15.01, 0.5)
    csv.write_text("x,y\n" + "\n".join(f"{x:.2f},{0.5 * math.sin(x / 3):.4f}" for x in xs) + "\n")
    out = tmp_path / "report.json"
    assert main(["track", "--path-file", str(csv), "--controller", "mpc", "--speed", "3", "--json", str(out)]) == 0
    report = json.loads(out.read_text())
    for key in ("cross_track_rms_m", "cross_track_max_m", "heading_rms_rad", "speed_rms_mps", "completed", "solve_ms"):
        assert key in report
    assert report["completed"] is True and report["cross_track_rms_m"] < 0.1
    assert set(report["solve_ms"]) >= {"median", "p95", "max"}
    assert main(["track", "--path", "lane-change", "--controller", "stanley", "--plant", "kinematic", "--json", str(out)]) in (0, 1)
    assert json.loads(out.read_text())["solve_ms"] is None
    assert "cross-track RMS" in capsys.readouterr().out
