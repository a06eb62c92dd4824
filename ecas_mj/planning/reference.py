"""Planned path -> the tracker's reference: even spacing, smoothing, a speed profile and time stamps."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ecas_mj.data import DT
from ecas_mj.planning.base import check_prediction, predicted_positions, resample
from ecas_mj.planning.speed import (SpeedPlan, SpeedPlanConfig, plan_speed, profile_on_path, speed_profile, time_stamps,
                                    wait_points)
from ecas_mj.types import SPEED_LIMIT, Reference

SPEED_MODES = ("proximity", "timed", "constant")


@dataclass(frozen=True)
class ReferenceConfig:
    """How a path becomes a reference (speeds in m/s, accelerations in m/s^2)."""

    spacing_m: float = 0.25  # m, arc length between consecutive reference points
    smoothing_m: float = 0.6  # m, standard deviation of the Gaussian smoothing along the path (0: none)
    max_speed_mps: float = SPEED_LIMIT  # m/s, never above 20 km/h = 5.556 m/s
    lateral_accel_mps2: float = 1.5  # m/s^2, turn limit: v <= sqrt(a_lat / |curvature|)
    accel_mps2: float = 1.0  # m/s^2, largest speed-up the profile asks for
    decel_mps2: float = 2.0  # m/s^2, hardest braking the profile asks for
    slow_distance_m: float = 3.0  # m, closer than this to a pedestrian (at the arrival time) the speed drops
    stop_distance_m: float = 0.8  # m, at or below this distance the speed is min_speed_mps
    min_speed_mps: float = 0.8  # m/s, the slowest the profile goes between its ends
    stop_at_goal: bool = True  # end at rest on the last point
    prediction_dt_s: float = DT  # s between predicted steps, step k at (k + 1) dt (the data step)
    # how pedestrians set the speed: "proximity" slows where the path passes near where they are
    # predicted (slow/stop distances above, never below min_speed_mps), "timed" plans the speed over
    # time among them (``ecas_mj.planning.speed``: yield, wait or go first), "constant" ignores them
    speed_mode: str = "proximity"  # "proximity", "timed" or "constant" (the comment above)
    speed_plan: SpeedPlanConfig = SpeedPlanConfig()  # the "timed" mode's planner
    extend_m: float = 0.0  # m, straight continuation added past the path's end (ride through the goal)

    def __post_init__(self) -> None:
        if self.speed_mode not in SPEED_MODES:
            raise ValueError(f"ReferenceConfig.speed_mode must be one of {SPEED_MODES}, got {self.speed_mode!r}")
        if self.extend_m < 0:
            raise ValueError("ReferenceConfig.extend_m must be >= 0")
        if not (0 < self.max_speed_mps <= SPEED_LIMIT + 1e-9):
            raise ValueError(f"ReferenceConfig.max_speed_mps must be in (0, {SPEED_LIMIT:.3f}] m/s (20 km/h)")
        for name in ("spacing_m", "lateral_accel_mps2", "accel_mps2", "decel_mps2", "min_speed_mps", "prediction_dt_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"ReferenceConfig.{name} must be positive")
        if self.smoothing_m < 0 or not (0 <= self.stop_distance_m < self.slow_distance_m):
            raise ValueError("ReferenceConfig: smoothing_m >= 0 and 0 <= stop_distance_m < slow_distance_m required")


def choose_reference(paths: list[np.ndarray], speed: float, prediction: np.ndarray | None, config: ReferenceConfig,
                     start_speed: float, bounds: np.ndarray | None = None) -> tuple[Reference, SpeedPlan | None, int]:
    """The best of several candidate paths by the timed speed plan's cost (the lowest), with its
    reference, its plan and its index. Every path must start where the scooter is; the cost counts
    the path still ahead at every stage, so a detour pays for its length, a close pass for its
    clearance. Not "timed": the first path's reference (no choice)."""
    if not paths:
        raise ValueError("choose_reference: no candidate path")
    if config.speed_mode != "timed":
        ref, plan = build_reference_plan(paths[0], speed, prediction, config, start_speed)
        return ref, plan, 0
    best = None
    kept: list[np.ndarray] = []  # the kept paths, resampled as _same_path compares them
    for i, path in enumerate(paths):
        path = np.asarray(path, dtype=np.float64)
        if path.shape[0] < 2:
            continue
        here = resample(path, SAME_PATH_SAMPLES)
        if any(_same_resampled(here, other) for other in kept):
            continue
        kept.append(here)
        ref, plan = build_reference_plan(path, speed, prediction, config, start_speed, bounds)
        if best is None or plan.cost < best[1].cost:
            best = (ref, plan, i)
    if best is None:
        raise ValueError("choose_reference: every candidate path has fewer than 2 points")
    return best


