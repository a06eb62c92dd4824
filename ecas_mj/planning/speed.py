"""Speed planning along a fixed path among predicted pedestrians: dynamic programming on (s, v) over time.

The potential field decides *where* the scooter rides; this module decides *when* it is where,
which is what a pedestrian who will not yield leaves to the scooter: slow down and let them pass,
wait, or go through before they arrive (the path-velocity decomposition of Kant & Zucker, 1986).

Along the path (arc length s from the scooter, 0 .. L), time runs in steps of ``dt`` up to the
horizon T = K dt. The state is (s, v); the input a constant acceleration a over a step, from a
small set of multiples of dv/dt, so that speeds stay on their grid::

    v' = max(v + a dt, 0),   s' = s + (v + v') dt / 2                      (exact for a constant a)

The cost of a trajectory is the sum over its stages k = 0..K of::

    c_k = dt [ w_progress (L - s_k)                                   remaining distance (rides on)
             + w_accel a_k^2                                          comfort
             + w_clear max(0, d_soft - d(s_k, t_k))^2                keep clear
             + w_crawl [0 < v_k < crawl_speed] ]                      ride or stop, do not creep
        + C(t_k) D(d, d_hard + foot_clearance)  if d(s_k, t_k) < d_hard(t_k) + foot_clearance
                                                    and v_k < foot_speed   (a foot down)
        + C(t_k) D(d, d_hard)  if d(s_k, t_k) < d_hard(t_k)    (a forbidden state)
        + collision_cost   if v_k > v_cap(s_k)                        (too fast: curve, end, limit)
        + dt w_edge max(0, e_soft - e(s_k))^2 + collision_cost [e(s_k) < e_hard]   (the kerbs)

with d(s, t) the smallest centre distance between the scooter's footprint points (the path points
``footprint_m`` ahead of the rear axle at s) and any pedestrian where the prediction puts them at t
(linear between predicted steps, constant velocity past the last), d_hard(t) = hard_clearance_m +
clearance_growth_mps t (the prediction is less certain further ahead), and v_cap the caller's
speed cap along the path (the reference speed, the lateral-acceleration limit in curves, a stop),
C(t) = collision_cost exp(-t / forbidden_decay_s) (a conflict soon is worse than one far ahead,
which the prediction is less sure of and a later re-plan can still avoid), D(d, h) = 1 + w_depth
(1 - d / h) how deep inside (``forbidden_depth_weight``; 1 with it 0), and e(s) the distance
from the wheels (``edge_points_m``) to the drivable area's edges, a property of the path alone: a
candidate path that runs the scooter into a kerb costs for it, whatever the speed. The value
function on the grid,

    V_K(s, v) = c_K,     V_k(s, v) = min_a [ c_k(s, v, a) + V_{k+1}(s', v') ]    (Bellman)

is computed backwards (compiled) over the nodes the roll-out can reach and those they read (V_{k+1}
linear in s between grid nodes); the plan is the forward roll-out from the scooter's measured
(s = 0, v0) choosing the best a at every step (V interpolated in s and v). Re-planned every perception
step, only its start is ridden.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from ecas_mj import geometry
from ecas_mj.data import DT
from ecas_mj.planning.base import predicted_positions
from ecas_mj.types import SPEED_LIMIT


@dataclass(frozen=True)
class SpeedPlanConfig:
    """The speed planner's grid, limits and weights (SI units)."""

    dt_s: float = 0.25  # s, time step of the plan
    horizon_s: float = 6.0  # s, how far ahead it plans (past the 4.8 s prediction: constant velocity)
    ds_m: float = 0.2  # m, arc-length grid
    dv_mps: float = 0.125  # m/s, speed grid; the accelerations below must be multiples of dv / dt
    accelerations_mps2: tuple[float, ...] = (-3.0, -2.0, -1.0, -0.5, 0.0, 0.5, 1.0)  # m/s^2, the inputs
    pushoff_speed_mps: float = 0.75  # m/s, below this (a foot on the ground, pushing off) the scooter
    pushoff_accel_mps2: float = 0.5  # m/s^2 ... speeds up at most this much (measured: 0.16 m/s after 0.5 s
    # from rest, 0.5 m/s after 1 s, then about 0.9 m/s^2)
    hard_clearance_m: float = 0.95  # m, centre distance footprint point - pedestrian that is forbidden
    clearance_growth_mps: float = 0.05  # m/s, the forbidden distance grows by this per second ahead ...
    soft_clearance_m: float = 1.8  # m, below this centre distance the clearance term costs
    footprint_m: tuple[float, ...] = (0.2, 0.67)  # m, points along the path ahead of the rear axle: with
    # hard_clearance_m round each, they cover the scooter from 0.6 m behind the rear axle to 0.5 m
    # past the front wheel, and 0.76 m to each side between them
    w_progress: float = 1.0  # 1/s per m of path still ahead
    w_accel: float = 0.3  # per (m/s^2)^2 per s
    w_clear: float = 20.0  # per m^2 per s of clearance short of soft_clearance_m
    w_crawl: float = 3.0  # per s spent rolling slower than crawl_speed_mps (but not at rest): below
    # walking pace the rider has a foot down or ready and the scooter barely steers; ride or stop
    crawl_speed_mps: float = 1.5  # m/s
    foot_speed_mps: float = 1.0  # m/s, below this the rider has a foot on the ground ...
    foot_clearance_m: float = 0.3  # m ... which widens the scooter: the forbidden distance is this much larger
    collision_cost: float = 1e4  # per forbidden stage ...
    forbidden_decay_s: float = 2.0  # ... times exp(-t / this) at t s ahead: a conflict soon is certain,
    # one far ahead may not come (the prediction spreads) and the next re-plan can still act on it. Where
    # no plan keeps clear, this prefers putting the conflict off (slowing, waiting back) to riding into
    # one now (closed loop: 85-87% -> 87-94% success over the MPC rows; inf = every stage alike)
    forbidden_depth_weight: float = 3.0  # a forbidden stage costs (1 + this x (d_hard - d) / d_hard) times
    # C(t): where no plan keeps clear, the one that keeps further off wins (0: how deep does not count;
    # 197 closed-loop rides: 0 -> 3 took SR-LSTM 173 -> 173, oracle 170 -> 174 successes, falls 20/19 -> 20/14)
    standing_is_safe: bool = False  # at rest the pedestrians' clearance does not forbid (nor cost): they do
    # not walk into a scooter standing still (true of RunConfig.yielding's pedestrians, not of a pure replay,
    # whose pedestrians walk through it). Where no ride keeps clear, the plan then stops instead of riding
    # into the least bad conflict. With those pedestrians (and 0.7 m, no foot margin, stops held): no contact
    # in 154 rides (4 rides in 200 on the tuning set), 5-10% of them out of time in dense flows (measured
    # 2026-12-17 with the time-aware planner; git history of BENCHMARKS.md)
    prediction_dt_s: float = DT  # s between predicted steps, step j at (j + 1) dt (the data step)
    # the drivable area's edges (kerbs): the wheels' points, rear axle to front tyre, must keep clear
    edge_points_m: tuple[float, ...] = (0.0, 0.98)  # m along the path ahead of the rear axle
    edge_hard_m: float = 0.6  # m, closer than this to an edge is forbidden (a foot put down, the tracking error:
    # at 0.45 / 0.9 m the closed loop touched a kerb in 4% of the rides, two of them ending in a fall)
    edge_soft_m: float = 1.2  # m, closer than this costs w_edge per m^2 per s
    w_edge: float = 20.0  # cost per m^2 per s of coming closer than edge_soft_m to the area's edge

    def __post_init__(self) -> None:
        for name in ("dt_s", "horizon_s", "ds_m", "dv_mps", "prediction_dt_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"SpeedPlanConfig.{name} must be positive, got {getattr(self, name)}")
        unit = self.dv_mps / self.dt_s
        for a in self.accelerations_mps2:
            if abs(a / unit - round(a / unit)) > 1e-9:
                raise ValueError(f"SpeedPlanConfig: acceleration {a} m/s^2 is not a multiple of dv/dt = {unit} m/s^2")
        if not (0 <= self.hard_clearance_m < self.soft_clearance_m):
            raise ValueError("SpeedPlanConfig: 0 <= hard_clearance_m < soft_clearance_m required")

    def forbidden_distance(self, times: np.ndarray) -> np.ndarray:
        """m, d_hard(t) at ``times`` s ahead: hard_clearance_m + clearance_growth_mps t."""
        return self.hard_clearance_m + self.clearance_growth_mps * times


@dataclass(frozen=True, eq=False)
class SpeedPlan:
    """The roll-out: stage times, arc lengths and speeds (K+1,), the inputs (K,), and its cost."""

    t: np.ndarray  # s
    s: np.ndarray  # m, along the path from the scooter
    v: np.ndarray  # m/s
    a: np.ndarray  # m/s^2, over each step
    min_clearance_m: float  # smallest d(s_k, t_k) along the roll-out (inf without pedestrians)
    forbidden: bool  # the roll-out crosses a forbidden state (no plan avoids them all)
    cost: float


def path_points(xy: np.ndarray, s: np.ndarray, s_query: np.ndarray) -> np.ndarray:
    """(…, 2) m: the path (M, 2) with arc lengths s (M,) at ``s_query``, straight on past its ends."""
    sq = np.asarray(s_query, dtype=np.float64)
    x = np.interp(sq, s, xy[:, 0])
    y = np.interp(sq, s, xy[:, 1])
    for end, a, b in ((sq < s[0], 0, 1), (sq > s[-1], -1, -2)):
        if end.any() and len(s) >= 2:
            d = xy[a] - xy[b]
            d = d / max(float(np.hypot(*d)), 1e-12)
            x = np.where(end, xy[a, 0] + np.abs(sq - s[a]) * d[0], x)
            y = np.where(end, xy[a, 1] + np.abs(sq - s[a]) * d[1], y)
    return np.stack([x, y], axis=-1)



def clearance_table(xy: np.ndarray, s: np.ndarray, grid_s: np.ndarray, times: np.ndarray,
                    prediction: np.ndarray, cfg: SpeedPlanConfig) -> np.ndarray:
    """(K+1, S) m: d(s, t), the closest centre distance footprint - pedestrian at each grid (t, s)."""
    if prediction.shape[0] == 0:
        return np.full((times.size, grid_s.size), np.inf)
    foot = path_points(xy, s, grid_s[:, None] + np.asarray(cfg.footprint_m)[None, :]).reshape(-1, 2)  # (S F, 2)
    peds = _pedestrians_at(prediction, times, cfg.prediction_dt_s)  # (N, K+1, 2)
    # only pedestrians that come within the soft clearance of the path's reach matter
    lo, hi = foot.min(axis=0) - cfg.soft_clearance_m, foot.max(axis=0) + cfg.soft_clearance_m
    near = ((peds >= lo) & (peds <= hi)).all(axis=2).any(axis=1)
    if not near.any():
        return np.full((times.size, grid_s.size), np.inf)
    out = np.empty((times.size, grid_s.size))
    _nearest(np.ascontiguousarray(peds[near]), foot.reshape(grid_s.size, -1, 2), out)
    return out


@njit(cache=True)
def _nearest(peds: np.ndarray, foot: np.ndarray, out: np.ndarray) -> None:
    """out[k, i] = the smallest distance between pedestrian n at stage k (peds (n, K+1, 2)) and
    footprint point f of grid node i (foot (S, F, 2))."""
    n, k1, _ = peds.shape
    S, F, _ = foot.shape
    for k in range(k1):
        for i in range(S):
            best = np.inf
            for f in range(F):
                fx, fy = foot[i, f, 0], foot[i, f, 1]
                for j in range(n):
                    dx = peds[j, k, 0] - fx
                    dy = peds[j, k, 1] - fy
                    d2 = dx * dx + dy * dy
                    if d2 < best:
                        best = d2
            out[k, i] = math.sqrt(best)


def edge_clearance(xy: np.ndarray, s: np.ndarray, grid_s: np.ndarray, bounds: np.ndarray | None,
                   cfg: SpeedPlanConfig, until_s: float = math.inf) -> np.ndarray:
    """(S,) m: the smallest distance from the wheels' points at each grid s to an edge of the convex
    drivable polygon ``bounds`` (negative outside), counting only points up to arc length ``until_s``
    (the ride ends there: a run-out past the finish line may leave the area); inf without bounds."""
    if bounds is None:
        return np.full(grid_s.size, np.inf)
    bounds = np.asarray(bounds, dtype=np.float64)
    normals, offsets = _halfplanes(bounds.tobytes(), bounds.shape)
    q = grid_s[:, None] + np.asarray(cfg.edge_points_m)[None, :]  # (S, E) m
    pts = path_points(xy, s, q)  # (S, E, 2)
    d = geometry.edge_distances(pts, normals, offsets).min(axis=-1)  # (S, E)
    return np.where(q <= until_s, d, np.inf).min(axis=1)


@functools.lru_cache(maxsize=8)
def _halfplanes(data: bytes, shape: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
    """geometry.halfplanes of the convex polygon stored in ``data`` (float64, ``shape``): a run has one
    drivable area, checked and turned into half-planes once rather than for every candidate (read-only)."""
    out = geometry.halfplanes(geometry.convex_polygon(np.frombuffer(data, dtype=np.float64).reshape(shape)))
    for a in out:
        a.setflags(write=False)
    return out


def _pedestrians_at(prediction: np.ndarray, times: np.ndarray, dt: float) -> np.ndarray:
    """predicted_positions(prediction, times, dt), the last answer kept: the candidates of one re-plan
    share their prediction and stage times (read-only)."""
    key = (prediction.shape, prediction.tobytes(), times.tobytes(), dt)
    if _PEDS_CACHE and _PEDS_CACHE[0] == key:
        return _PEDS_CACHE[1]
    peds = predicted_positions(prediction, times, dt)
    peds.setflags(write=False)
    _PEDS_CACHE[:] = [key, peds]
    return peds


_PEDS_CACHE: list = []


def plan_speed(xy: np.ndarray, s: np.ndarray, cap: np.ndarray, prediction: np.ndarray,
               v0: float, v_ref: float, config: SpeedPlanConfig | None = None,
               bounds: np.ndarray | None = None, edge_until_s: float = math.inf) -> SpeedPlan:
    """The speed plan along the path ``xy`` (M, 2) m with arc lengths ``s`` (M,) from the scooter
    (s[0] = 0) under the speed cap ``cap`` (M,) m/s (curves, a stop at the end: the caller's), among
    ``prediction`` (N, T, 2) m, from speed ``v0`` m/s, riding at most ``v_ref`` m/s, inside the convex
    polygon ``bounds`` (K, 2) m if given, up to arc length ``edge_until_s`` (module docstring)."""
    cfg = config or SpeedPlanConfig()
    xy = np.asarray(xy, dtype=np.float64)
    s = np.asarray(s, dtype=np.float64)
    prediction = np.asarray(prediction, dtype=np.float64).reshape(-1, *np.shape(prediction)[-2:]) \
        if np.size(prediction) else np.zeros((0, 1, 2))
    if xy.ndim != 2 or xy.shape[1] != 2 or s.shape != (xy.shape[0],) or np.shape(cap) != s.shape:
        raise ValueError(f"plan_speed: xy (M, 2), s (M,) and cap (M,) needed, got {xy.shape}, {s.shape}, "
                         f"{np.shape(cap)}")
    if not (math.isfinite(v0) and v0 >= 0) or not (v_ref > 0):
        raise ValueError(f"plan_speed: v0 >= 0 and v_ref > 0 m/s needed, got v0={v0}, v_ref={v_ref}")
    length = float(s[-1])
    K = max(1, int(round(cfg.horizon_s / cfg.dt_s)))
    dt = cfg.dt_s
    times = np.arange(K + 1) * dt
    v_top = min(v_ref, SPEED_LIMIT)
    nv = int(math.floor(max(v_top, v0) / cfg.dv_mps + 1e-9)) + 1
    grid_v = np.arange(nv) * cfg.dv_mps  # (V,)
    s_max = length + max(v_top, v0) * dt  # a little past the end, so reaching it is not a wall
    # no farther than the horizon's reach: nodes beyond it are never visited (the roll-out does not change;
    # its cost, by interpolation at the reach's edge, by less than 1e-5 relative on 60 random plans)
    s_max = min(s_max, max(v_top, v0) * K * dt + 2 * cfg.ds_m)
    grid_s = np.arange(0.0, s_max + cfg.ds_m, cfg.ds_m)  # (S,)
    S, V = grid_s.size, grid_v.size

    clear = clearance_table(xy, s, grid_s, times, prediction, cfg)  # (K+1, S)
    d_hard = cfg.forbidden_distance(times)  # (K+1,)
    v_cap = np.minimum(v_top, np.interp(grid_s, s, np.asarray(cap, dtype=np.float64)))
    v_cap = np.maximum(v_cap, cfg.dv_mps)  # never forbid crawling

    remaining = np.maximum(length - grid_s, 0.0)  # (S,)
    edge = edge_clearance(xy, s, grid_s, bounds, cfg, edge_until_s)  # (S,)
    edge_cost = (dt * cfg.w_edge * np.maximum(cfg.edge_soft_m - edge, 0.0) ** 2)[:, None] \
        + cfg.collision_cost * (edge < cfg.edge_hard_m)[:, None]  # (S, 1)

    # the stage cost's parts that do not change with the stage: progress, kerbs, crawling, speed caps
    crawl = dt * cfg.w_crawl * ((grid_v > 1e-9) & (grid_v < cfg.crawl_speed_mps - 1e-9))
    static_cost = ((dt * cfg.w_progress * remaining)[:, None] + edge_cost + crawl[None, :]
                   + cfg.collision_cost * (grid_v[None, :] > v_cap[:, None] + 1e-9))  # (S, V)
    foot_down = grid_v[None, :] < cfg.foot_speed_mps  # (1, V)

    forbid = cfg.collision_cost * np.exp(-times / cfg.forbidden_decay_s)  # (K+1,)

    # the clearance's part of the stage cost, per (k, s): soft (K+1, S), the forbidden depth (K+1, S), and the
    # same with a foot down (below walking pace a foot is down, a leg's length to the side: the forbidden
    # distance grows); the stage cost of (k, s, v) is put together node by node in _bellman, as
    # static + soft + forbid (inside + foot [v < foot speed])  (with standing_is_safe: static + [v > 0] (...))
    dh = d_hard[:, None]
    d_foot = dh + cfg.foot_clearance_m
    short = np.maximum(cfg.soft_clearance_m - clear, 0.0)  # (K+1, S)
    soft = dt * cfg.w_clear * short ** 2
    inside = (clear < dh) * (1.0 + cfg.forbidden_depth_weight * np.clip(1.0 - clear / dh, 0.0, 1.0))
    foot = (clear < d_foot) * (1.0 + cfg.forbidden_depth_weight * np.clip(1.0 - clear / d_foot, 0.0, 1.0))

    flat0, w, input_cost = _transitions(cfg, S, V)
    accel = np.array(cfg.accelerations_mps2, dtype=np.float64)
    steps = [int(round(a / (cfg.dv_mps / dt))) for a in cfg.accelerations_mps2]
    value = np.empty((K + 1, S * V))
    j0 = int(min(max(float(v0) / cfg.dv_mps, 0.0), V - 1 - 1e-9))
    _bellman(np.ascontiguousarray(static_cost), np.ascontiguousarray(soft), np.ascontiguousarray(inside),
             np.ascontiguousarray(foot), forbid, foot_down[0], grid_v > 1e-9, cfg.standing_is_safe,
             flat0, w, input_cost, V, j0, min(steps), max(steps), dt, cfg.ds_m, cfg.dv_mps, value)
    value = value.reshape(K + 1, S, V)

    ss_arr, vs_arr, a_arr = _rollout(value, float(v0), accel, dt, cfg.ds_m, cfg.dv_mps, cfg.w_accel, float(grid_v[-1]),
                                     cfg.pushoff_speed_mps, cfg.pushoff_accel_mps2)
    ts = np.arange(K + 1) * dt
    at = np.clip(np.rint(ss_arr / cfg.ds_m).astype(np.intp), 0, S - 1)  # the roll-out's grid nodes
    d_roll = clear[np.arange(at.size), at]
    e_roll = edge[at]
    too_fast = vs_arr > np.interp(ss_arr, grid_s, v_cap) + cfg.dv_mps
    if cfg.standing_is_safe:  # at rest nobody binds
        d_roll = np.where(vs_arr <= 1e-9, np.inf, d_roll)
    forbidden = bool(np.any(d_roll < d_hard) or np.any(e_roll < cfg.edge_hard_m) or np.any(too_fast))
    total = float(_interp2(value[0], 0.0, float(v0) / cfg.dv_mps))
    return SpeedPlan(t=ts, s=ss_arr, v=vs_arr, a=a_arr,
                     min_clearance_m=float(d_roll.min()) if np.isfinite(d_roll).any() else math.inf,
                     forbidden=forbidden, cost=total)


@functools.lru_cache(maxsize=64)
def _transitions(cfg: SpeedPlanConfig, S: int, V: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where every (s, v, a) of an S x V grid lands, laid out (S V, A): the flat index of V_{k+1} at
    or below it in s, the weight of the node above; and the input's cost (V, A) (the same at every s,
    stage and for every path of the same grid size, so built once: read-only)."""
    dt = cfg.dt_s
    grid_s = np.arange(S) * cfg.ds_m
    grid_v = np.arange(V) * cfg.dv_mps
    unit = cfg.dv_mps / dt
    steps = [int(round(a / unit)) for a in cfg.accelerations_mps2]
    accel = np.array(cfg.accelerations_mps2, dtype=np.float64)
    vi = np.arange(V)
    # next speed index and travelled distance for every (v, a)
    nxt_v = np.stack([np.clip(vi + st, 0, V - 1) for st in steps], axis=1)  # (V, A)
    over = ~_allowed(grid_v[:, None], accel[None, :], dt, grid_v[-1], cfg)  # (V, A)
    travel = 0.5 * (grid_v[:, None] + grid_v[nxt_v]) * dt  # (V, A) m
    f = np.minimum((grid_s[:, None, None] + travel[None]) / cfg.ds_m, S - 1 - 1e-9)  # (S, V, A) fractional s index
    i0 = f.astype(np.intp)
    w = f - i0
    flat0 = np.ascontiguousarray((i0 * V + nxt_v[None]).reshape(S * V, accel.size).astype(np.int32))
    w = np.ascontiguousarray(w.reshape(S * V, accel.size))
    input_cost = np.ascontiguousarray(dt * cfg.w_accel * accel[None, :] ** 2 + cfg.collision_cost * over)  # (V, A)
    for a in (flat0, w, input_cost):
        a.setflags(write=False)
    return flat0, w, input_cost


@njit(cache=True)
def _bellman(static: np.ndarray, soft: np.ndarray, inside: np.ndarray, foot: np.ndarray, forbid: np.ndarray,
             foot_down: np.ndarray, moving: np.ndarray, standing_is_safe: bool, flat0: np.ndarray, w: np.ndarray,
             input_cost: np.ndarray, V: int, j0: int, step_min: int, step_max: int, dt: float, ds: float, dv: float,
             value: np.ndarray) -> None:
    """V_K = c_K; V_k = c_k + min over the inputs a of (V_{k+1} linear in s between the nodes flat0[:, a] and
    flat0[:, a] + V of V_{k+1} flattened (S V), weight w[:, a], + input_cost[v, a]), k = K-1 .. 0, with the stage cost
    c_k(s, v) put together from static (S, V) and the clearance's parts soft, inside, foot (K+1, S) as the
    numpy expression it replaced did (``static + soft + forbid (inside + foot [v below foot speed])``).

    Only where the roll-out from (0, v0) (speed node j0) can read, and what that depends on: at stage k the
    s nodes up to shi[k] and the speed nodes jlo[k] .. jhi[k], a box that grows by the largest input's step
    (and one node of margin) and the farthest a step travels, per stage. Every node computed reads only
    nodes computed at the next stage, so its value is the one the whole grid gives, bit for bit; the other
    nodes of ``value`` are left as they are."""
    K1, S = soft.shape
    A = flat0.shape[1]
    shi = np.empty(K1, np.int64)
    jlo = np.empty(K1, np.int64)
    jhi = np.empty(K1, np.int64)
    shi[0], jlo[0], jhi[0] = min(S - 1, 2), max(0, j0 - 1), min(V - 1, j0 + 2)
    for k in range(K1 - 1):
        jlo[k + 1] = max(0, jlo[k] + step_min - 1)
        jhi[k + 1] = min(V - 1, jhi[k] + step_max + 1)
        travel = 0.5 * (jhi[k] + jhi[k + 1] + 1) * dv * dt  # m, the farthest a step from the box goes
        shi[k + 1] = min(S - 1, shi[k] + int(travel / ds) + 2)
    for k in range(K1 - 1, -1, -1):
        out = value[k]
        nxt = value[min(k + 1, K1 - 1)]
        fk = forbid[k]
        for i in range(shi[k] + 1):
            sk, ik, fo = soft[k, i], inside[k, i], foot[k, i]
            for j in range(jlo[k], jhi[k] + 1):
                e = i * V + j
                hard = fk * (ik + (fo if foot_down[j] else 0.0))
                if standing_is_safe:
                    c = static[i, j] + ((sk + hard) if moving[j] else 0.0)
                else:
                    c = static[i, j] + sk + hard
                if k == K1 - 1:
                    out[e] = c
                    continue
                best = np.inf
                for a in range(A):
                    f = flat0[e, a]
                    lo = nxt[f]
                    q = lo + w[e, a] * (nxt[f + V] - lo) + input_cost[j, a]
                    if q < best:
                        best = q
                out[e] = c + best


@njit(cache=True)
def _interp2(g: np.ndarray, fs: float, fv: float) -> float:
    """g (S, V) bilinear at fractional indices, each clamped to the grid."""
    S, V = g.shape
    fs = min(max(fs, 0.0), S - 1 - 1e-9)
    fv = min(max(fv, 0.0), V - 1 - 1e-9)
    i, j = int(fs), int(fv)
    ws, wv = fs - i, fv - j
    return (1 - ws) * ((1 - wv) * g[i, j] + wv * g[i, j + 1]) + ws * ((1 - wv) * g[i + 1, j] + wv * g[i + 1, j + 1])


@njit(cache=True)
def _rollout(value: np.ndarray, v0: float, accel: np.ndarray, dt: float, ds: float, dv: float, w_accel: float,
             v_top: float, pushoff_v: float, pushoff_a: float):
    """The forward roll-out from (s = 0, v0) choosing at every stage the allowed input of least
    input cost + V_{k+1} (bilinear): s, v (K+1,) and a (K,)."""
    K = value.shape[0] - 1
    ss, vs, aa = np.zeros(K + 1), np.zeros(K + 1), np.zeros(K)
    vs[0] = v0
    for k in range(K):
        found = False
        best, ba, bs, bv = 0.0, 0.0, 0.0, 0.0
        for a in accel:
            if not (vs[k] + a * dt <= v_top + 1e-9) or (vs[k] < pushoff_v - 1e-9 and a > pushoff_a + 1e-9):
                continue
            v1 = max(vs[k] + a * dt, 0.0)
            s1 = ss[k] + 0.5 * (vs[k] + v1) * dt
            q = dt * w_accel * a * a + _interp2(value[k + 1], s1 / ds, v1 / dv)
            if not found or q < best:
                found = True
                best, ba, bs, bv = q, a, s1, v1
        aa[k], ss[k + 1], vs[k + 1] = ba, bs, bv
    return ss, vs, aa


def _allowed(v, a, dt: float, v_top: float, cfg: SpeedPlanConfig):
    """May input ``a`` [m/s^2] be applied at speed ``v`` [m/s] (numbers or broadcasting arrays)?
    Not past the speed grid's top, nor harder than the push-off from walking pace."""
    return (v + a * dt <= v_top + 1e-9) & ~((v < cfg.pushoff_speed_mps - 1e-9) & (a > cfg.pushoff_accel_mps2 + 1e-9))


def speed_profile(s: np.ndarray, cap: np.ndarray, v0: float, v_end: float, accel: float, decel: float) -> np.ndarray:
    """(M,) m/s: the fastest profile under ``cap`` (M,) reachable from ``v0`` with ``accel`` and
    coming down to ``v_end`` with ``decel`` (forward then backward pass, v^2 = v_prev^2 + 2 a ds)."""
    v = np.minimum(cap, np.inf)
    _profile_passes(np.asarray(s, dtype=np.float64), v, float(v0), float(v_end), float(accel), float(decel), 2.0)
    return v


@njit(cache=True)
def _profile_passes(s: np.ndarray, v: np.ndarray, v0: float, v_end: float, accel: float, decel: float,
                    two: float) -> None:
    """speed_profile's two passes over ``v`` in place, with the arithmetic of the Python loops they replaced:
    min(a, b) as Python's (a unless b < a), and the square as ``pow(x, two)`` with ``two`` = 2.0 passed in
    at run time, so that it is libm's pow, as numpy's scalar ``x ** 2`` is, rather than the x * x it would
    be compiled to (the two differ in the last bit for about 1 in 1000 numbers)."""
    n = v.size
    if v0 < v[0]:
        v[0] = v0
    for i in range(1, n):
        q = math.sqrt(v[i - 1] ** two + 2.0 * accel * (s[i] - s[i - 1]))
        if q < v[i]:
            v[i] = q
    if v_end < v[n - 1]:
        v[n - 1] = v_end
    for i in range(n - 2, -1, -1):
        q = math.sqrt(v[i + 1] ** two + 2.0 * decel * (s[i + 1] - s[i]))
        if q < v[i]:
            v[i] = q


def time_stamps(s: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(M,) s: arrival times along arc lengths ``s`` at speeds ``v`` (constant acceleration between points)."""
    mean = 0.5 * (v[1:] + v[:-1])
    return np.concatenate([[0.0], np.cumsum(np.diff(s) / np.maximum(mean, 1e-9))])


WAIT_STEP_M = 0.002  # m, a wait in a reference: a point where the plan comes to rest, and one this far on for its end


def rest_positions(plan: SpeedPlan) -> np.ndarray:
    """Arc lengths [m] where the roll-out comes to rest and waits (each run of stages at speed 0
    after the start, or from the start if it starts at rest), in order."""
    still = plan.v <= 1e-9
    first = still & np.concatenate([[True], ~still[:-1]])
    return plan.s[first]


def wait_points(plan: SpeedPlan, s: np.ndarray) -> np.ndarray:
    """The arc lengths ``s`` (M,) [m] with each of the plan's waits added as two points: where it
    comes to rest, and ``WAIT_STEP_M`` beyond, for when it moves on. A reference sampled only at
    even spacing cannot hold a stop shorter than one spacing: the wait is spread over the segment it
    falls in, whose speed is interpolated between points where the plan moves, so a tracker rolls
    through it (closed loop: waits ridden at 0.4 m/s for seconds)."""
    rest = rest_positions(plan)
    extra = np.concatenate([rest, rest + WAIT_STEP_M])
    extra = extra[(extra > s[0]) & (extra < s[-1])]
    if not extra.size:
        return s
    out = np.unique(np.concatenate([s, extra]))
    return out[np.concatenate([[True], np.diff(out) > 1e-6])]


def profile_on_path(plan: SpeedPlan, s: np.ndarray, cap: np.ndarray, accel: float, decel: float) -> tuple[np.ndarray, np.ndarray]:
    """Speeds and time stamps (M,) at the path's arc lengths ``s`` from a SpeedPlan.

    Within the roll-out a point gets the time the plan first reaches it and the speed it has
    there (a wait shows as a jump in time between two points, with speed 0 before it); past the
    roll-out's end the speed follows the usual forward/backward profile under ``cap`` (M,) from
    the plan's last speed, the times continuing from its last stage.
    """
    # the roll-out sampled finely (constant acceleration within a step), all steps at once (K, sub)
    sub = 10
    tau = np.linspace(0.0, 1.0, sub, endpoint=False)
    dt = float(plan.t[1] - plan.t[0]) if plan.t.size > 1 else 1.0
    K = plan.a.size
    h = tau * dt
    a_k, v_k0, s_k0 = plan.a[:K, None], plan.v[:K, None], plan.s[:K, None]
    v_k = np.maximum(v_k0 + a_k * h, 0.0)
    t_stop = np.full((K, 1), np.inf)
    np.divide(v_k0, -a_k, out=t_stop, where=a_k < 0)
    hs = np.minimum(h, t_stop)
    s_k = s_k0 + v_k0 * hs + (0.5 * a_k) * hs ** 2
    t_f = [(plan.t[:K, None] + h).ravel(), plan.t[-1:]]
    s_f = [s_k.ravel(), plan.s[-1:]]
    v_f = [v_k.ravel(), plan.v[-1:]]
    t_f, s_f, v_f = np.concatenate(t_f), np.maximum.accumulate(np.concatenate(s_f)), np.concatenate(v_f)
    t_out = np.empty(s.size)
    v_out = np.empty(s.size)
    inside = s <= s_f[-1] + 1e-9
    if inside.any():
        # the first sample at or past each point, and the one before it: the last sample short of
        # the point, i.e. the end of any wait there, so the interpolated time is when it moves on
        i = np.clip(np.searchsorted(s_f, s[inside], side="left"), 1, s_f.size - 1)
        span = np.maximum(s_f[i] - s_f[i - 1], 1e-12)
        w = np.clip((s[inside] - s_f[i - 1]) / span, 0.0, 1.0)
        t_out[inside] = t_f[i - 1] + w * (t_f[i] - t_f[i - 1])
        v_out[inside] = v_f[i - 1] + w * (v_f[i] - v_f[i - 1])
        t_out[inside & (s <= 0.0)] = 0.0
    if (~inside).any():
        rest = np.nonzero(~inside)[0]
        i0 = rest[0]
        seg_s = np.concatenate([[s_f[-1]], s[rest]])
        v_tail = speed_profile(seg_s, np.concatenate([[cap[i0]], cap[rest]]), float(plan.v[-1]), math.inf, accel, decel)
        t_tail = time_stamps(seg_s, np.maximum(v_tail, 1e-3))
        t_out[rest] = plan.t[-1] + t_tail[1:]
        v_out[rest] = v_tail[1:]
    t_out = np.maximum.accumulate(t_out)
    t_out = t_out + 1e-6 * np.arange(t_out.size)  # strictly increasing for the trackers
    return np.minimum(v_out, cap), t_out
