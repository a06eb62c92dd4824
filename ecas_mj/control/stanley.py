"""The Stanley controller (Hoffmann et al. 2007): heading error plus a cross-track term at the front axle."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ecas_mj.control.base import ActuationLimits, ControlStatus, checked_command
from ecas_mj.control.progress import project, reference_speed_ahead
from ecas_mj.control.vehicle_model import VehicleParams
from ecas_mj.types import Command, EgoState


@dataclass(frozen=True)
class StanleyConfig:
    """Settings of the Stanley tracker."""

    # gains tuned on the MuJoCo scooter: scripts/tune_mpc.py --controller stanley --suite medium --trials 60
    # (a second search of 60 trials from these found nothing better)
    # (the original law, k_h = 1 with no damping or feedforward, leaves the path on this scooter at every gain tried)
    gain: float = 0.29  # 1/s, cross-track gain k in atan(k e / (v_soft + v))
    soft_speed: float = 1.0  # m/s, keeps the cross-track term bounded at low speed
    heading_gain: float = 0.24  # -, weight of the heading error (1 in the original law)
    yaw_rate_gain: float = 0.044  # s, yaw-rate damping k_d (r_path - r) of Hoffmann et al. (r_path = v * curvature)
    feedforward: float = 0.64  # -, weight of the path-curvature feedforward atan(L * curvature) (0 in the original law)
    speed_gain: float = 1.0  # 1/s, acceleration demand per m/s of speed error
    speed_preview: float = 0.5  # s, the speed target is the reference's this far ahead in its timing (moves off from rest)
    limits: ActuationLimits = field(default_factory=ActuationLimits)  # hard limits on the demands


class Stanley:
    """delta = k_h (path yaw - yaw) + atan(-k e_front / (v_soft + v)) + k_d (v kappa - yaw rate) + k_ff atan(L kappa).

    e_front is the front axle's offset from the path (left +), kappa the path curvature there. With
    k_h = 1, k_d = k_ff = 0 this is the original law; the scooter's lean-first steering response
    needs k_h < 1, yaw damping and the curvature feedforward (the defaults are tuned on MuJoCo).
    """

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
        kappa = float(np.interp(proj.s, reference.s, reference.curvature))
        steer = (cfg.heading_gain * heading_error + math.atan2(-cfg.gain * proj.lateral, cfg.soft_speed + v)
                 + cfg.yaw_rate_gain * (v * kappa - ego.yaw_rate)
                 + cfg.feedforward * math.atan(wheelbase * kappa)) / self.params.steer_gain
        rear = project(reference, ego.position(), s_hint=proj.s - wheelbase)  # speed target where the vehicle is
        target = reference_speed_ahead(reference, rear.s, cfg.speed_preview)
        accel = cfg.speed_gain * (target - ego.speed)
        cmd = checked_command(Command(accel=accel, steer=steer, speed=target), self._last.steer, cfg.limits,
                              self.control_dt, ego.speed)
        self._last = cmd
        self.status = ControlStatus(mode="ok")
        return cmd
