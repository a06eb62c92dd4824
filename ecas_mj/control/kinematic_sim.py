"""A kinematic-bicycle plant with the World's stepping interface, for tests and controller work.

Not the scooter: the MuJoCo model (``ecas_mj.sim.world``) is. This plant integrates the control
model's own equations (``vehicle_model``) at the physics rate, optionally with a different set of
parameters than the controller believes (model mismatch) and a pure input delay.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from ecas_mj.control.vehicle_model import VehicleParams
from ecas_mj.types import Command, EgoState


class KinematicSim:
    """Kinematic bicycle about the rear axle with lagged steering and acceleration.

    ``reset(x, y, yaw, speed)`` places it; ``apply(command)`` sets the demand held from now on;
    ``step()`` advances ``physics_dt`` seconds; ``ego_state()`` reads it as an ``EgoState``.
    """

    def __init__(self, params: VehicleParams, physics_dt: float = 0.002, delay: float = 0.0,
                 max_steer: float = 0.6, max_speed: float = 20 / 3.6 * 1.05):
        if physics_dt <= 0:
            raise ValueError(f"KinematicSim: physics_dt must be > 0 s, got {physics_dt}")
        self.params = params
        self.physics_dt = physics_dt  # s
        self.max_steer = max_steer  # rad, mechanical steering stop of the plant
        self.max_speed = max_speed  # m/s, the motor controller's cut-off
        self._delay_steps = int(round(delay / physics_dt))  # physics steps of pure input delay
        self.reset(0.0, 0.0, 0.0, 0.0)

    def reset(self, x: float, y: float, yaw: float, speed: float) -> None:
        self.t = 0.0
        self._s = np.array([x, y, yaw, speed, 0.0, 0.0])  # x, y, yaw, v, delta, a
        self._cmd = (0.0, 0.0)
        self._queue: deque[tuple[float, float]] = deque([(0.0, 0.0)] * self._delay_steps)

    def apply(self, command: Command) -> None:
        if not (math.isfinite(command.steer) and math.isfinite(command.accel)):
            raise ValueError(f"KinematicSim.apply: non-finite command {command}")
        self._cmd = (float(command.steer), float(command.accel))

    def _deriv(self, s: np.ndarray, dcmd: float, acmd: float) -> np.ndarray:
        p = self.params
        delta = p.steer_gain * dcmd if p.steer_tau <= 0 else s[4]
        a = p.accel_gain * acmd if p.accel_tau <= 0 else s[5]
        delta = min(max(delta, -self.max_steer), self.max_steer)
        if s[3] <= 0 and a < 0:  # brakes hold a stopped vehicle; they do not drive it backwards
            a = 0.0
        return np.array([
            s[3] * math.cos(s[2]),
            s[3] * math.sin(s[2]),
            s[3] * math.tan(delta) / p.wheelbase,
            a,
            0.0 if p.steer_tau <= 0 else (p.steer_gain * dcmd - s[4]) / p.steer_tau,
            0.0 if p.accel_tau <= 0 else (p.accel_gain * acmd - s[5]) / p.accel_tau,
        ])

    def step(self) -> None:
        if self._delay_steps:
            self._queue.append(self._cmd)
            dcmd, acmd = self._queue.popleft()
        else:
            dcmd, acmd = self._cmd
        h, s = self.physics_dt, self._s
        k1 = self._deriv(s, dcmd, acmd)
        k2 = self._deriv(s + h / 2 * k1, dcmd, acmd)
        k3 = self._deriv(s + h / 2 * k2, dcmd, acmd)
        k4 = self._deriv(s + h * k3, dcmd, acmd)
        s = s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        s[3] = min(max(s[3], 0.0), self.max_speed)
        p = self.params
        s[4] = p.steer_gain * dcmd if p.steer_tau <= 0 else s[4]
        s[5] = p.accel_gain * acmd if p.accel_tau <= 0 else s[5]
        self._s = s
        self.t += h

    def ego_state(self) -> EgoState:
        x, y, yaw, v, delta, _ = self._s
        delta = min(max(delta, -self.max_steer), self.max_steer)
        return EgoState(t=self.t, x=x, y=y, yaw=math.atan2(math.sin(yaw), math.cos(yaw)), speed=v,
                        yaw_rate=v * math.tan(delta) / self.params.wheelbase, roll=0.0, steer=delta)
