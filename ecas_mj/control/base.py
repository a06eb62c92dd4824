"""The Tracker protocol every path-tracking controller implements, its status, and load_tracker()."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

from ecas_mj.types import SPEED_LIMIT, Command, EgoState


@dataclass(frozen=True)
class ControlStatus:
    """What a tracker did at its last step."""

    mode: str  # "ok": nominal; "shifted": replaying the previous plan after a failed solve; "stop": controlled stop
    solve_ms: float = float("nan")  # ms, wall time of the optimiser call (NaN for a tracker without one)
    solve_cpu_ms: float = float("nan")  # ms, CPU time of this thread in that call (what load on a shared machine does not inflate)
    solver_status: str = ""  # the solver's own return status, e.g. "Solve_Succeeded"
    iterations: int = 0  # optimiser iterations of the last solve
    failures: int = 0  # consecutive failed (or timed-out) solves up to this step
    message: str = ""  # why a fallback was taken


@runtime_checkable
class Tracker(Protocol):
    """Follows a reference path: ``step(ego, reference) -> Command`` once per control period.

    ``reference`` has the fields of ``ecas_mj.types.Reference`` (xy, yaw, speed, s,
    ...); ``status`` describes the last step; ``reset()`` forgets all internal state.
    """

    name: str
    status: ControlStatus

    def step(self, ego: EgoState, reference) -> Command: ...

    def reset(self) -> None: ...


@dataclass(frozen=True)
class ActuationLimits:
    """Hard limits every tracker keeps its commands inside (the eKFV and the scooter's hardware)."""

    max_steer: float = 0.35  # rad, |kinematic steering demand| (0.35 rad: a 2.4 m radius at L = 0.87 m)
    max_steer_rate: float = 0.8  # rad/s, |rate of change of the steering demand|
    max_accel: float = 1.5  # m/s^2, strongest acceleration demand
    max_decel: float = 3.5  # m/s^2, strongest braking demand (the eKFV asks at least 3.5 m/s^2 of the brakes)
    max_speed: float = SPEED_LIMIT  # m/s, the eKFV's 20 km/h
    max_lateral_accel: float = 4.0  # m/s^2, |v^2 tan(steer) / L|: a 22 deg lean, inside the rider model's 0.45 rad
    wheelbase: float = 0.87  # m, for the lateral-acceleration limit (the scooter's, sim/constants.py)
    lean_decel: float = 1.5  # m/s^2, strongest braking demand once the lean reaches twice lean_roll (braking and
    # turning share the tyres' grip and the rider's balance: benchmarks/lean_braking.py)
    lean_roll: float = 0.08  # rad, the lean above which the braking limit falls from max_decel towards lean_decel

    def __post_init__(self) -> None:
        for name in ("max_steer", "max_steer_rate", "max_accel", "max_decel", "max_speed", "max_lateral_accel", "wheelbase",
                     "lean_decel", "lean_roll"):
            value = getattr(self, name)
            if not (value > 0 and math.isfinite(value)):
                raise ValueError(f"ActuationLimits.{name} must be positive and finite, got {value}")

    def decel_limit(self, roll: float) -> float:
        """Strongest braking demand [m/s^2] at lean ``roll`` [rad]: max_decel up to lean_roll, then down
        linearly to lean_decel at twice lean_roll and beyond."""
        u = min(max((abs(roll) - self.lean_roll) / self.lean_roll, 0.0), 1.0)
        return self.max_decel - u * (self.max_decel - min(self.lean_decel, self.max_decel))

    def in_lean(self, command, roll: float):
        """``command`` with its braking limited to what the lean allows (``decel_limit``)."""
        floor = -self.decel_limit(roll)
        if command.accel >= floor:
            return command
        return dataclasses.replace(command, accel=floor)

    def steer_limit(self, speed: float) -> float:
        """Largest |steering demand| [rad] at ``speed`` [m/s]: the angle limit or the lateral-acceleration limit."""
        v2 = max(speed, 0.0) ** 2
        if v2 <= 0.0:
            return self.max_steer
        return min(self.max_steer, math.atan(self.max_lateral_accel * self.wheelbase / v2))


def clip(value: float, lo: float, hi: float) -> float:
    return min(max(value, lo), hi)


def checked_command(command: Command, last_steer: float, limits: ActuationLimits, dt: float, speed: float = 0.0) -> Command:
    """The command made safe: finite, inside the actuator limits, the steering-rate limit and the
    lateral-acceleration limit at ``speed`` [m/s].

    A non-finite field is not passed on: accel becomes a firm brake, steer holds ``last_steer``.
    """
    steer = command.steer if math.isfinite(command.steer) else last_steer
    accel = command.accel if math.isfinite(command.accel) else -limits.max_decel
    if not math.isfinite(last_steer):
        last_steer = 0.0
    step = limits.max_steer_rate * dt
    bound = limits.steer_limit(speed if math.isfinite(speed) else 0.0)
    steer = clip(clip(steer, last_steer - step, last_steer + step), -bound, bound)
    accel = clip(accel, -limits.max_decel, limits.max_accel)
    speed = command.speed
    if speed is not None:
        speed = clip(speed, 0.0, limits.max_speed) if math.isfinite(speed) else 0.0
    return Command(accel=float(accel), steer=float(steer), speed=None if speed is None else float(speed))
