"""Where and when at once: dynamic programming over (s, l, v) in time, in the corridor to the finish line.

The loop's other candidates split the problem (Kant & Zucker): a path first (the potential field's,
lane shifts), then a speed plan along each (``ecas_mj.planning.speed``). A timing can only be found
for the geometries on offer, and where a gap opens to one side *later* (after a walker has passed)
no fixed geometry of those may lead there at the right time. This module searches both on one
coarse lattice and returns its best ride as one more candidate path, which the speed plan then
judges like the others (so it is taken only where it is better by the same cost).

Frame: from the scooter's plan start p0, s along the start -> goal axis u, l across it (left
positive), n = u rotated by +90 deg. The state is (s, l, v) at stage k (time k dt); an input is a
constant acceleration a over the step and a heading theta relative to the axis::

    v' = max(v + a dt, 0),   d = (v + v') dt / 2,   s' = s + d cos(theta),   l' = l + d sin(theta)

so the scooter moves sideways only while it rolls (no sidestep at rest), at most tan(theta_max) of
its progress. The stage cost is the speed plan's (``SpeedPlanConfig``, the same weights): progress
still owed along the axis to the finish line, keep-clear below the soft clearance, forbidden below
the hard clearance d_hard(t) (+ the foot below walking pace), time-decayed and deepened as there,
the kerbs, crawling; plus ``w_heading`` theta^2 per second (ride straight unless it pays) on the
input. Past the finish line nothing costs (the ride is over there). The footprint points lie along the axis (the heading is not a state). V is computed
backwards over the whole lattice (bilinear in s and l: the offsets of an input are the same from
every node, so the weights are constants per (v, input)); the roll-out from (0, 0, v0) chooses the
best input at every stage (trilinear in v as well), and its points, continued straight along the
axis to the finish line, are the candidate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from ecas_mj import geometry
from ecas_mj.data import DT
from ecas_mj.planning.base import predicted_positions
from ecas_mj.types import SPEED_LIMIT
from ecas_mj.planning.speed import SpeedPlanConfig


@dataclass(frozen=True)
class SpaceTimeConfig:
    """The lattice and what the speed plan's weights do not cover (SI units, angles in degrees)."""

    dt_s: float = DT  # s, a stage (the prediction's step: pedestrians on their predicted points)
    horizon_s: float = 6.0  # s
    ds_m: float = 0.4  # m, along the axis
    dl_m: float = 0.4  # m, across it
    dv_mps: float = 0.25  # m/s; the accelerations must be multiples of dv / dt
    lateral_reach_m: float = 3.2  # m to each side of the scooter
    headings_deg: tuple[float, ...] = (-30.0, -15.0, 0.0, 15.0, 30.0)  # deg from the axis, left positive
    accelerations_mps2: tuple[float, ...] = (-2.5, -1.25, 0.0, 0.625, 1.25)  # m/s^2
    w_heading: float = 2.0  # per rad^2 per s of heading off the axis
    max_curvature: float = 0.0  # 1/m; > 0: the heading is a state (on headings_deg, which must then be evenly
    # spaced) that changes by at most one step a stage and by at most this per metre ridden (a scooter that
    # turns on a radius of 1 / this at the tightest; 0: any heading from any other, the loop's candidate)

    def __post_init__(self) -> None:
        for name in ("dt_s", "horizon_s", "ds_m", "dl_m", "dv_mps", "lateral_reach_m"):
            if not getattr(self, name) > 0:
                raise ValueError(f"SpaceTimeConfig.{name} must be positive, got {getattr(self, name)}")
        unit = self.dv_mps / self.dt_s
        for a in self.accelerations_mps2:
            if abs(a / unit - round(a / unit)) > 1e-9:
                raise ValueError(f"SpaceTimeConfig: acceleration {a} m/s^2 is not a multiple of dv/dt = {unit} m/s^2")
        if not self.headings_deg or any(abs(h) >= 90 for h in self.headings_deg):
            raise ValueError(f"SpaceTimeConfig.headings_deg must be non-empty, each within (-90, 90), got {self.headings_deg}")
        if self.max_curvature < 0:
            raise ValueError(f"SpaceTimeConfig.max_curvature must be >= 0, got {self.max_curvature}")
        if self.max_curvature > 0:
            steps = np.diff(np.asarray(self.headings_deg, dtype=np.float64))
            if steps.size == 0 or not np.allclose(steps, steps[0]) or steps[0] <= 0:
                raise ValueError("SpaceTimeConfig: with max_curvature > 0, headings_deg must be increasing and evenly "
                                 f"spaced, got {self.headings_deg}")


