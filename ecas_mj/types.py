"""The plain data that flows between the stages of a run (SI units, world frame)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class EgoState:
    """The scooter as the controllers see it, read from the physics (rear-axle reference point)."""

    t: float  # s, since the start of the run
    x: float  # m, world frame
    y: float  # m, world frame
    yaw: float  # rad, heading of the deck, counter-clockwise from +x
    speed: float  # m/s, forward speed of the rear wheel contact along the heading
    yaw_rate: float = 0.0  # rad/s
    roll: float = 0.0  # rad, lean angle, positive = leaning left (towards +y in the body frame)
    steer: float = 0.0  # rad, handlebar (fork) angle about the head axis, positive = left

    def position(self) -> np.ndarray:
        return np.array([self.x, self.y])


@dataclass(frozen=True)
class Command:
    """What a tracking controller asks of the vehicle every control step.

    The low-level layer turns it into motor/brake torques (through a speed loop) and a handlebar
    angle (through the rider's balance loop, which steers into the lean).
    """

    accel: float  # m/s^2, longitudinal acceleration demand; negative = braking
    steer: float  # rad, kinematic-bicycle steering demand: path curvature = tan(steer) / wheelbase
    speed: float | None = None  # m/s, optional speed target the acceleration is integrated towards
