"""An emergency brake independent of the planner (as automotive AEB): the last layer before the actuators.

Every control step it projects the scooter's footprint capsule (``types.FOOTPRINT_*``) along its heading at
its present speed, and every perceived pedestrian at the velocity of their last two observations, in 0.1 s
steps; where a pedestrian would touch the footprint within ``ttc_s`` (the time to collision, one touching
it ahead of its front now: 0; one touching its side rides on: that is the way out) while the scooter rides faster than ``min_speed_mps``, it overrides the tracker's
acceleration with a brake of ``decel_mps2`` to rest (the steering stays the tracker's), and holds the
brake, the scooter at rest included, until the threat has been gone for ``hold_s`` (moving off at
``min_speed_mps`` would not touch anyone sooner than ``ttc_s``). It reads only the perception, never the plan or the prediction. ``triggers`` logs when it fired.

``time_to_collision`` is the projection itself; ``ecas_mj.metrics`` scores rides with it too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from numba import njit

from ecas_mj.types import FOOTPRINT_EXTENT_M, FOOTPRINT_RADIUS_M, PEDESTRIAN_RADIUS, Command, EgoState

# m: the middle of the capsule's axis ahead of the rear axle, and the distance from it under which a pedestrian
# may touch the capsule (half the axis and both radii, with 1e-6 m to spare against rounding: the culling in
# _projection never leaves out a touch)
_AXIS_MIDDLE_M = 0.5 * (FOOTPRINT_EXTENT_M[0] + FOOTPRINT_EXTENT_M[1])
_CULL_REACH_M = 0.5 * (FOOTPRINT_EXTENT_M[1] - FOOTPRINT_EXTENT_M[0]) + FOOTPRINT_RADIUS_M + PEDESTRIAN_RADIUS + 1e-6
_TOUCH_M = FOOTPRINT_RADIUS_M + PEDESTRIAN_RADIUS  # centre to capsule axis: touching


def time_to_collision(rear: np.ndarray, yaw: float, speed: float, xy: np.ndarray, velocity: np.ndarray,
                      horizon_s: float = 5.0, step_s: float = 0.1, touching_ahead: bool = False) -> float:
    """s until the footprint capsule (rear axle at ``rear``, heading ``yaw``, riding on at ``speed``) first
    touches one of the pedestrians ``xy`` (N, 2) m walking on at ``velocity`` (N, 2) m/s, in ``step_s``
    steps up to ``horizon_s``; those touching it already are left out (nuPlan's reading), unless
    ``touching_ahead``: then one touching it now ahead of its front end (``FOOTPRINT_EXTENT_M[1]`` along the
    heading: whom riding on would push into) is a collision now (0); one touching its side is not (riding on
    does not bring them closer: it is the way out of a walker walking into a stopped scooter). inf: none."""
    xy = np.asarray(xy, float).reshape(-1, 2)
    if not len(xy):
        return math.inf
    taus = np.arange(0.0, horizon_s + 1e-9, step_s)
    rear, velocity = np.asarray(rear, float), np.asarray(velocity, float).reshape(-1, 2)
    h = np.array([math.cos(yaw), math.sin(yaw)])
    now, first = _projection(np.ascontiguousarray(xy), np.ascontiguousarray(velocity), float(rear[0]), float(rear[1]),
                             float(h[0]), float(h[1]), float(speed), taus)
    if touching_ahead and now.any() and ((xy[now] - rear) @ h > FOOTPRINT_EXTENT_M[1]).any():
        return 0.0
    return float(taus[first]) if first >= 0 else math.inf


@njit(cache=True)
def _projection(xy, velocity, rear_x, rear_y, hx, hy, speed, taus):
    """(touching (N,) bool: who overlaps the capsule at taus[0], the first step k at which one of the others
    overlaps it, -1: none) of time_to_collision's projection.

    The arithmetic of the array expressions it replaces, element by element (``segment_distance`` of each
    pedestrian at each step to the capsule's axis then, against ``_TOUCH_M``), so the same overlaps; but one
    pedestrian at a time, and only those who can reach the capsule within the horizon: the middle of its
    axis and a pedestrian close in on each other at most by (|v| + |speed|) tau (the others overlap it at
    no step, so leaving them out changes nothing)."""
    n, steps = xy.shape[0], taus.shape[0]
    touching = np.zeros(n, dtype=np.bool_)
    first = -1
    e0, e1 = FOOTPRINT_EXTENT_M[0], FOOTPRINT_EXTENT_M[1]
    mx, my = rear_x + _AXIS_MIDDLE_M * hx, rear_y + _AXIS_MIDDLE_M * hy
    e0x, e0y, e1x, e1y = e0 * hx, e0 * hy, e1 * hx, e1 * hy
    for i in range(n):
        px, py, vx, vy = xy[i, 0], xy[i, 1], velocity[i, 0], velocity[i, 1]
        if not math.hypot(px - mx, py - my) - (math.hypot(vx, vy) + abs(speed)) * taus[steps - 1] < _CULL_REACH_M:
            continue  # (NaN positions or velocities too: they overlap nothing)
        for k in range(steps):
            if k > 0 and 0 <= first <= k:
                break  # no earlier touch to find from here on (step 0 is always looked at: who touches now)
            tau = taus[k]
            travel = speed * tau
            ax, ay = rear_x + travel * hx, rear_y + travel * hy  # the rear axle then
            a_x, a_y, b_x, b_y = ax + e0x, ay + e0y, ax + e1x, ay + e1y
            qx, qy = px + vx * tau, py + vy * tau
            abx, aby = b_x - a_x, b_y - a_y
            u = ((qx - a_x) * abx + (qy - a_y) * aby) / max(abx * abx + aby * aby, 1e-12)
            u = min(max(u, 0.0), 1.0)
            if math.hypot(qx - (a_x + u * abx), qy - (a_y + u * aby)) < _TOUCH_M:
                if k == 0:
                    touching[i] = True
                    break  # touching already: left out of the first touch
                first = k
                break
    return touching, first


@dataclass(frozen=True)
class EmergencyConfig:
    """The emergency brake (module docstring)."""

    enabled: bool = True  # False: the tracker's commands go to the actuators unchanged
    ttc_s: float = 0.5  # s, brake when a perceived pedestrian would touch the footprint sooner than this
    min_speed_mps: float = 0.5  # m/s, slower than this it does not act (the speed plan handles a crawl)
    decel_mps2: float = 3.5  # m/s^2, its braking (the eKFV's minimum braking capability)
    hold_s: float = 0.5  # s it keeps braking after the threat is gone

    def __post_init__(self) -> None:
        for name in ("ttc_s", "decel_mps2"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
                raise ValueError(f"control.emergency.{name} must be a positive number, got {value!r}")
        for name in ("min_speed_mps", "hold_s"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or value < 0:
                raise ValueError(f"control.emergency.{name} must be a number >= 0, got {value!r}")


class EmergencyBrake:
    """``see(t, xy, velocity)`` at every perception; ``step(ego, command) -> Command`` at every control step."""

    def __init__(self, config: EmergencyConfig = EmergencyConfig()):
        self.config = config
        self.triggers: list[dict] = []  # per onset: {"t", "speed_mps", "ttc_s"}
        self._seen = (0.0, np.zeros((0, 2)), np.zeros((0, 2)))
        self._until = -math.inf
        self._active = False

    def see(self, t: float, xy: np.ndarray, velocity: np.ndarray) -> None:
        """The perceived pedestrians at ``t``: positions (N, 2) m and velocities (N, 2) m/s."""
        self._seen = (t, np.asarray(xy, float).reshape(-1, 2), np.asarray(velocity, float).reshape(-1, 2))

    def step(self, ego: EgoState, command: Command) -> Command:
        cfg = self.config
        if not cfg.enabled:
            return command
        t_seen, xy, v = self._seen
        now = xy + v * max(ego.t - t_seen, 0.0)  # where they are by now, walking on
        # slower than min_speed_mps it asks whether moving off would touch someone (so that it holds a stop)
        ttc = time_to_collision(ego.position(), ego.yaw, max(ego.speed, cfg.min_speed_mps), now, v,
                                horizon_s=cfg.ttc_s, touching_ahead=True)
        if ttc < cfg.ttc_s:
            if not self._active and ego.speed > cfg.min_speed_mps:
                self.triggers.append({"t": ego.t, "speed_mps": ego.speed, "ttc_s": ttc})
                self._active = True
            if self._active:
                self._until = ego.t + cfg.hold_s
        if self._active and ego.t > self._until:
            self._active = False
        if not self._active:
            return command
        return Command(accel=-cfg.decel_mps2, steer=command.steer, speed=0.0)
