"""The time-aware planner: gradient descent on a potential whose pedestrian repulsion is indexed by arrival time.

The paper repels the path from the union of every predicted position over the horizon, so it
also avoids where a pedestrian *will have been* (and walls off the sidewalk behind every crossing
pedestrian). Here the repulsion a point of the path feels comes from where each pedestrian is
predicted to be when the scooter gets there::

    t(q) = s(q) / v_ref                       arrival time from the arc length s and the reference speed
    D(q, t) = min_i  distance(q, segment p_i(t - w) .. p_i(t + w))
    U(q, t) = U_att(q) + U_bnd(q) + U_obs(D_static(q)) + U_obs(D(q, t))    eqs. (1)-(4), same gains

``p_i(t)`` interpolates the prediction linearly in time (step k at (k + 1) dt), extrapolates it
back to t = 0 and, past the horizon, forward at the last predicted velocity. The window
``w = time_window_s`` stands for the uncertainty of the arrival time (the tracker slows near
pedestrians and in turns, so it gets to a point later than s / v_ref).

Two gradient stages, both on that potential, evaluated along the path (no grid):

1. the paper's walk (``descent.gradient_walk``: normalised-gradient steps, local-minimum
   detection, random perturbation escapes) with ``t = s / v_ref`` of the walk itself; it decides
   where the path goes round whom, and gives reached_goal, escapes and the indirect points;
2. a covariant gradient descent of whole paths on ``sum_k U_rep(q_k, t_k) ds`` plus an elastic
   energy (:func:`refine_paths`), started from the walk's path without its loops, from the
   straight segment and from random perturbations of both (``restarts`` in all, descended at
   once); the lowest-energy result is the plan. The walk only looks at the present point; this
   stage moves earlier points away from a pedestrian met later, which is what a timed field needs.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from numba import njit
from scipy.linalg import get_lapack_funcs

from ecas_mj import geometry
from ecas_mj.planning import potential
from ecas_mj.planning.base import PlanInputs, PlanResult, check_inputs, resample
from ecas_mj.planning.descent import APFConfig, gradient_walk
from ecas_mj.types import SPEED_LIMIT


@dataclass(frozen=True)
class TemporalConfig(APFConfig):
    """The paper's constants (inherited) plus those of the time index."""

    speed_mps: float = 3.0  # m/s, reference speed that times the path when plan() gets no speed
    time_window_s: float = 0.6  # s, the arrival-time uncertainty: repel from p_i(t - w .. t + w)
    table_dt_s: float = 0.05  # s, time step of the pedestrians' lookup table
    table_horizon_s: float = 60.0  # s, the table's end: a later arrival sees the pedestrians as they are then
    # --- refinement: covariant gradient descent of the whole path on the same time-indexed potential
    refine_iterations: int = 20  # descent iterations on the path (0: return the walk as it is)
    restarts: int = 8  # paths descended at once: the walk's and restarts-1 random perturbations of it
    restart_amplitude_m: float = 1.5  # m, standard deviation of a perturbation's lateral bump
    lateral_offsets_m: tuple[float, ...] = (-2.0, -1.0, 1.0, 2.0)  # m, extra deterministic starting paths:
    # the straight segment moved sideways by each offset (left positive), ramped in and out
    offset_ramp_m: float = 3.0  # m, length over which such a path moves out at the start and back at the end
    offset_return: bool = True  # the offset paths come back to the goal (False: they end beside it, for
    # a finish line rather than a goal point)
    refine_spacing_m: float = 0.25  # m, even spacing of the refined path's points
    tension: float = 0.5  # energy per metre of stretch: weight of the path's squared slope |q'|^2 ds
    bending_stiffness: float = 0.5  # energy m^2: weight of the path's squared curvature |q''|^2 ds
    refine_rate: float = 0.3  # fraction of the preconditioned step taken per iteration (0, 1]
    refine_max_gradient: float = 10.0  # 1/m, cap on a point's repulsion gradient (the barrier's steepest pull)
    refine_max_move_m: float = 0.3  # m, the most any point moves in the first iteration
    refine_shrink: float = 0.8  # fraction by which that bound shrinks, linearly, by the last iteration
    refine_tolerance_m: float = 1e-3  # m, stop when no point moved more than this in one iteration

    def __post_init__(self) -> None:
        super().__post_init__()
        if not (0 < self.speed_mps <= SPEED_LIMIT):
            raise ValueError(f"TemporalConfig.speed_mps must be in (0, {SPEED_LIMIT:.3f}] m/s, got {self.speed_mps}")
        if not (0 <= self.refine_shrink < 1):
            raise ValueError("TemporalConfig.refine_shrink must be in [0, 1)")
        if not (0 < self.refine_rate <= 1) or self.refine_spacing_m <= 0 or self.bending_stiffness <= 0 or self.tension <= 0:
            raise ValueError("TemporalConfig: refine_rate in (0, 1], refine_spacing_m, tension, bending_stiffness > 0 required")
        if self.refine_spacing_m > self.max_step_m:
            raise ValueError("TemporalConfig.refine_spacing_m must not exceed max_step_m")
        if self.restarts < 1:
            raise ValueError("TemporalConfig.restarts must be >= 1")
        if self.time_window_s < 0 or not self.table_dt_s > 0 or not self.table_horizon_s > 0:
            raise ValueError("TemporalConfig: time_window_s >= 0, table_dt_s > 0 and table_horizon_s > 0 required")


