"""A kinematic-bicycle plant with the World's stepping interface, for tests and controller work.

Not the scooter: the MuJoCo model (``ecas_mj.sim.world``) is. This plant integrates the control
model's own equations (``vehicle_model``) at the physics rate, optionally with other parameters
than the controller believes (model mismatch) and a pure input delay.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from ecas_mj.control.vehicle_model import (IA, IACMD, IDCMD, IV, IX, IY, IYAW, NX, VehicleParams, discrete_model,
                                           steer_output, steer_theta)
from ecas_mj.types import Command, EgoState


class KinematicSim:
    """Kinematic bicycle about the rear axle with filtered steering and acceleration.

    ``reset(x, y, yaw, speed)`` places it; ``apply(command)`` sets the demand held from now on;
    ``step()`` advances ``physics_dt`` seconds; ``ego_state()`` reads it as an ``EgoState``.
    """

    def __init__(self, params: VehicleParams, physics_dt: float = 0.002, delay: float = 0.0):
        if physics_dt <= 0:
            raise ValueError(f"KinematicSim: physics_dt must be > 0 s, got {physics_dt}")
        self.params = params
        self.physics_dt = physics_dt  # s
        self._F = discrete_model(params, physics_dt, substeps=1)
        self._theta = steer_theta(params)
        self._delay_steps = int(round(delay / physics_dt))  # physics steps of pure input delay
        self.reset(0.0, 0.0, 0.0, 0.0)

    def reset(self, x: float, y: float, yaw: float, speed: float) -> None:
        self.t = 0.0
        self._z = np.zeros(NX)
        self._z[IX], self._z[IY], self._z[IYAW], self._z[IV] = x, y, yaw, speed
        self._cmd = (0.0, 0.0)
        self._queue: deque[tuple[float, float]] = deque([(0.0, 0.0)] * self._delay_steps)

    def apply(self, command: Command) -> None:
        if not (math.isfinite(command.steer) and math.isfinite(command.accel)):
            raise ValueError(f"KinematicSim.apply: non-finite command {command}")
        self._cmd = (float(command.steer), float(command.accel))

    def step(self) -> None:
        if self._delay_steps:
            self._queue.append(self._cmd)
            dcmd, acmd = self._queue.popleft()
        else:
            dcmd, acmd = self._cmd
        z0, h = self._z, self.physics_dt
        u = np.array([(dcmd - z0[IDCMD]) / h, (acmd - z0[IACMD]) / h])
        z = np.asarray(self._F(z0, u, self._theta)).ravel()
        if z[IV] < 0.0:  # brakes hold a stopped vehicle; they do not drive it backwards
            if z0[IV] <= 0.0:
                z[IX], z[IY], z[IYAW] = z0[IX], z0[IY], z0[IYAW]
            z[IV], z[IA] = 0.0, 0.0
        self._z = z
        self.t += h

    def fallen(self) -> bool:
        """A kinematic bicycle does not lean: it never falls."""
        return False

    def ego_state(self) -> EgoState:
        z = self._z
        delta = float(steer_output(z, z[IDCMD], self.params))
        v = float(z[IV])
        return EgoState(t=self.t, x=float(z[IX]), y=float(z[IY]), yaw=math.remainder(float(z[IYAW]), 2 * math.pi),
                        speed=v, yaw_rate=v * math.tan(delta) / self.params.wheelbase, roll=0.0, steer=delta)

    @property
    def accel(self) -> float:
        return float(self._z[IA])
