"""The planner interface: PlanResult, the input checks every planner runs, shared path and prediction helpers, the straight baseline.

Every planner is a function::

    plan(start, goal, prediction, bounds, static_obstacles=None, config=None, rng=None, *, speed=None)
        -> PlanResult

``start``, ``goal``: (2,) world m, both inside ``bounds``. ``prediction``: (N, T, 2) world m, the
N pedestrians' predicted positions at T steps of ``config.prediction_dt_s`` (0.4 s), step k at
``(k + 1) * dt`` after now (the predictor's output); a pedestrian may be missing as a whole row of
NaN, never at some steps only. ``bounds``: (K, 2) m, the convex drivable polygon. ``static_obstacles``:
(K, 2) m points or None. ``rng``: the only source of randomness (the escape perturbations).
``speed``: m/s, the reference speed that times the path (used by the time-aware planner; default
the config's).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from ecas_mj import geometry
from ecas_mj.data import DT



@dataclass(frozen=True)
class PlanResult:
    """What a planner returns."""

    path: np.ndarray  # (M, 2) world m, from the start; consecutive points at most max_step_m apart
    reached_goal: bool  # the walk ended within the goal tolerance (else: the best path found)
    iterations: int  # walk steps taken (descent steps plus perturbation sub-steps)
    escapes: int  # local minima left by a random perturbation
    indirect_points: np.ndarray  # (E, 2) world m, where each escape started (the paper's yellow points)
    plan_time_ms: float  # ms, wall-clock time of the whole plan() call, input checks included
    info: dict[str, Any] = field(default_factory=dict, compare=False)  # planner-specific extras


@dataclass(frozen=True)
class PlanInputs:
    """Validated planner inputs (float64 arrays)."""

    start: np.ndarray  # (2,) m
    goal: np.ndarray  # (2,) m
    prediction: np.ndarray  # (N', T, 2) m, the pedestrians that are present (all-NaN rows dropped)
    polygon: np.ndarray  # (K, 2) m, counter-clockwise convex drivable polygon
    normals: np.ndarray  # (K, 2), unit outward edge normals
    offsets: np.ndarray  # (K,) m, normals @ q <= offsets inside
    static_obstacles: np.ndarray  # (S, 2) m, possibly empty


def _point(value: Any, name: str) -> np.ndarray:
    q = np.asarray(value, dtype=np.float64)
    if q.shape != (2,):
        raise ValueError(f"{name} must be an [x, y] point in metres, got an array of shape {q.shape}")
    if not np.isfinite(q).all():
        raise ValueError(f"{name} must be finite, got {q.tolist()}")
    return q


def check_prediction(prediction: Any) -> np.ndarray:
    """Validate a (N, T, 2) prediction; return the rows of present pedestrians as float64.

    NaN is allowed only as a whole missing pedestrian (every step, both coordinates).
    """
    pred = np.asarray(prediction, dtype=np.float64)
    if pred.ndim != 3 or pred.shape[2] != 2 or pred.shape[1] < 1:
        raise ValueError(f"prediction must have shape (N pedestrians, T >= 1 steps, 2), got {pred.shape}")
    if np.isinf(pred).any():
        i, k = np.argwhere(np.isinf(pred).any(axis=2))[0]
        raise ValueError(f"prediction[{i}] step {k} is infinite")
    nan = np.isnan(pred)
    whole = nan.all(axis=(1, 2))
    partial = nan.any(axis=(1, 2)) & ~whole
    if partial.any():
        i = int(np.nonzero(partial)[0][0])
        steps = np.nonzero(nan[i].any(axis=1))[0].tolist()
        raise ValueError(
            f"prediction[{i}] is NaN at steps {steps} of {pred.shape[1]} only: a pedestrian must be "
            "predicted at every step or be missing (NaN) at all of them"
        )
    return pred[~whole]


def check_inputs(start: Any, goal: Any, prediction: Any, bounds: Any, static_obstacles: Any = None,
                 static_radius: float = 0.0) -> PlanInputs:
    """Run the checks every planner needs; raise ValueError saying what is wrong and where."""
    start = _point(start, "start")
    goal = _point(goal, "goal")
    polygon = geometry.convex_polygon(bounds, "bounds")
    normals, offsets = geometry.halfplanes(polygon)
    for name, q in (("start", start), ("goal", goal)):
        d = geometry.edge_distances(q, normals, offsets)
        if (d < -1e-9).any():
            k = int(np.argmin(d))
            raise ValueError(
                f"{name} {q.round(3).tolist()} m is outside the drivable area: {-d[k]:.3f} m beyond "
                f"the bounds edge from {polygon[k].round(3).tolist()} to {polygon[(k + 1) % len(polygon)].round(3).tolist()}"
            )
    pred = check_prediction(prediction)
    if static_obstacles is None:
        static = np.zeros((0, 2))
    else:
        static = np.asarray(static_obstacles, dtype=np.float64)
        if static.ndim != 2 or static.shape[1] != 2:
            raise ValueError(f"static_obstacles must be a (K, 2) array of [x, y] points, got shape {static.shape}")
        if not np.isfinite(static).all():
            raise ValueError("static_obstacles must be finite (no NaN or inf)")
    if static.shape[0]:
        for name, q in (("goal", goal), ("start", start)):
            d = np.hypot(*(static - q).T)
            k = int(np.argmin(d))
            if d[k] < static_radius:
                raise ValueError(
                    f"{name} {q.round(3).tolist()} m lies inside static obstacle {k} at "
                    f"{static[k].round(3).tolist()} ({d[k]:.3f} m < its radius {static_radius} m)"
                )
    return PlanInputs(start, goal, pred, polygon, normals, offsets, static)


def densify(a: np.ndarray, b: np.ndarray, max_step: float) -> np.ndarray:
    """(n, 2): points from a (excluded) to b (included), evenly spaced at most ``max_step`` m apart."""
    n = max(1, int(np.ceil(np.hypot(*(b - a)) / max_step - 1e-9)))
    return a + (b - a) * (np.arange(1, n + 1) / n)[:, None]


def timed_clearance(path: np.ndarray, speed: float, positions_at: Callable[[np.ndarray], np.ndarray],
                    spacing: float = 0.05) -> float:
    """The smallest distance (m) between the path, timed at constant ``speed`` m/s from t = 0 at its
    first point, and any pedestrian at that time; inf when no pedestrian is ever present.

    ``positions_at(t)`` maps times (M,) s to positions (M, N, 2) m, NaN where absent. The path is
    resampled every ``spacing`` m so that a pass between two path points is not missed.
    """
    path = np.asarray(path, dtype=np.float64)
    seg = np.hypot(*np.diff(path, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] <= 0:
        fine, fs = path[:1], s[:1]
    else:
        fs = np.linspace(0.0, s[-1], max(2, int(np.ceil(s[-1] / spacing)) + 1))
        fine = np.stack([np.interp(fs, s, path[:, 0]), np.interp(fs, s, path[:, 1])], axis=1)
    peds = positions_at(fs / speed)  # (M, N, 2)
    if peds.size == 0:
        return float("inf")
    d = np.hypot(peds[..., 0] - fine[:, None, 0], peds[..., 1] - fine[:, None, 1])
    return float(np.nanmin(d)) if np.isfinite(d).any() else float("inf")


def predicted_positions(prediction: np.ndarray, times: np.ndarray, dt: float) -> np.ndarray:
    """(N, J, 2) m: the pedestrians of ``prediction`` (N, T, 2), step k at (k + 1) * ``dt`` s, at
    ``times`` (J,) s, linear in time between steps, linearly extrapolated before the first step and
    after the last one (constant velocity)."""
    prediction = np.asarray(prediction, dtype=np.float64)
    n, steps, _ = prediction.shape
    times = np.asarray(times, dtype=np.float64)
    if steps == 1:
        return np.broadcast_to(prediction[:, :1], (n, times.size, 2)).copy()
    u = times / dt - 1.0
    k = np.clip(np.floor(u), 0, steps - 2).astype(np.intp)
    f = (u - k)[None, :, None]
    a = prediction[:, k]
    return a + f * (prediction[:, k + 1] - a)


def resample(path: np.ndarray, n: int) -> np.ndarray:
    """(n, 2): ``path`` (M, 2) resampled at n points evenly spaced in arc length (ends kept)."""
    seg = np.hypot(*np.diff(path, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] <= 0:
        return np.repeat(path[:1], n, axis=0)
    u = np.linspace(0.0, s[-1], n)
    return np.column_stack([np.interp(u, s, path[:, 0]), np.interp(u, s, path[:, 1])])


@dataclass(frozen=True)
class StraightConfig:
    """The straight baseline: the segment start -> goal, no avoidance."""

    step_m: float = 0.25  # m, spacing of the sampled segment
    prediction_dt_s: float = DT  # s, accepted for interface parity (unused)


def plan_straight(start, goal, prediction, bounds, static_obstacles=None, config: StraightConfig | None = None,
                  rng: np.random.Generator | None = None, *, speed: float | None = None) -> PlanResult:
    """The baseline planner: the straight line from start to goal, sampled every ``step_m``."""
    t0 = time.perf_counter()
    cfg = config or StraightConfig()
    inp = check_inputs(start, goal, prediction, bounds, static_obstacles)
    path = np.vstack([inp.start, densify(inp.start, inp.goal, cfg.step_m)])
    return PlanResult(path=path, reached_goal=True, iterations=len(path) - 1, escapes=0,
                      indirect_points=np.zeros((0, 2)), plan_time_ms=(time.perf_counter() - t0) * 1e3)


#END