@dataclass(frozen=True, eq=False)
class SpaceTimePlan:
    """The roll-out (K+1,) in the corridor frame and the candidate path it gives."""

    t: np.ndarray  # s
    s: np.ndarray  # m along the axis from the plan start
    l: np.ndarray  # m across it (left positive)
    v: np.ndarray  # m/s
    path: np.ndarray  # (P, 2) m, world frame: the roll-out's points, then straight on to the finish line
    forbidden: bool  # the roll-out crosses a forbidden node
    cost: float


@njit(cache=True)
def _clearance(ps: np.ndarray, pl: np.ndarray, foot: np.ndarray, ds: float, dl: float, l_lo: float,
               reach: float, out: np.ndarray) -> None:
    """out[k, i, j] = min(out, distance from the footprint points (s_i + f, l_j) to every pedestrian
    (ps[k, n], pl[k, n])), visiting only the nodes within ``reach`` m of each (the rest stay as they are)."""
    kk, nn = ps.shape
    _, S, J = out.shape
    for k in range(kk):
        for n in range(nn):
            sp, lp = ps[k, n], pl[k, n]
            j_lo = max(int(math.floor((lp - reach - l_lo) / dl)), 0)
            j_hi = min(int(math.ceil((lp + reach - l_lo) / dl)), J - 1)
            if j_lo > j_hi:
                continue
            for f in foot:
                i_lo = max(int(math.floor((sp - f - reach) / ds)), 0)
                i_hi = min(int(math.ceil((sp - f + reach) / ds)), S - 1)
                for i in range(i_lo, i_hi + 1):
                    dsq = (i * ds + f - sp) ** 2
                    for j in range(j_lo, j_hi + 1):
                        d = math.sqrt(dsq + (l_lo + j * dl - lp) ** 2)
                        if d < out[k, i, j]:
                            out[k, i, j] = d


@njit(cache=True)
def _interp3(g: np.ndarray, fi: float, fj: float, fv: float) -> float:
    """g (V, S, J) at fractional indices (s, l, v), each clamped to the lattice."""
    V, S, J = g.shape
    fi = min(max(fi, 0.0), S - 1 - 1e-9)
    fj = min(max(fj, 0.0), J - 1 - 1e-9)
    fv = min(max(fv, 0.0), V - 1 - 1e-9)
    i, j, m = int(fi), int(fj), int(fv)
    wi, wj, wv = fi - i, fj - j, fv - m
    out = 0.0
    for a in range(2):
        for b in range(2):
            for c in range(2):
                w = (wi if a else 1.0 - wi) * (wj if b else 1.0 - wj) * (wv if c else 1.0 - wv)
                if w > 0.0:
                    out += w * g[m + c, i + a, j + b]
    return out