def blend_heading(path: np.ndarray, heading: float, length: float, lead: float = 0.6) -> np.ndarray:
    """``path`` (P, 2) with its first ``length`` m replaced by ``lead`` m straight along ``heading``
    [rad] and a cubic Hermite curve from there that joins the path with its direction: a scooter
    cannot turn on the spot, so a plan that starts across its heading is not one it can ride (the
    straight lead keeps the start's direction through the reference's smoothing)."""
    path = np.asarray(path, dtype=np.float64)
    seg = np.hypot(*np.diff(path, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] < 1e-6:
        return path
    d = min(length, 0.8 * s[-1])
    j = int(np.searchsorted(s, d))
    p0 = path[0]
    p1 = np.array([np.interp(d, s, path[:, 0]), np.interp(d, s, path[:, 1])])
    k = min(max(j, 1), len(path) - 1)
    t1 = path[k] - path[k - 1]
    t1 = t1 / max(float(np.hypot(*t1)), 1e-12)
    t0 = np.array([math.cos(heading), math.sin(heading)])
    lead = min(lead, 0.5 * d)
    straight = p0 + np.linspace(0.0, lead, max(2, int(math.ceil(lead / 0.1)) + 1))[:, None] * t0
    q0 = straight[-1]
    chord = float(np.hypot(*(p1 - q0)))
    u = np.linspace(0.0, 1.0, max(3, int(math.ceil(chord / 0.1)) + 1))[1:, None]
    h00, h10, h01, h11 = 2 * u**3 - 3 * u**2 + 1, u**3 - 2 * u**2 + u, -2 * u**3 + 3 * u**2, u**3 - u**2
    curve = h00 * q0 + h10 * chord * t0 + h01 * p1 + h11 * chord * t1
    return np.vstack([straight, curve, path[s > d + 1e-9]])


SAME_PATH_SAMPLES = 24  # points per path _same_path compares


def _same_path(a: np.ndarray, b: np.ndarray, tolerance: float = 0.15, samples: int = SAME_PATH_SAMPLES) -> bool:
    """Do two paths stay within ``tolerance`` m of each other at every fraction of their length?"""
    return _same_resampled(resample(a, samples), resample(b, samples), tolerance)


def _same_resampled(a: np.ndarray, b: np.ndarray, tolerance: float = 0.15) -> bool:
    """_same_path of two paths already resampled at the same number of points."""
    return bool(np.hypot(*(a - b).T).max() < tolerance)


def resample_even(path: np.ndarray, spacing: float) -> np.ndarray:
    """(M, 2): ``path`` (P, 2) resampled at even arc-length spacing of at most ``spacing`` m, ends kept."""
    path = np.asarray(path, dtype=np.float64)
    seg = np.hypot(*np.diff(path, axis=0).T)
    keep = np.concatenate([[True], seg > 1e-9])  # repeated points carry no direction
    path = path[keep]
    s = np.concatenate([[0.0], np.cumsum(seg[seg > 1e-9])])
    if s[-1] <= 0:
        return np.vstack([path[:1], path[:1]])
    n = max(2, int(math.ceil(s[-1] / spacing - 1e-9)) + 1)
    u = np.linspace(0.0, s[-1], n)
    return np.column_stack([np.interp(u, s, path[:, 0]), np.interp(u, s, path[:, 1])])


def smooth(xy: np.ndarray, sigma_points: float) -> np.ndarray:
    """Gaussian smoothing of a polyline (M, 2) along its index, both ends pinned.

    The ends are padded by point reflection (2 q_0 - q_k), which keeps a straight end straight
    and leaves the end points exactly where they are.
    """
    if sigma_points <= 0 or xy.shape[0] < 3:
        return xy
    from scipy.ndimage import gaussian_filter1d

    w = min(int(math.ceil(4 * sigma_points)), xy.shape[0] - 1)
    head = 2 * xy[0] - xy[1:w + 1][::-1]
    tail = 2 * xy[-1] - xy[-w - 1:-1][::-1]
    padded = np.vstack([head, xy, tail])
    out = gaussian_filter1d(padded, sigma_points, axis=0, mode="nearest")[w:w + xy.shape[0]]
    out[0], out[-1] = xy[0], xy[-1]
    return out


def geometry(xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(s (M,) m, yaw (M,) rad unwrapped, curvature (M,) 1/m) of an evenly spaced polyline."""
    seg = np.hypot(*np.diff(xy, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if xy.shape[0] < 3:
        yaw = np.full(xy.shape[0], math.atan2(*(xy[-1] - xy[0])[::-1]))
        return s, yaw, np.zeros(xy.shape[0])
    d = np.gradient(xy, s, axis=0)  # both coordinates at once (per element the 1-D gradient's arithmetic)
    dd = np.gradient(d, s, axis=0)
    dx, dy, ddx, ddy = d[:, 0], d[:, 1], dd[:, 0], dd[:, 1]
    yaw = np.unwrap(np.arctan2(dy, dx))
    curvature = (dx * ddy - dy * ddx) / np.maximum(dx * dx + dy * dy, 1e-12) ** 1.5
    return s, yaw, curvature


def pedestrian_clearance(xy: np.ndarray, t: np.ndarray, prediction: np.ndarray, dt: float) -> np.ndarray:
    """(M,) m: distance from each reference point to the closest pedestrian predicted at its time
    (linear in time between the steps, continued at constant velocity outside them); inf if none."""
    if prediction.shape[0] == 0:
        return np.full(xy.shape[0], np.inf)
    pos = predicted_positions(prediction, t, dt)  # (N, M, 2)
    return np.hypot(pos[..., 0] - xy[None, :, 0], pos[..., 1] - xy[None, :, 1]).min(axis=0)


def build_reference(path: np.ndarray, speed: float, prediction: np.ndarray | None = None,
                    config: ReferenceConfig | None = None, start_speed: float | None = None) -> Reference:
    """The reference for the tracker (see :func:`build_reference_plan`, which also returns the speed plan)."""
    return build_reference_plan(path, speed, prediction, config, start_speed)[0]


def build_reference_plan(path: np.ndarray, speed: float, prediction: np.ndarray | None = None,
                         config: ReferenceConfig | None = None, start_speed: float | None = None,
                         bounds: np.ndarray | None = None) -> tuple[Reference, SpeedPlan | None]:
    """The reference for the tracker from a planned ``path`` (P, 2) m at reference ``speed`` m/s.

    The path is resampled every ``spacing_m``, smoothed (``smoothing_m``) and resampled again; the
    speed is the reference speed capped at 20 km/h, by the lateral-acceleration limit in turns,
    and by the distance to the pedestrians of ``prediction`` (N, T, 2) where they are predicted
    when the scooter gets there (re-timed once with the slowed profile), then limited in
    acceleration and braking from ``start_speed`` (default: the capped speed at the start) to rest
    at the goal; time stamps follow from the profile. With ``speed_mode="timed"`` the pedestrian
    part is the time-indexed speed plan of ``ecas_mj.planning.speed`` instead (returned too; else
    None), which also keeps the wheels off the edges of ``bounds`` (K, 2) m when given.
    """
    cfg = config or ReferenceConfig()
    path = np.asarray(path, dtype=np.float64)
    if path.ndim != 2 or path.shape[1] != 2 or path.shape[0] < 1:
        raise ValueError(f"path must be an (M >= 1, 2) array of [x, y] points, got shape {path.shape}")
    if not np.isfinite(path).all():
        raise ValueError("path has a NaN or infinite point")
    if not (speed > 0 and math.isfinite(speed)):
        raise ValueError(f"reference speed must be a positive number of m/s, got {speed}")
    pred = check_prediction(prediction) if prediction is not None else np.zeros((0, 1, 2))
    path_length = float(np.hypot(*np.diff(path, axis=0).T).sum()) if path.shape[0] >= 2 else 0.0
    if cfg.extend_m > 0 and path.shape[0] >= 2:
        tail = path[-1] - path[-2]
        norm = float(np.hypot(*tail))
        if norm > 1e-9:
            path = np.vstack([path, path[-1] + tail / norm * cfg.extend_m])
    xy = resample_even(path, cfg.spacing_m)
    sigma = cfg.smoothing_m / cfg.spacing_m
    xy = resample_even(smooth(xy, sigma), cfg.spacing_m) if sigma > 0 else xy
    s, yaw, curvature = geometry(xy)
    v_top = min(speed, cfg.max_speed_mps)
    turn_cap = np.sqrt(cfg.lateral_accel_mps2 / np.maximum(np.abs(curvature), 1e-9))
    v_floor = min(cfg.min_speed_mps, v_top)
    v0 = float(start_speed) if start_speed is not None else math.inf
    if v0 < 0:
        raise ValueError(f"start_speed must be >= 0 m/s, got {start_speed}")
    v_end = 0.0 if cfg.stop_at_goal else math.inf
    cap = np.minimum(v_top, turn_cap)
    v = speed_profile(s, cap, v0, v_end, cfg.accel_mps2, cfg.decel_mps2)
    if cfg.speed_mode == "timed":
        # the caps the plan must respect: curves and the stop at the end (the profile's own backward pass)
        plan_cap = speed_profile(s, cap, math.inf, v_end, math.inf, cfg.decel_mps2)
        v_start = v0 if math.isfinite(v0) else float(plan_cap[0])
        plan = plan_speed(xy, s, plan_cap, pred, v_start, v_top, cfg.speed_plan, bounds,
                          edge_until_s=path_length + 1.0)  # the run-out past the finish may leave the area
        s_ref = wait_points(plan, s)  # the plan's waits as points of their own
        if s_ref.size != s.size:
            xy = np.column_stack([np.interp(s_ref, s, xy[:, 0]), np.interp(s_ref, s, xy[:, 1])])
            yaw, curvature, plan_cap = (np.interp(s_ref, s, a) for a in (yaw, curvature, plan_cap))
            s = s_ref
        v, t = profile_on_path(plan, s, plan_cap, cfg.accel_mps2, cfg.decel_mps2)
        v = np.minimum(v, cfg.max_speed_mps)
        return Reference(xy=xy, yaw=yaw, speed=v, t=t, s=s, curvature=curvature), plan
    if pred.shape[0] and cfg.speed_mode == "proximity":
        for _ in range(2):  # time with the current profile, slow near pedestrians then, re-time
            d = pedestrian_clearance(xy, time_stamps(s, v), pred, cfg.prediction_dt_s)
            near = np.clip((d - cfg.stop_distance_m) / (cfg.slow_distance_m - cfg.stop_distance_m), 0.0, 1.0)
            ped_cap = v_floor + (v_top - v_floor) * near
            v = speed_profile(s, np.minimum(cap, ped_cap), v0, v_end, cfg.accel_mps2, cfg.decel_mps2)
    v = np.minimum(v, cfg.max_speed_mps)
    return Reference(xy=xy, yaw=yaw, speed=v, t=time_stamps(s, v), s=s, curvature=curvature), None