class TimedPedestrians:
    """The predicted pedestrians as a lookup table over time, and the distance D(q, t) to them.

    The table holds every pedestrian every ``table_dt`` s from 0 to ``duration`` s (the longest
    ride the walk can make, plus the window); a time is read at its nearest row (an error of at
    most ``table_dt/2`` times a walking speed: 4.5 cm at 1.8 m/s for 0.05 s) and clamped to the
    table. Within the window ``[t - w, t + w]`` each pedestrian's motion is taken as the straight
    segment between its two ends, and D is the distance to the closest point of the closest segment.
    """

    def __init__(self, prediction: np.ndarray, cfg: TemporalConfig, duration: float):
        self.n = prediction.shape[0]
        self.window = cfg.time_window_s
        self.table_dt = cfg.table_dt_s
        times = np.arange(0.0, duration + cfg.time_window_s + 2 * cfg.table_dt_s, cfg.table_dt_s)
        # (rows, N) m: x and y of every pedestrian at every row (``predicted_positions``, compiled)
        self.tx, self.ty = _position_table(np.ascontiguousarray(prediction, dtype=np.float64), times,
                                           cfg.prediction_dt_s)
        self.last = self.tx.shape[0] - 1

    def _rows(self, t: np.ndarray) -> np.ndarray:
        return np.clip(np.rint(t / self.table_dt), 0, self.last).astype(np.intp)

    def positions(self, times: np.ndarray) -> np.ndarray:
        """(M, N, 2) m: the pedestrians at ``times`` (M,) s, read off the table."""
        r = self._rows(np.asarray(times, dtype=np.float64))
        return np.stack([self.tx[r], self.ty[r]], axis=-1)

    def nearest(self, xy: np.ndarray, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """For points ``xy`` (M, 2) m reached at ``times`` (M,) s: D (M,) m and the unit vector
        (M, 2) from the closest pedestrian point to the point (zero where D = 0); D = inf if N = 0."""
        d, ux, uy = self.nearest_xy(xy[:, 0], xy[:, 1], np.asarray(times, dtype=np.float64))
        return d, np.stack([ux, uy], axis=1)

    def nearest_xy(self, x: np.ndarray, y: np.ndarray, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`nearest` with coordinates apart: x, y, times (M,) -> D, unit x, unit y (M,)."""
        m = x.shape[0]
        if self.n == 0:
            return np.full(m, np.inf), np.zeros(m), np.zeros(m)
        return _nearest_points(np.ascontiguousarray(x, dtype=np.float64), np.ascontiguousarray(y, dtype=np.float64),
                               np.ascontiguousarray(times, dtype=np.float64), self.tx, self.ty, self.window,
                               self.table_dt)

    def nearest_one(self, x: float, y: float, t: float) -> tuple[float, float, float]:
        """:meth:`nearest` for one point (x, y) m at time t s: (D m, unit vector x, y); the walk's hot path."""
        if self.n == 0:
            return math.inf, 0.0, 0.0
        return _nearest_point(float(x), float(y), float(t), self.tx, self.ty, self.window, self.table_dt)


@njit(cache=True)
def _position_table(prediction: np.ndarray, times: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """x, y (J, N) m of the pedestrians of ``prediction`` (N, T, 2) at ``times`` (J,) s: the arithmetic of
    ``planning.base.predicted_positions`` (linear between steps, continued at both ends), written out."""
    n, steps = prediction.shape[0], prediction.shape[1]
    tx, ty = np.empty((times.shape[0], n)), np.empty((times.shape[0], n))
    for j in range(times.shape[0]):
        if steps == 1:
            for i in range(n):
                tx[j, i], ty[j, i] = prediction[i, 0, 0], prediction[i, 0, 1]
            continue
        u = times[j] / dt - 1.0
        k = int(min(max(np.floor(u), 0.0), steps - 2))
        f = u - k
        for i in range(n):
            ax, ay = prediction[i, k, 0], prediction[i, k, 1]
            tx[j, i] = ax + f * (prediction[i, k + 1, 0] - ax)
            ty[j, i] = ay + f * (prediction[i, k + 1, 1] - ay)
    return tx, ty


@njit(cache=True)
def _table_row(t: float, table_dt: float, last: int) -> int:
    """The lookup table's row nearest to time t (rounded half to even), clamped to [0, last]."""
    return min(max(int(np.rint(t / table_dt)), 0), last)


@njit(cache=True)
def _nearest_sq(x: float, y: float, t: float, tx: np.ndarray, ty: np.ndarray, window: float,
                table_dt: float) -> tuple[float, float, float]:
    """(squared distance, rx, ry): the offset from the closest point of the closest pedestrian's segment
    p_i(t - w) .. p_i(t + w) (the first such pedestrian on ties) to (x, y); the arithmetic of
    ``TimedPedestrians`` step by step, so that the result is the same to the bit as the array form."""
    last = tx.shape[0] - 1
    r0 = _table_row(t - window, table_dt, last)
    r1 = _table_row(t + window, table_dt, last)
    best, best_x, best_y = np.inf, 0.0, 0.0
    for i in range(tx.shape[1]):
        ax, ay = tx[r0, i], ty[r0, i]
        rx = x - ax
        ry = y - ay
        if window > 0:
            bx = tx[r1, i] - ax
            by = ty[r1, i] - ay
            u = (rx * bx + ry * by) / max(bx * bx + by * by, 1e-12)
            u = min(max(u, 0.0), 1.0)
            rx -= u * bx
            ry -= u * by
        d2 = rx * rx + ry * ry
        if d2 < best:
            best, best_x, best_y = d2, rx, ry
    return best, best_x, best_y


@njit(cache=True)
def _nearest_points(x: np.ndarray, y: np.ndarray, times: np.ndarray, tx: np.ndarray, ty: np.ndarray, window: float,
                    table_dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """D, unit x, unit y (M,) of points (x, y) reached at ``times`` (M,): ``TimedPedestrians.nearest_xy``."""
    m = x.shape[0]
    d, ux, uy = np.empty(m), np.empty(m), np.empty(m)
    for k in range(m):
        d2, rx, ry = _nearest_sq(x[k], y[k], times[k], tx, ty, window, table_dt)
        dm = math.sqrt(d2)
        inv = 1.0 / max(dm, 1e-12)
        d[k], ux[k], uy[k] = dm, rx * inv, ry * inv
    return d, ux, uy


@njit(cache=True)
def _nearest_point(x: float, y: float, t: float, tx: np.ndarray, ty: np.ndarray, window: float,
                   table_dt: float) -> tuple[float, float, float]:
    """``TimedPedestrians.nearest_one``: (D, unit x, unit y) of one point, (0, 0, 0) inside a pedestrian."""
    d2, rx, ry = _nearest_sq(x, y, t, tx, ty, window, table_dt)
    d = math.sqrt(d2)
    if d <= 0:
        return 0.0, 0.0, 0.0
    return d, rx / d, ry / d


def static_nearest(static: np.ndarray, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """D (M,) m to the closest static point and the unit vector (M, 2) from it; inf when there is none."""
    if static.shape[0] == 0:
        return np.full(xy.shape[0], np.inf), np.zeros_like(xy)
    rel = xy[:, None, :] - static[None]
    d = np.hypot(rel[..., 0], rel[..., 1])
    k = np.argmin(d, axis=1)
    rows = np.arange(xy.shape[0])
    dm = d[rows, k]
    return dm, rel[rows, k] / np.maximum(dm, 1e-12)[:, None]


def resample_batch(q: np.ndarray, m: int) -> np.ndarray:
    """(K, m, 2): each of K paths (K, M, 2) resampled at m points evenly spaced in its arc length."""
    k, big_m, _ = q.shape
    seg = np.hypot(*np.moveaxis(np.diff(q, axis=1), -1, 0))  # (K, M-1)
    s = np.concatenate([np.zeros((k, 1)), np.cumsum(seg, axis=1)], axis=1)  # (K, M)
    total = np.maximum(s[:, -1:], 1e-12)
    target = total * np.linspace(0.0, 1.0, m)[None, :]  # (K, m)
    # one searchsorted over all paths: offset each path's arc lengths so that they do not overlap
    offset = (np.arange(k) * (float(total.max()) + 1.0))[:, None]
    idx = np.searchsorted((s + offset).ravel(), (target + offset).ravel(), side="right").reshape(k, m) - 1
    idx -= (np.arange(k) * big_m)[:, None]
    idx = np.clip(idx, 0, big_m - 2)
    rows = np.arange(k)[:, None]
    s0 = s[rows, idx]
    frac = np.clip((target - s0) / np.maximum(s[rows, idx + 1] - s0, 1e-12), 0.0, 1.0)[..., None]
    return q[rows, idx] + frac * (q[rows, idx + 1] - q[rows, idx])


def repulsion_gradient(inp: PlanInputs, peds: TimedPedestrians, x: np.ndarray, y: np.ndarray, times: np.ndarray,
                       cfg: TemporalConfig) -> tuple[np.ndarray, np.ndarray]:
    """(g_x, g_y), each (M,): gradient of the repulsive terms (boundary barrier, static points,
    pedestrians at ``times`` (M,) s) at points (x, y) (M,) m, each point's norm capped at
    ``refine_max_gradient``. Inside d_min an obstacle keeps the pull it has at d_min (pointing
    away), so that a point caught inside is still pushed out (the potential itself is flat there)."""
    nrm = inp.normals
    d = inp.offsets[None, :] - (x[:, None] * nrm[:, 0] + y[:, None] * nrm[:, 1])  # (M, E) edge distances
    slope = potential.boundary_barrier_slope(d, cfg.boundary_alpha_m, cfg.boundary_influence_m)
    gx = -cfg.boundary_gain * (slope @ nrm[:, 0])
    gy = -cfg.boundary_gain * (slope @ nrm[:, 1])
    floor = cfg.min_distance_m * (1 + 1e-9)
    sources = [peds.nearest_xy(x, y, times)]
    if inp.static_obstacles.shape[0]:
        sd, sa = static_nearest(inp.static_obstacles, np.stack([x, y], axis=1))
        sources.append((sd, sa[:, 0], sa[:, 1]))
    for dist, ux, uy in sources:
        k = potential.obstacle_potential_slope(np.maximum(dist, floor), cfg.obstacle_gain,
                                               cfg.influence_radius_m, cfg.min_distance_m)
        gx = gx + k * ux
        gy = gy + k * uy
    scale = np.minimum(1.0, cfg.refine_max_gradient / np.maximum(np.sqrt(gx * gx + gy * gy), 1e-12))
    return gx * scale, gy * scale


def path_metric(n: int, ds: float, tension: float, stiffness: float) -> np.ndarray:
    """The (n x n) metric of the path's quadratic energy on its n interior points, banded upper form (3, n).

    ``tension/ds * K1^T K1 + stiffness/ds^3 * K2^T K2`` with K1, K2 the first- and second-difference
    operators (ends fixed): the Hessian of ``tension/2 sum |q'|^2 ds + stiffness/2 sum |q''|^2 ds``.
    """
    a, b = tension / ds, stiffness / ds**3
    ab = np.zeros((3, n))
    ab[2, :] = 2.0 * a + 6.0 * b
    ab[2, 0] = ab[2, -1] = 2.0 * a + 5.0 * b
    ab[1, 1:] = -a - 4.0 * b
    ab[0, 2:] = b
    return ab


def _arc(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Segment lengths (K, m-1) and arc lengths (K, m) of K paths (K, m, 2)."""
    seg = np.hypot(*np.moveaxis(np.diff(q, axis=1), -1, 0))
    return seg, np.concatenate([np.zeros((q.shape[0], 1)), np.cumsum(seg, axis=1)], axis=1)


def path_energy(inp: PlanInputs, peds: TimedPedestrians, q: np.ndarray, cfg: TemporalConfig, speed: float) -> np.ndarray:
    """(K,): the energy each of K paths (K, m, 2) is descended on (see :func:`refine_paths`)."""
    k, m, _ = q.shape
    seg, s = _arc(q)
    ds = np.maximum(seg.mean(axis=1), 1e-9)
    flat = q.reshape(-1, 2)
    u = potential.boundary_potential(flat, inp.normals, inp.offsets, cfg.boundary_gain,
                                     cfg.boundary_alpha_m, cfg.boundary_influence_m)
    for d, _ in (peds.nearest(flat, s.ravel() / speed), static_nearest(inp.static_obstacles, flat)):
        u = u + potential.obstacle_potential(d, cfg.obstacle_gain, cfg.influence_radius_m, cfg.min_distance_m)
    bend = np.diff(q, n=2, axis=1)
    return (u.reshape(k, m).sum(axis=1) * ds + 0.5 * cfg.tension * (seg**2).sum(axis=1) / ds
            + 0.5 * cfg.bending_stiffness * (bend**2).sum(axis=(1, 2)) / ds**3)


RESAMPLE_EVERY = 3  # refinement iterations between even resamplings (points drift little along the path)


def refine_paths(inp: PlanInputs, peds: TimedPedestrians, q: np.ndarray, cfg: TemporalConfig, speed: float) -> np.ndarray:
    """Covariant gradient descent of K paths (K, m, 2) at once on the time-indexed potential (CHOMP's update).

    A path's energy is ``sum_k U_rep(q_k, t_k) ds + tension/2 sum |q'|^2 ds + stiffness/2 sum |q''|^2 ds``:
    the repulsive part of eqs. (2)-(3) at every point at its arrival time ``t_k = s_k / speed``,
    plus the elastic energy of a taut, smooth path (whose minimum, the straight segment between
    the fixed ends, plays the role of eq. (1)'s attraction). Each iteration times the points,
    takes the repulsion gradient (without its component along the path, which would only slide
    points along it), steps against the energy gradient preconditioned by the elastic metric
    (so that a push at one point moves its neighbourhood smoothly), at most ``refine_max_move_m``
    per point, shrinking by ``refine_shrink`` over the iterations (a trust region: the time-indexed
    gradient is only good near where it was taken),
    keeps the points inside the bounds and, every few iterations, resamples every path evenly. The
    metric uses the mean spacing of all K paths.
    """
    pbtrf, pbtrs = get_lapack_funcs(("pbtrf", "pbtrs"), dtype=np.float64)
    k, m, _ = q.shape
    if cfg.refine_iterations <= 0 or m < 4:
        return q
    n = m - 2
    qx = np.ascontiguousarray(q[..., 0])  # (K, m) m
    qy = np.ascontiguousarray(q[..., 1])
    frac = np.arange(1, m - 1) / (m - 1)
    line_x = qx[:, :1] + (qx[:, -1:] - qx[:, :1]) * frac  # (K, n): the straight segment's interior points
    line_y = qy[:, :1] + (qy[:, -1:] - qy[:, :1]) * frac
    nrm, off, margin = inp.normals, inp.offsets, cfg.boundary_margin_m
    chol, chol_ds = None, 0.0
    for it in range(cfg.refine_iterations):
        dx, dy = np.diff(qx, axis=1), np.diff(qy, axis=1)
        seg = np.sqrt(dx * dx + dy * dy)  # (K, m-1)
        ds = max(float(seg.mean()), 1e-6)
        if chol is None or abs(ds - chol_ds) > 0.05 * chol_ds:  # the metric barely changes: refactor rarely
            chol, info = pbtrf(path_metric(n, ds, cfg.tension, cfg.bending_stiffness))
            if info != 0:
                raise RuntimeError(f"refine_paths: the path metric is not positive definite (LAPACK info {info})")
            chol_ds = ds
        ix, iy = qx[:, 1:-1], qy[:, 1:-1]
        times = np.cumsum(seg, axis=1)[:, :-1] / speed  # (K, n) s, arrival at the interior points
        gx, gy = repulsion_gradient(inp, peds, ix.ravel(), iy.ravel(), times.ravel(), cfg)
        gx, gy = gx.reshape(k, n), gy.reshape(k, n)
        tx, ty = qx[:, 2:] - qx[:, :-2], qy[:, 2:] - qy[:, :-2]
        inv = 1.0 / np.maximum(np.sqrt(tx * tx + ty * ty), 1e-12)
        tx *= inv
        ty *= inv
        along = gx * tx + gy * ty
        gx -= along * tx
        gy -= along * ty
        push, info = pbtrs(chol, np.concatenate([gx, gy], axis=0).T * ds)  # (n, 2K): M^-1 (g ds), all paths
        sx = cfg.refine_rate * (push[:, :k].T + ix - line_x)
        sy = cfg.refine_rate * (push[:, k:].T + iy - line_y)
        biggest = np.sqrt((sx * sx + sy * sy).max(axis=1))
        # the trust region shrinks linearly from refine_max_move_m to (1 - refine_shrink) of it
        radius = cfg.refine_max_move_m * (1.0 - cfg.refine_shrink * it / max(cfg.refine_iterations - 1, 1))
        scale = np.minimum(1.0, radius / np.maximum(biggest, 1e-12))[:, None]
        new_x, new_y = ix - sx * scale, iy - sy * scale
        # back inside the bounds shrunk by the margin: push along the most violated edge, a few rounds
        for _ in range(3):
            d = off - margin - (new_x[..., None] * nrm[:, 0] + new_y[..., None] * nrm[:, 1])  # (K, n, E)
            e = np.argmin(d, axis=-1)
            worst = np.take_along_axis(d, e[..., None], axis=-1)[..., 0]
            if not (worst < 0).any():
                break
            worst = np.minimum(worst, 0.0)
            new_x = new_x + worst * nrm[e, 0]
            new_y = new_y + worst * nrm[e, 1]
        moved = max(float(np.abs(new_x - ix).max()), float(np.abs(new_y - iy).max()))
        qx[:, 1:-1] = new_x
        qy[:, 1:-1] = new_y
        done = moved < cfg.refine_tolerance_m or it == cfg.refine_iterations - 1
        if done or it % RESAMPLE_EVERY == RESAMPLE_EVERY - 1:
            q = resample_batch(np.stack([qx, qy], axis=-1), m)
            qx, qy = np.ascontiguousarray(q[..., 0]), np.ascontiguousarray(q[..., 1])
        if done:
            break
    return np.stack([qx, qy], axis=-1)


def remove_loops(path: np.ndarray) -> np.ndarray:
    """``path`` (M, 2) with every self-intersection cut out: where segment i crosses a later
    segment j, the route goes from segment i straight to segment j through the crossing point.
    (A loop in the walk is where it circled in a minimum or waited for a pedestrian to pass.)"""
    if path.shape[0] < 4:
        return path
    a, b = path[:-1], path[1:]
    d = b - a

    def cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
        return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]

    # proper crossings of segment i with a later, non-adjacent segment j: candidates are the pairs
    # whose bounding boxes overlap (few), then the exact test on those
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    overlap = ((lo[:, None, 0] <= hi[None, :, 0]) & (lo[None, :, 0] <= hi[:, None, 0])
               & (lo[:, None, 1] <= hi[None, :, 1]) & (lo[None, :, 1] <= hi[:, None, 1]))
    ii, jj = np.nonzero(np.triu(overlap, k=2))
    if ii.size == 0:
        return path
    di, dj, w = d[ii], d[jj], a[jj] - a[ii]
    den = cross(di, dj)
    with np.errstate(divide="ignore", invalid="ignore"):
        t_ij = cross(w, dj) / den
        u_ij = cross(w, di) / den
    ok = (np.abs(den) > 1e-12) & (t_ij > 0) & (t_ij < 1) & (u_ij > 0) & (u_ij < 1)
    if not ok.any():
        return path
    n = a.shape[0]
    last: dict[int, tuple[int, float]] = {}  # segment i -> the latest segment j it crosses, and where on i
    for i, j, t_i in zip(ii[ok].tolist(), jj[ok].tolist(), t_ij[ok].tolist()):
        if i not in last or j > last[i][0]:
            last[i] = (j, t_i)
    out = [path[0]]
    i = 0
    while i < n:
        if i in last:
            j, t_i = last[i]
            out.append(a[i] + t_i * d[i])
            i = j
        else:
            out.append(b[i])
            i += 1
    return np.array(out)


def restart_paths(inp: PlanInputs, path: np.ndarray, cfg: TemporalConfig, rng: np.random.Generator) -> np.ndarray:
    """(K, m, 2), K = ``restarts``: the starting paths of the refinement, all resampled at the same
    m points (spacing about ``refine_spacing_m``): the walk's path without its loops, the straight
    segment to the path's end, and random perturbations of the two in turn (the paper's random
    perturbation, applied to whole paths): each adds a smooth bump across the start-goal
    direction, normal amplitude ``restart_amplitude_m``, centred at a random fraction of the way,
    of random width, zero at both ends."""
    walk = remove_loops(path)
    length = float(np.hypot(*np.diff(walk, axis=0).T).sum())
    m = max(4, int(np.ceil(length / cfg.refine_spacing_m)) + 1)
    bases = [resample(walk, m), resample(np.vstack([walk[:1], walk[-1:]]), m)]
    line = walk[-1] - walk[0]
    across = np.array([-line[1], line[0]]) / max(float(np.hypot(*line)), 1e-12)
    u = np.linspace(0.0, 1.0, m)
    out = bases[: cfg.restarts]
    s_line = u * float(np.hypot(*line))
    ramp = max(cfg.offset_ramp_m, 1e-6)
    rise = np.clip(s_line / ramp, 0.0, 1.0)
    fall = np.clip((s_line[-1] - s_line) / ramp, 0.0, 1.0) if cfg.offset_return else np.ones_like(s_line)
    shape = (3 * rise**2 - 2 * rise**3) * (3 * fall**2 - 2 * fall**3)  # smoothstep out and back, 0 at both ends
    for offset in cfg.lateral_offsets_m:
        cand = geometry.project_inside(bases[1] + offset * shape[:, None] * across, inp.normals, inp.offsets,
                                        cfg.boundary_margin_m)
        cand[0] = bases[1][0]
        if cfg.offset_return:
            cand[-1] = bases[1][-1]
        out.append(cand)
    for k in range(cfg.restarts - min(len(bases), cfg.restarts)):
        base = bases[k % 2]
        centre = rng.uniform(0.1, 0.9)
        width = rng.uniform(0.05, 0.3)
        amplitude = rng.normal(0.0, cfg.restart_amplitude_m)
        bump = amplitude * np.exp(-0.5 * ((u - centre) / width) ** 2) * np.sin(np.pi * u)
        cand = geometry.project_inside(base + bump[:, None] * across, inp.normals, inp.offsets, cfg.boundary_margin_m)
        cand[0], cand[-1] = base[0], base[-1]
        out.append(cand)
    return np.stack(out)


def time_indexed_field(inp: PlanInputs, cfg: TemporalConfig, grid: potential.Grid, speed: float) -> dict[str, np.ndarray]:
    """The potential as the scooter would feel it at every cell if it rode straight there from the
    start at ``speed`` (t = |q - start| / speed): for plots; the planner itself reads the field
    only along its path. Returns (ny, nx) arrays 'attractive', 'repulsive', 'total'."""
    xy = grid.points().reshape(-1, 2)
    times = np.hypot(*(xy - inp.start).T) / speed
    peds = TimedPedestrians(inp.prediction, cfg, float(times.max()))
    att = potential.attractive_potential(xy, inp.goal, cfg.attractive_gain)
    rep = potential.boundary_potential(xy, inp.normals, inp.offsets, cfg.boundary_gain,
                                       cfg.boundary_alpha_m, cfg.boundary_influence_m)
    for d, _ in (peds.nearest(xy, times), static_nearest(inp.static_obstacles, xy)):
        rep = rep + potential.obstacle_potential(d, cfg.obstacle_gain, cfg.influence_radius_m, cfg.min_distance_m)
    shape = grid.shape
    return {"attractive": att.reshape(shape), "repulsive": rep.reshape(shape), "total": (att + rep).reshape(shape)}


def walk_gradient(inp: PlanInputs, peds: TimedPedestrians, cfg: TemporalConfig, speed: float):
    """The walk's ``gradient_at(x, y, s)``: the gradient of U(q, t) (module docstring) at q = (x, y)
    for t = s / ``speed``, computed for one point in plain Python (the walk's hot path); it equals
    the sum of ``potential.attractive_gradient``, ``potential.boundary_gradient`` and the eq. (3)
    slope along the unit vector away from the closest static point and timed pedestrian."""
    goal_x, goal_y = float(inp.goal[0]), float(inp.goal[1])
    h = cfg.attractive_gain
    kb, alpha, qb = cfg.boundary_gain, cfg.boundary_alpha_m, cfg.boundary_influence_m
    eta, q_star, d_min = cfg.obstacle_gain, cfg.influence_radius_m, cfg.min_distance_m
    static = inp.static_obstacles
    edges = [(float(nx), float(ny), float(c)) for (nx, ny), c in zip(inp.normals, inp.offsets)]
    flat = 1.0 / (alpha + qb) ** 2  # the barrier's slope term that makes it vanish smoothly at Q_b

    def obstacle_slope(d: float) -> float:
        if d <= d_min or d > q_star:
            return 0.0
        return -eta * (1.0 / d - 1.0 / q_star) / (d * d)

    def gradient_at(x: float, y: float, s: float) -> tuple[float, float]:
        # eq. (1)
        dx, dy = x - goal_x, y - goal_y
        r = math.hypot(dx, dy)
        gx, gy = (h * dx / r, h * dy / r) if r > 0 else (0.0, 0.0)
        # eq. (2), edge by edge
        for nx, ny, c in edges:
            d = c - nx * x - ny * y
            if d >= qb:
                continue
            slope = -1.0 / (alpha + max(d, 0.0)) ** 2 + flat
            gx -= kb * slope * nx
            gy -= kb * slope * ny
        # eq. (3): static points, and pedestrians where they are at the arrival time (+- the window)
        if static.shape[0]:
            sd, away = static_nearest(static, np.array([[x, y]]))
            slope = obstacle_slope(float(sd[0]))
            gx += slope * float(away[0, 0])
            gy += slope * float(away[0, 1])
        d, ux, uy = peds.nearest_one(x, y, s / speed)
        slope = obstacle_slope(d)
        return gx + slope * ux, gy + slope * uy

    return gradient_at


def plan_temporal(start, goal, prediction, bounds, static_obstacles=None, config: TemporalConfig | None = None,
                  rng: np.random.Generator | None = None, *, speed: float | None = None) -> PlanResult:
    """The time-aware planner (module docstring); ``speed`` m/s times the path (default ``config.speed_mps``).

    The time-aware gradient walk gives a first path (and the escapes and indirect points); its
    loop-free version, the straight segment and ``restarts - 2`` random perturbations of the two
    are then descended together on the time-indexed path energy, and the lowest-energy one is the plan.
    """
    t0 = time.perf_counter()
    cfg = config or TemporalConfig()
    rng = rng if rng is not None else np.random.default_rng(0)
    v = float(cfg.speed_mps if speed is None else speed)
    if not (0 < v <= SPEED_LIMIT):
        raise ValueError(f"reference speed must be in (0, {SPEED_LIMIT:.3f}] m/s (20 km/h), got {v}")
    inp = check_inputs(start, goal, prediction, bounds, static_obstacles, cfg.static_obstacle_radius_m)
    # the longest ride the walk can make, but a bounded table whatever the speed
    peds = TimedPedestrians(inp.prediction, cfg, min(cfg.max_iterations * cfg.step_m / v, cfg.table_horizon_s))

    def inside_obstacle(x: float, y: float, s: float) -> bool:
        return peds.nearest_one(x, y, s / v)[0] < cfg.min_distance_m

    walk = gradient_walk(inp, walk_gradient(inp, peds, cfg, v), cfg, rng, inside_obstacle)
    path = walk.path
    if cfg.refine_iterations > 0 and path.shape[0] > 2:
        candidates = refine_paths(inp, peds, restart_paths(inp, path, cfg, rng), cfg, v)
        energy = path_energy(inp, peds, candidates, cfg, v)
        if inp.static_obstacles.shape[0]:  # the energy is finite inside a static obstacle: rule those out
            d, _ = static_nearest(inp.static_obstacles, candidates.reshape(-1, 2))
            energy[(d.reshape(candidates.shape[:2]) < cfg.static_obstacle_radius_m).any(axis=1)] = np.inf
        if np.isfinite(energy).any():
            path = candidates[int(np.argmin(energy))]
        order = np.argsort(energy)
        info_candidates = [candidates[i] for i in order if np.isfinite(energy[i])]
    else:
        info_candidates = [path]
    # the refined paths, lowest energy first: a speed planner may pick among them (ecas_mj.loop)
    return PlanResult(path=path, reached_goal=walk.reached_goal, iterations=walk.iterations,
                      escapes=walk.escapes, indirect_points=walk.indirect_points,
                      plan_time_ms=(time.perf_counter() - t0) * 1e3,
                      info={"speed_mps": v, "walk_path": walk.path, "candidates": info_candidates})