@njit(cache=True)
def _rollout(value: np.ndarray, j_start: float, v0: float, dt: float, ds: float, dl: float, dv: float,
             accel: np.ndarray, cos_h: np.ndarray, sin_h: np.ndarray, heading_cost: np.ndarray, w_accel: float,
             v_top: float, pushoff_v: float, pushoff_a: float):
    """The forward roll-out from (s = 0, l index ``j_start``, v0): (K+1,) s, l (m, l from the lattice's edge), v."""
    K1, V, S, J = value.shape
    ss, ll, vv = np.zeros(K1), np.zeros(K1), np.zeros(K1)
    ll[0], vv[0] = j_start * dl, v0
    for k in range(K1 - 1):
        best, bs, bl, bv = np.inf, ss[k], ll[k], vv[k]
        for a in accel:
            if vv[k] + a * dt > v_top + 1e-9 or (vv[k] < pushoff_v - 1e-9 and a > pushoff_a + 1e-9):
                continue
            v1 = max(vv[k] + a * dt, 0.0)
            d = 0.5 * (vv[k] + v1) * dt
            for h in range(cos_h.size):
                s1, l1 = ss[k] + d * cos_h[h], ll[k] + d * sin_h[h]
                if l1 < 0.0 or l1 > (J - 1) * dl:
                    continue
                q = dt * w_accel * a * a + heading_cost[h] + _interp3(value[k + 1], s1 / ds, l1 / dl, v1 / dv)
                if q < best:
                    best, bs, bl, bv = q, s1, l1, v1
        ss[k + 1], ll[k + 1], vv[k + 1] = bs, bl, bv
    return ss, ll, vv


@njit(cache=True)
def _bellman(stage: np.ndarray, nxt_h: np.ndarray, nxt_v: np.ndarray, di: np.ndarray, dj: np.ndarray,
             icost: np.ndarray, value: np.ndarray) -> None:
    """value[k, h, v] = stage[k, v] + min over the inputs u of (icost + V_{k+1} at the node u leads to),
    k = K-1 .. 0, value[K, h] = stage[K]: value (K+1, H, V, S, J), stage (K+1, V, S, J) (it does not
    depend on the heading); per (h, v) and input u (H, V, U) the next heading and speed indices, the
    node offsets (di, dj) and the input cost (inf: not allowed). H = 1 where the heading is not a state
    (then an input's heading is its own). An input moves every node by the same (di, dj), so its
    bilinear weights are constants; s beyond the lattice reads its last row, l beyond it is not allowed."""
    K1, H, V, S, J = value.shape
    U = nxt_v.shape[2]
    for h in range(H):
        value[K1 - 1, h] = stage[K1 - 1]
    best = np.empty((S, J))
    for k in range(K1 - 2, -1, -1):
        for h in range(H):
            for m in range(V):
                best[:, :] = np.inf
                for u in range(U):
                    c = icost[h, m, u]
                    if not np.isfinite(c):
                        continue
                    nv = value[k + 1, nxt_h[h, m, u], nxt_v[h, m, u]]
                    oi = int(math.floor(di[h, m, u]))
                    wi = di[h, m, u] - oi
                    oj = int(math.floor(dj[h, m, u]))
                    wj = dj[h, m, u] - oj
                    step_j = 1 if wj > 1e-12 else 0
                    j_lo = max(0, -oj)
                    j_hi = min(J - 1, J - 1 - oj - step_j)
                    w00, w01 = (1.0 - wi) * (1.0 - wj), (1.0 - wi) * wj
                    w10, w11 = wi * (1.0 - wj), wi * wj
                    for i in range(S):
                        r0 = nv[min(i + oi, S - 1)]
                        r1 = nv[min(i + oi + 1, S - 1)]
                        b = best[i]
                        for j in range(j_lo, j_hi + 1):
                            j0 = j + oj
                            j1 = j0 + step_j
                            b[j] = min(b[j], w00 * r0[j0] + w01 * r0[j1] + w10 * r1[j0] + w11 * r1[j1] + c)
                value[k, h, m] = stage[k, m] + best


