"""Pure pursuit (Coulter 1992): steer the rear axle onto a circle through a look-ahead point."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ecas_mj.control.base import ActuationLimits, ControlStatus, checked_command
from ecas_mj.control.progress import project, reference_speed_ahead, sample
from ecas_mj.control.vehicle_model import VehicleParams
from ecas_mj.types import Command, EgoState


@dataclass(frozen=True)
class PurePursuitConfig:
    """Settings of the pure-pursuit tracker."""

    # look-ahead tuned on the MuJoCo scooter: scripts/tune_mpc.py --controller pure-pursuit --suite medium
    # --trials 40 --minutes 8 (the MPC's objective and suite; run twice, this is the better of both)
    lookahead_time: float = 1.34  # s, look-ahead distance grows with speed: L_d = lookahead_min + lookahead_time * v
    lookahead_min: float = 0.53  # m, look-ahead distance at standstill
    speed_gain: float = 1.0  # 1/s, acceleration demand per m/s of speed error
    speed_preview: float = 0.5  # s, the speed target is the reference's this far ahead in its timing (moves off from rest)
    limits: ActuationLimits = field(default_factory=ActuationLimits)  # hard limits on the demands


class PurePursuit:
    """Geometric tracker: delta = atan(2 L sin(alpha) / L_d), alpha the bearing of the look-ahead point."""

    name = "pure-pursuit"

    def __init__(self, params: VehicleParams, config: PurePursuitConfig = PurePursuitConfig(), control_dt: float = 0.05):
        self.params = params
        self.config = config
        self.control_dt = control_dt  # s
        self.reset()

    def reset(self) -> None:
        self._ref_id: int | None = None
        self._s = 0.0  # m, progress along the current reference
        self._last = Command(accel=0.0, steer=0.0)
        self.status = ControlStatus(mode="ok")

    def step(self, ego: EgoState, reference) -> Command:
        cfg = self.config
        hint = self._s if self._ref_id == id(reference) else None
        self._ref_id = id(reference)
        proj = project(reference, ego.position(), s_hint=hint)
        self._s = proj.s
        lookahead = cfg.lookahead_min + cfg.lookahead_time * max(ego.speed, 0.0)
        x, y, _, _ = sample(reference, np.array([proj.s + lookahead]))
        dx, dy = x[0] - ego.x, y[0] - ego.y
        dist = max(math.hypot(dx, dy), 1e-3)
        alpha = math.atan2(dy, dx) - ego.yaw
        steer = math.atan(2 * self.params.wheelbase * math.sin(alpha) / dist) / self.params.steer_gain
        target = reference_speed_ahead(reference, proj.s, cfg.speed_preview)
        accel = cfg.speed_gain * (target - ego.speed)
        cmd = checked_command(Command(accel=accel, steer=steer, speed=target), self._last.steer, cfg.limits,
                              self.control_dt, ego.speed)
        self._last = cmd
        self.status = ControlStatus(mode="ok")
        return cmd
