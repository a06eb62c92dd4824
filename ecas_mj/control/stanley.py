"""The Stanley controller (Hoffmann et al. 2007): heading error plus a cross-track term at the front axle."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ecas_mj.control.base import ActuationLimits, ControlStatus, checked_command
from ecas_mj.control.progress import project
from ecas_mj.control.vehicle_model import VehicleParams
from ecas_mj.types import Command, EgoState


@dataclass(frozen=True)
class StanleyConfig:
    """Settings of the Stanley tracker."""

    gain: float = 1.5  # 1/s, cross-track gain k in atan(k e / (v_soft + v))
    soft_speed: float = 1.0  # m/s, keeps the cross-track term bounded at low speed
    speed_gain: float = 1.0  # 1/s, acceleration demand per m/s of speed error
    limits: ActuationLimits = field(default_factory=ActuationLimits)  # hard limits on the demands


class Stanley:
    """delta = (path yaw - yaw) + atan(-k e_front / (v_soft + v)), e_front the front axle's offset (left +)."""

    name = "stanley"

    def __init__(self, params: VehicleParams, config: StanleyConfig = StanleyConfig(), control_dt: float = 0.05):
        self.params = params
        self.config = config
        self.control_dt = control_dt  # s
        self.reset()

    def reset(self) -> None:
        self._ref_id: int | None = None
        self._s = 0.0  # m, progress of the front axle along the current reference
        self._last = Command(accel=0.0, steer=0.0)
        self.status = ControlStatus(mode="ok")

    def step(self, ego: EgoState, reference) -> Command:
        cfg, wheelbase = self.config, self.params.wheelbase
        front = ego.position() + wheelbase * np.array([math.cos(ego.yaw), math.sin(ego.yaw)])
        hint = self._s if self._ref_id == id(reference) else None
        self._ref_id = id(reference)
        proj = project(reference, front, s_hint=hint)
        self._s = proj.s
        heading_error = math.remainder(proj.yaw - ego.yaw, 2 * math.pi)
        v = max(ego.speed, 0.0)
        steer = (heading_error + math.atan2(-cfg.gain * proj.lateral, cfg.soft_speed + v)) / self.params.steer_gain
        rear = project(reference, ego.position(), s_hint=proj.s - wheelbase)  # speed target where the vehicle is
        accel = cfg.speed_gain * (rear.speed - ego.speed)
        cmd = checked_command(Command(accel=accel, steer=steer, speed=rear.speed), self._last.steer, cfg.limits, self.control_dt)
        self._last = cmd
        self.status = ControlStatus(mode="ok")
        return cmd
