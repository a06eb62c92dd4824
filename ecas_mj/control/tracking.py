"""Run a tracker on a plant (the MuJoCo scooter, or the kinematic bicycle) along a path and score it.

The loop: every physics step the plant advances (the low-level layer runs inside the plant at the
physics rate); every control period the tracker reads the EgoState and issues a Command that is
held until the next one. Metrics are taken at the control rate against the reference path, at
the rear-axle point the EgoState describes:

    cross_track_rms_m / cross_track_max_m   signed distance from the path
    heading_rms_rad                         yaw minus the path heading at the closest point
    speed_rms_mps                           speed minus the reference speed there
    completed                               the vehicle reached the end of the path (progress),
                                            without leaving it by more than ``max_offset`` m or falling
    solve_ms                                median / p95 / max of the optimiser's wall time (MPC)
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Protocol

import numpy as np

from ecas_mj.control.base import Tracker
from ecas_mj.control.progress import check_reference, project
from ecas_mj.types import Command, EgoState


class Plant(Protocol):
    """What the loop needs of a simulated vehicle."""

    physics_dt: float  # s

    def reset(self, x: float, y: float, yaw: float, speed: float) -> None: ...

    def apply(self, command: Command) -> None: ...

    def step(self) -> None: ...

    def fallen(self) -> bool: ...

    def ego_state(self) -> EgoState: ...


@dataclass(frozen=True)
class TrackingConfig:
    """Settings of one tracking run."""

    control_dt: float = 0.05  # s, the tracker's period (20 Hz)
    max_offset: float = 3.0  # m, farther than this from the path ends the run as not completed
    max_roll: float = 1.0  # rad, a lean beyond this is a fall (ends the run)
    time_margin: float = 10.0  # s, the run is given 1.5 x the reference's duration plus this
    record_every: int = 1  # keep every n-th control step in the trajectory


@dataclass
class TrackingResult:
    """Scores and trajectory of one run."""

    controller: str
    path: str
    speed: float  # m/s, reference speed
    plant: str
    cross_track_rms_m: float
    cross_track_max_m: float
    heading_rms_rad: float
    speed_rms_mps: float
    completed: bool
    duration_s: float  # s, simulated time until completion or abort
    reason: str  # why the run ended
    solve_ms: dict | None  # {"median", "p95", "max", "n"} wall ms (and "cpu_*": thread CPU ms; "iterations_mean",
    # "iterations_max": the optimiser's iterations a step), or None for a tracker without a solver
    fallback_steps: int  # control steps in a fallback mode (MPC)
    steps: int  # control steps
    effort: dict = field(default_factory=dict)  # rms steering rate [rad/s], rms jerk [m/s^3] of the demands
    trajectory: dict = field(default_factory=dict, repr=False)  # per control step: t, x, y, yaw, speed, lateral, roll, steer, accel, mode, solve_ms

    def summary(self) -> dict:
        """Everything but the trajectory (what the JSON report and the benchmark tables hold)."""
        out = asdict(self)
        out.pop("trajectory")
        return out

    def write_json(self, path: str | Path, with_trajectory: bool = False) -> None:
        data = asdict(self) if with_trajectory else self.summary()
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        Path(path).write_text(json.dumps(data, indent=2) + "\n")


def run_tracking(tracker: Tracker, plant: Plant, reference, path_name: str = "custom", plant_name: str = "",
                 config: TrackingConfig = TrackingConfig(), on_control_step=None) -> TrackingResult:
    """Place the plant at the path's start at the reference speed, then track to the end.

    ``on_control_step(t, ego, command, tracker)`` is called after every control step (videos).
    """
    check_reference(reference)
    per_control = int(round(config.control_dt / plant.physics_dt))
    if per_control < 1 or abs(per_control * plant.physics_dt - config.control_dt) > 1e-9:
        raise ValueError(f"control_dt {config.control_dt} s is not a whole number of physics steps of {plant.physics_dt} s")
    s_end = float(reference.s[-1])
    v0 = float(reference.speed[0])
    plant.reset(float(reference.xy[0, 0]), float(reference.xy[0, 1]), float(reference.yaw[0]), v0)
    tracker.reset()
    limits = getattr(getattr(tracker, "config", None), "limits", None)  # ActuationLimits of the tracker
    finite_t = np.asarray(reference.t)[np.isfinite(reference.t)]
    t_limit = 1.5 * float(finite_t[-1]) + config.time_margin

    rows: list[tuple] = []
    lat, head, spd, solve, solve_cpu, steers, accels, iterations = [], [], [], [], [], [], [], []
    fallback = 0
    s_hint = None
    reason = "time limit"
    completed = False
    ego = plant.ego_state()
    t0 = ego.t
    step = 0
    while True:
        ego = plant.ego_state()
        t = ego.t - t0
        proj = project(reference, ego.position(), s_hint=s_hint)
        s_hint = proj.s
        if not all(math.isfinite(v) for v in (ego.x, ego.y, ego.yaw, ego.speed)):
            reason = "non-finite state"
            break
        lat.append(proj.lateral)
        head.append(math.remainder(ego.yaw - proj.yaw, 2 * math.pi))
        spd.append(ego.speed - proj.speed)
        if proj.s >= s_end:
            completed, reason = True, "reached the end"
            break
        if abs(proj.lateral) > config.max_offset:
            reason = f"left the path by {abs(proj.lateral):.2f} m at s = {proj.s:.1f} m"
            break
        if abs(ego.roll) > config.max_roll or plant.fallen():
            reason = f"fell (roll {ego.roll:.2f} rad) at s = {proj.s:.1f} m"
            break
        if t > t_limit:
            break
        command = tracker.step(ego, reference)
        if limits is not None:  # the braking a lean allows, as in the closed loop
            command = limits.in_lean(command, ego.roll)
        status = tracker.status
        if math.isfinite(status.solve_ms):
            solve.append(status.solve_ms)
            solve_cpu.append(status.solve_cpu_ms)
            iterations.append(status.iterations)
        if status.mode != "ok":
            fallback += 1
        steers.append(command.steer)
        accels.append(command.accel)
        if step % config.record_every == 0:
            rows.append((t, ego.x, ego.y, ego.yaw, ego.speed, proj.lateral, ego.roll, command.steer, command.accel,
                         status.mode, status.solve_ms))
        plant.apply(command)
        for _ in range(per_control):
            plant.step()
        if on_control_step is not None:
            on_control_step(t, ego, command, tracker)
        step += 1

    lat_a, head_a, spd_a = np.array(lat), np.array(head), np.array(spd)
    solve_ms = None
    if solve:
        sa = np.array(solve)
        solve_ms = {"median": float(np.median(sa)), "p95": float(np.percentile(sa, 95)), "max": float(sa.max()), "n": int(sa.size),
                    "iterations_mean": float(np.mean(iterations)), "iterations_max": int(np.max(iterations))}
        ca_ = np.array(solve_cpu)
        if np.isfinite(ca_).all():
            solve_ms.update({"cpu_median": float(np.median(ca_)), "cpu_p95": float(np.percentile(ca_, 95)), "cpu_max": float(ca_.max())})
    dt = config.control_dt
    effort = {}
    if len(steers) > 1:
        effort = {"steer_rate_rms": float(np.sqrt(np.mean((np.diff(steers) / dt) ** 2))),
                  "jerk_rms": float(np.sqrt(np.mean((np.diff(accels) / dt) ** 2)))}
    names = ("t", "x", "y", "yaw", "speed", "lateral", "roll", "steer", "accel", "mode", "solve_ms")
    trajectory = {n: [r[i] for r in rows] for i, n in enumerate(names)}
    return TrackingResult(
        controller=tracker.name, path=path_name, speed=v0, plant=plant_name,
        cross_track_rms_m=float(np.sqrt(np.mean(lat_a**2))), cross_track_max_m=float(np.abs(lat_a).max()),
        heading_rms_rad=float(np.sqrt(np.mean(head_a**2))), speed_rms_mps=float(np.sqrt(np.mean(spd_a**2))),
        completed=completed, duration_s=float(ego.t - t0), reason=reason, solve_ms=solve_ms,
        fallback_steps=fallback, steps=step, effort=effort, trajectory=trajectory,
    )