@njit(cache=True)
def _rollout_heading(value: np.ndarray, h0: int, j_start: float, v0: float, dt: float, ds: float, dl: float, dv: float,
                     accel: np.ndarray, head: np.ndarray, w_heading: float, w_accel: float, kappa: float,
                     v_top: float, pushoff_v: float, pushoff_a: float):
    """:func:`_rollout` with the heading as a state (index h0 to start): s, l (from the lattice's edge), v (K+1,)."""
    K1, H, V, S, J = value.shape
    ss, ll, vv = np.zeros(K1), np.zeros(K1), np.zeros(K1)
    ll[0], vv[0] = j_start * dl, v0
    h = h0
    for k in range(K1 - 1):
        best, bs, bl, bv, bh = np.inf, ss[k], ll[k], vv[k], h
        for a in accel:
            if vv[k] + a * dt > v_top + 1e-9 or (vv[k] < pushoff_v - 1e-9 and a > pushoff_a + 1e-9):
                continue
            v1 = max(vv[k] + a * dt, 0.0)
            d = 0.5 * (vv[k] + v1) * dt
            for dh in (-1, 0, 1):
                h2 = h + dh
                if h2 < 0 or h2 >= H or abs(head[h2] - head[h]) > kappa * d + 1e-12:
                    continue
                mean = 0.5 * (head[h] + head[h2])
                s1, l1 = ss[k] + d * math.cos(mean), ll[k] + d * math.sin(mean)
                if l1 < 0.0 or l1 > (J - 1) * dl:
                    continue
                q = dt * w_accel * a * a + dt * w_heading * head[h2] ** 2 + _interp3(value[k + 1, h2], s1 / ds, l1 / dl, v1 / dv)
                if q < best:
                    best, bs, bl, bv, bh = q, s1, l1, v1, h2
        ss[k + 1], ll[k + 1], vv[k + 1] = bs, bl, bv
        h = bh
    return ss, ll, vv


