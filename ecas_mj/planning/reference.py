"""The Reference a tracker follows: a smooth path with speed profile and time stamps (world frame, SI)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Reference:
    """A path to track, sampled at M points (minimal version; the planner's reference builder extends it)."""

    xy: np.ndarray  # (M, 2) m, world-frame points
    yaw: np.ndarray  # (M,) rad, path heading at each point
    speed: np.ndarray  # (M,) m/s, reference speed at each point
    t: np.ndarray  # (M,) s, time at which the point should be reached (from the start of the reference)
    s: np.ndarray  # (M,) m, arc length from the first point
    curvature: np.ndarray  # (M,) 1/m, signed path curvature (positive = turning left)
