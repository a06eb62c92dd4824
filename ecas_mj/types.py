"""The plain data that flows between the stages of a run (SI units, world frame), and the pedestrian's size."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

SPEED_LIMIT = 20.0 / 3.6  # m/s, 20 km/h: the German eKFV's top speed for e-scooters, a cap on every reference
FOOTPRINT_EXTENT_M = (-0.1, 1.0)  # m, the scooter and its rider as a capsule from 0.1 m behind the rear axle to
# 1.0 m ahead of it along the heading (the front wheel's front at 0.98 m) ...
FOOTPRINT_RADIUS_M = 0.35  # m ... of this radius (the rider's shoulders and the handlebar)
PEDESTRIAN_RADIUS = 0.27  # m, a pedestrian's body as a vertical capsule (the simulator's mocap pedestrians, the
# yielding crowd's and the metrics' body-to-body distances)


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


@dataclass(frozen=True, eq=False)
class Reference:
    """What the tracking controller follows (world frame, SI units; M points).

    The field names are the contract with the trackers (``ecas_mj.control``); ``ecas_mj.planning.reference.build_reference``
    makes one from a planned path, ``ecas_mj.control.paths`` makes test ones.
    """

    xy: np.ndarray  # (M, 2) m, along the path: evenly spaced (a timed plan adds two points at each wait)
    yaw: np.ndarray  # (M,) rad, heading of the path, counter-clockwise from +x, unwrapped
    speed: np.ndarray  # (M,) m/s, the speed to ride at each point, <= 20 km/h
    t: np.ndarray  # (M,) s, when to be at each point, t[0] = 0
    s: np.ndarray  # (M,) m, arc length from the first point
    curvature: np.ndarray  # (M,) 1/m, signed (positive = turning left)
    start_time: float = math.nan  # s of run time at which t = 0: a timed plan (a wait is a wait) that
    # a tracker follows by the clock where it lags behind; NaN: follow the timing from where it is
    hold_stops: bool = False  # its stops are where the plan must stop (the kinodynamic search's, which checked the
    # kerbs and the pedestrians up to there): the MPC costs riding past them (MPCConfig.w_overrun); False: a stop
    # at the path's end (the speed plan's at the goal) the ride may run through

    def __post_init__(self) -> None:
        # own read-only float copies: a reference handed to a tracker cannot change under it
        object.__setattr__(self, "start_time", float(self.start_time))
        object.__setattr__(self, "hold_stops", bool(self.hold_stops))
        for name in ("xy", "yaw", "speed", "t", "s", "curvature"):
            value = np.array(getattr(self, name), dtype=np.float64)
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        if self.xy.ndim != 2 or self.xy.shape[1] != 2:
            raise ValueError(f"Reference.xy must have shape (M, 2), got {self.xy.shape}")
        m = self.xy.shape[0]
        for name in ("yaw", "speed", "t", "s", "curvature"):
            if getattr(self, name).shape != (m,):
                raise ValueError(f"Reference.{name} must have shape ({m},), got {getattr(self, name).shape}")

    @property
    def duration(self) -> float:
        return float(self.t[-1])


@dataclass(frozen=True, eq=False)
class Scenario:
    """One planning scenario (world frame, SI units)."""

    name: str
    bounds: np.ndarray  # (K, 2) m, convex drivable polygon, counter-clockwise
    start: np.ndarray  # (2,) m
    goal: np.ndarray  # (2,) m
    speed: float  # m/s, reference speed of the scooter
    pedestrians: tuple[np.ndarray, ...]  # N tracks, each (T_i, 3): [t s, x m, y m], t strictly increasing
    description: str = ""
    static_obstacles: np.ndarray | None = field(default=None)  # (K, 2) m points, or None

    @property
    def n_pedestrians(self) -> int:
        return len(self.pedestrians)

    def positions_at(self, times: np.ndarray) -> np.ndarray:
        """(M, N, 2) m: every pedestrian at ``times`` (M,) s, linear between rows, NaN outside its track."""
        times = np.atleast_1d(np.asarray(times, dtype=np.float64))
        out = np.full((times.size, self.n_pedestrians, 2), np.nan)
        for i, track in enumerate(self.pedestrians):
            out[:, i, 0] = np.interp(times, track[:, 0], track[:, 1], left=np.nan, right=np.nan)
            out[:, i, 1] = np.interp(times, track[:, 0], track[:, 2], left=np.nan, right=np.nan)
        return out

    def positions(self, t: float) -> np.ndarray:
        """(N, 2) m: every pedestrian at time ``t`` s, NaN for those absent then."""
        return self.positions_at(np.array([t]))[0]

    def prediction(self, t: float, steps: int, dt: float) -> np.ndarray:
        """(N, steps, 2) m: the ground-truth "prediction" made at time ``t``: each pedestrian at
        ``t + (k + 1) dt``, k = 0..steps-1 (the predictors' convention: ``ecas_mj.data`` PRED_LEN steps
        of DT s). A pedestrian absent at ``t``
        is a whole row of NaN (not perceived yet, or gone); one whose track ends inside the horizon
        is continued at its last velocity, as a predictor would."""
        times = t + dt * np.arange(1, steps + 1)
        out = np.full((self.n_pedestrians, steps, 2), np.nan)
        for i, track in enumerate(self.pedestrians):
            if not (track[0, 0] <= t <= track[-1, 0]):
                continue
            for c in (1, 2):
                vals = np.interp(times, track[:, 0], track[:, c])
                rate = (track[-1, c] - track[-2, c]) / (track[-1, 0] - track[-2, 0])
                late = times > track[-1, 0]
                vals[late] = track[-1, c] + rate * (times[late] - track[-1, 0])
                out[i, :, c - 1] = vals
        return out

    def to_dict(self) -> dict[str, Any]:
        """The scenario in the JSON file format."""
        data: dict[str, Any] = {"name": self.name}
        if self.description:
            data["description"] = self.description
        data.update({
            "bounds": self.bounds.tolist(),
            "start": self.start.tolist(),
            "goal": self.goal.tolist(),
            "speed": self.speed,
            "pedestrians": [track.tolist() for track in self.pedestrians],
        })
        return data