def plan_spacetime(start: np.ndarray, heading_goal: tuple[np.ndarray, np.ndarray], prediction: np.ndarray,
                   v0: float, v_ref: float, bounds: np.ndarray, speed_config: SpeedPlanConfig | None = None,
                   config: SpaceTimeConfig | None = None, heading0: float = 0.0) -> SpaceTimePlan:
    """The joint plan from ``start`` (2,) m (the plan start: the rear axle) at speed ``v0`` m/s (and,
    with ``max_curvature`` > 0, heading ``heading0`` rad off the axis, to the nearest lattice heading), at
    most ``v_ref`` m/s, towards the finish line through ``goal`` across ``axis``
    (``heading_goal = (goal, axis)``, axis a unit vector), among ``prediction`` (N, T, 2) m (step j
    at (j + 1) x the speed plan's prediction_dt_s), inside the convex polygon ``bounds`` (module docstring)."""
    cfg = config or SpaceTimeConfig()
    sp = speed_config or SpeedPlanConfig()
    goal, axis = (np.asarray(a, dtype=np.float64) for a in heading_goal)
    start = np.asarray(start, dtype=np.float64)
    axis = axis / max(float(np.hypot(*axis)), 1e-12)
    across = np.array([-axis[1], axis[0]])
    if not (math.isfinite(v0) and v0 >= 0) or not v_ref > 0:
        raise ValueError(f"plan_spacetime: v0 >= 0 and v_ref > 0 m/s needed, got v0={v0}, v_ref={v_ref}")
    dt, ds, dl, dv = cfg.dt_s, cfg.ds_m, cfg.dl_m, cfg.dv_mps
    K = max(1, int(round(cfg.horizon_s / dt)))
    times = np.arange(K + 1) * dt
    v_top = min(v_ref, SPEED_LIMIT)
    V = int(math.floor(max(v_top, v0) / dv + 1e-9)) + 1
    grid_v = np.arange(V) * dv
    ahead = max(float((goal - start) @ axis), 0.0)  # m along the axis to the finish line
    reach = max(v_top, v0) * K * dt + 2 * ds
    S = int(math.ceil(min(ahead + max(v_top, v0) * dt, reach) / ds)) + 2
    half = int(round(cfg.lateral_reach_m / dl))
    J = 2 * half + 1
    l_lo = -half * dl
    grid_s, grid_l = np.arange(S) * ds, l_lo + np.arange(J) * dl

    # pedestrians in the frame, at the stage times
    prediction = np.asarray(prediction, dtype=np.float64).reshape(-1, *np.shape(prediction)[-2:]) \
        if np.size(prediction) else np.zeros((0, 1, 2))
    clear = np.full((K + 1, S, J), np.inf)
    if prediction.shape[0]:
        peds = predicted_positions(prediction, times, sp.prediction_dt_s) - start  # (N, K+1, 2)
        ps = np.ascontiguousarray((peds @ axis).T)  # (K+1, N)
        pl = np.ascontiguousarray((peds @ across).T)
        _clearance(ps, pl, np.asarray(sp.footprint_m, dtype=np.float64), ds, dl, l_lo,
                   sp.soft_clearance_m + 0.5 * max(ds, dl), clear)
    # the kerbs: the wheels' points along the axis at every node
    normals, offsets = geometry.halfplanes(geometry.convex_polygon(bounds))
    wheels = (start + (grid_s[:, None, None] + np.asarray(sp.edge_points_m)[None, None, :])[..., None] * axis
              + grid_l[None, :, None, None] * across)  # (S, J, E, 2)
    edge = geometry.edge_distances(wheels, normals, offsets).min(axis=(-1, -2))  # (S, J)

    d_hard = sp.forbidden_distance(times)  # (K+1,)
    forbid = sp.collision_cost * np.exp(-times / sp.forbidden_decay_s)
    crawl = dt * sp.w_crawl * ((grid_v > 1e-9) & (grid_v < sp.crawl_speed_mps - 1e-9))  # (V,)
    fixed = ((dt * sp.w_progress * np.maximum(ahead - grid_s, 0.0))[:, None]
             + dt * sp.w_edge * np.maximum(sp.edge_soft_m - edge, 0.0) ** 2 + sp.collision_cost * (edge < sp.edge_hard_m))
    short = dt * sp.w_clear * np.maximum(sp.soft_clearance_m - clear, 0.0) ** 2  # (K+1, S, J)
    dh = d_hard[:, None, None]
    inside = (clear < dh) * (1.0 + sp.forbidden_depth_weight * np.clip(1.0 - clear / dh, 0.0, 1.0))
    d_foot = dh + sp.foot_clearance_m
    foot = (clear < d_foot) * (1.0 + sp.forbidden_depth_weight * np.clip(1.0 - clear / d_foot, 0.0, 1.0))
    foot_down = grid_v < sp.foot_speed_mps  # (V,)
    stage = ((fixed[None] + short)[:, None] + crawl[None, :, None, None]
             + forbid[:, None, None, None] * (inside[:, None] + foot[:, None] * foot_down[None, :, None, None]))  # (K+1, V, S, J)
    stage[:, :, grid_s >= ahead - 1e-9, :] = 0.0  # past the finish line the ride is over: nothing there costs

    # the inputs: every (acceleration, heading) from every speed index
    accel = np.asarray(cfg.accelerations_mps2, dtype=np.float64)
    head = np.radians(np.asarray(cfg.headings_deg, dtype=np.float64))
    steps = np.rint(accel / (dv / dt)).astype(np.intp)
    # the push-off limit from walking pace, but never below the lattice's gentlest speed-up (it could not start)
    positive = accel[accel > 0]
    pushoff_a = max(sp.pushoff_accel_mps2, float(positive.min()) if positive.size else 0.0)
    m = np.arange(V)[:, None, None]
    m2 = np.broadcast_to(np.clip(m + steps[None, :, None], 0, V - 1), (V, accel.size, head.size))  # (V, A, H)
    d = 0.5 * (grid_v[m] + grid_v[m2]) * dt
    ok = (grid_v[m] + accel[None, :, None] * dt <= v_top + 1e-9) & ~(
        (grid_v[m] < sp.pushoff_speed_mps - 1e-9) & (accel[None, :, None] > pushoff_a + 1e-9))
    heading_cost = dt * cfg.w_heading * head ** 2
    if cfg.max_curvature > 0:  # the heading is a state: (h, v) -> (h + dh, v'), dh in -1, 0, 1
        H = head.size
        hh = np.broadcast_to(np.arange(H)[:, None, None, None], (H, 1, 1, 3))  # the heading now, against (., V, A, 3)
        h2 = hh + np.array([-1, 0, 1])[None, None, None, :]
        valid = (h2 >= 0) & (h2 < H)
        h2c = np.clip(h2, 0, H - 1)
        m2h = np.broadcast_to(np.clip(m[..., :1] + steps[None, :, None], 0, V - 1)[None], (H, V, accel.size, 3))
        dd = 0.5 * (grid_v[np.arange(V)][None, :, None, None] + grid_v[m2h]) * dt  # (H, V, A, 3)
        turn_ok = np.abs(head[h2c] - head[hh]) <= cfg.max_curvature * dd + 1e-12
        mean = 0.5 * (head[h2c] + head[hh])
        okh = valid & turn_ok & ok[..., :1][None]
        ic = np.where(okh, dt * sp.w_accel * accel[None, None, :, None] ** 2 + heading_cost[h2c], np.inf)
        shape = (H, V, accel.size * 3)
        value = np.empty((K + 1, H, V, S, J))
        _bellman(stage, np.broadcast_to(h2c, (H, V, accel.size, 3)).reshape(shape).astype(np.int64),
                 m2h.reshape(shape).astype(np.int64), (dd * np.cos(mean) / ds).reshape(shape),
                 (dd * np.sin(mean) / dl).reshape(shape), ic.reshape(shape), value)
        h0 = int(np.argmin(np.abs(head - heading0)))
        s_r, l_r, v_r = _rollout_heading(value, h0, float(half), float(v0), dt, ds, dl, dv, accel, head, cfg.w_heading,
                                         sp.w_accel, cfg.max_curvature, max(v_top, v0), sp.pushoff_speed_mps, pushoff_a)
        value0 = value[0, h0]
    else:
        icost = np.where(ok, dt * sp.w_accel * accel[None, :, None] ** 2 + heading_cost[None, None, :], np.inf)
        shape = (1, V, accel.size * head.size)  # one heading state: an input's heading is its own
        value = np.empty((K + 1, 1, V, S, J))
        _bellman(stage, np.zeros(shape, dtype=np.int64), m2.reshape(shape).astype(np.int64),
                 (d * np.cos(head) / ds).reshape(shape), (d * np.sin(head) / dl).reshape(shape), icost.reshape(shape),
                 value)
        value = value[:, 0]
        s_r, l_r, v_r = _rollout(value, float(half), float(v0), dt, ds, dl, dv, accel, np.cos(head), np.sin(head),
                                 heading_cost, sp.w_accel, max(v_top, v0), sp.pushoff_speed_mps, pushoff_a)
        value0 = value[0]
    l_r = l_r + l_lo
    i = np.clip(np.rint(s_r / ds).astype(np.intp), 0, S - 1)
    j = np.clip(np.rint((l_r - l_lo) / dl).astype(np.intp), 0, J - 1)
    k = np.arange(K + 1)
    riding = (s_r < ahead - 1e-6) & (k > 0)  # stages after the present one (it is what it is) and before the finish line
    forbidden = bool(((clear[k, i, j] < d_hard) & riding).any() or ((edge[i, j] < sp.edge_hard_m) & riding).any())
    cost = float(_interp3(value0, 0.0, float(half), v0 / dv))

    # the candidate: the roll-out's points as far as the finish line (repeats dropped), then straight on to it
    pts = [np.zeros(2)]
    for s_k, l_k in zip(s_r[1:], l_r[1:]):
        if s_k >= ahead:
            break
        if math.hypot(s_k - pts[-1][0], l_k - pts[-1][1]) > 0.05:
            pts.append(np.array([s_k, l_k]))
    last = pts[-1]
    if ahead - last[0] > 1e-6:
        pts.append(np.array([ahead, last[1]]))
    sl = np.array(pts)
    path = start + sl[:, :1] * axis + sl[:, 1:] * across
    return SpaceTimePlan(t=times, s=s_r, l=l_r, v=v_r, path=path, forbidden=forbidden, cost=cost)
