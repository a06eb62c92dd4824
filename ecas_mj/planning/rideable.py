"""Rideable paths: a candidate path as the scooter would actually ride it (bounded curvature and curvature rate).

The potential-field planners bend their paths wherever the field is steep, and a blend onto the
scooter's heading or a lane shift can turn tighter than a scooter with a 2.4 m turning radius and a
lean that lags the handlebar can follow. Measured on one crowds_zara02 ride, 59-65% of the candidates
turned tighter than that within their first 5 m. The speed plan then judges a path the scooter will
not ride: a sharp turn into a gap between pedestrians looks clear on paper, and the tracker, unable
to follow it, cuts or overshoots the corner into the people it was meant to avoid.

Here each candidate is ridden once, geometrically, before it is judged: pure pursuit in arc length
from the scooter's pose and present curvature, with the curvature limited to ``max_curvature`` and
its change to ``max_curvature_rate`` per metre (the lean has to follow the handlebar)::

    kappa* = 2 sin(alpha) / l         alpha: bearing of the point ``lookahead_m`` ahead on the path
    kappa_{i+1} = clip(kappa*, kappa_i -+ rate ds, -+ min(max_curvature, a_lat / v_i^2))
    yaw_{i+1} = yaw_i + kappa_{i+1} ds,   p_{i+1} = p_i + ds (cos, sin)(yaw_i + kappa_{i+1} ds / 2)

with v_i the speed left at that arc length after braking from the present speed (a plan that
starts fast starts wide), until the ride has passed the candidate's end. The result is a path the scooter can follow; the
speed plan (``ecas_mj.planning.speed``) judges it, and the tracker gets it as its reference. All
candidates are ridden by one compiled loop (numba), each in turn.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from ecas_mj.planning.reference import resample_even


@dataclass(frozen=True)
class RideableConfig:
    """Limits and the follower of ``rideable_paths`` (SI units)."""

    max_curvature: float = 0.38  # 1/m: a 2.6 m radius, inside the scooter's tightest (2.4 m, full lock)
    max_curvature_rate: float = 0.5  # 1/m per m: straight to the tightest turn in 0.76 m (0.25 s at 3 m/s,
    # near the lag of the lean behind the handlebar, BENCHMARKS "Vehicle dynamics")
    lookahead_m: float = 2.5  # m, the pursuit's look-ahead along the candidate: about a turning radius, so
    # that a sharp corner is cut rather than overshot (1.5 m: kerbs touched in 6% of the closed-loop rides
    # instead of 2%, BENCHMARKS "Closed loop")
    step_m: float = 0.1  # m, arc length per integration step
    search_m: float = 2.0  # m, how far along the candidate the nearest point is searched per step
    lateral_accel_mps2: float = 1.5  # m/s^2: at speed v the curvature is held under this / v^2 as well
    # (the reference's turn limit), with v the speed left after braking at ``braking_mps2`` from the
    # scooter's present speed over the arc length so far: a plan that starts at 4.5 m/s starts wide
    braking_mps2: float = 2.0  # m/s^2

    def __post_init__(self) -> None:
        for name in ("max_curvature", "max_curvature_rate", "lookahead_m", "step_m", "search_m",
                     "lateral_accel_mps2", "braking_mps2"):
            if not getattr(self, name) > 0:
                raise ValueError(f"RideableConfig.{name} must be positive, got {getattr(self, name)}")


def rideable_paths(paths: list[np.ndarray], position: np.ndarray, heading: float, curvature: float = 0.0,
                   config: RideableConfig | None = None, speed: float = 0.0) -> list[np.ndarray]:
    """Each candidate (P_i, 2) m as ridden from ``position`` (2,) m at ``heading`` rad with present
    ``curvature`` 1/m and ``speed`` m/s (module docstring): a list of (Q_i, 2) m paths, every one
    starting at ``position``. Candidates with fewer than two distinct points come back as they are."""
    cfg = config or RideableConfig()
    position = np.asarray(position, dtype=np.float64).reshape(2)
    if not (math.isfinite(heading) and math.isfinite(curvature)) or not np.isfinite(position).all():
        raise ValueError(f"rideable_paths: finite position, heading and curvature needed, got {position}, {heading}, {curvature}")
    ds = cfg.step_m
    out: list[np.ndarray | None] = [None] * len(paths)
    rows, ends = [], []
    for n, path in enumerate(paths):
        path = np.asarray(path, dtype=np.float64)
        if path.ndim != 2 or path.shape[1] != 2 or not np.isfinite(path).all():
            raise ValueError(f"rideable_paths: candidate {n} must be a finite (P, 2) array, got shape {path.shape}")
        if path.shape[0] < 2 or float(np.hypot(*np.diff(path, axis=0).T).sum()) < 2 * ds:
            out[n] = path
            continue
        rows.append((n, resample_even(path, ds)))
    if not rows:
        return out
    pad = int(math.ceil((cfg.lookahead_m + cfg.search_m) / ds)) + 2
    width = max(len(xy) for _, xy in rows) + pad
    P = np.empty((len(rows), width, 2))
    for r, (_, xy) in enumerate(rows):  # straight on past the end, so the look-ahead always has a point
        tail = xy[-1] - xy[-2]
        tail = tail / max(float(np.hypot(*tail)), 1e-12)
        extra = width - len(xy)
        P[r, :len(xy)] = xy
        P[r, len(xy):] = xy[-1] + ds * np.arange(1, extra + 1)[:, None] * tail
        ends.append(len(xy) - 1)
    ends = np.array(ends, dtype=np.int64)
    steps = int(2.0 * ends.max()) + pad
    kappa0 = float(np.clip(curvature, -cfg.max_curvature, cfg.max_curvature))
    trace = np.empty((len(rows), steps + 1, 2))
    count = np.empty(len(rows), dtype=np.int64)
    _ride(P, ends, float(position[0]), float(position[1]), float(heading), kappa0, max(float(speed), 0.0) ** 2,
          ds, int(math.ceil(cfg.search_m / ds)) + 1, int(round(cfg.lookahead_m / ds)), steps, cfg.max_curvature,
          cfg.max_curvature_rate * ds, cfg.lateral_accel_mps2, 2.0 * cfg.braking_mps2, trace, count)
    for r, (n, _) in enumerate(rows):
        out[n] = trace[r, :count[r]].copy()
    return out


@njit(cache=True)
def _ride(P: np.ndarray, ends: np.ndarray, x0: float, y0: float, yaw0: float, kappa0: float, v2: float, ds: float,
          window: int, ahead: int, steps: int, max_curvature: float, rate_ds: float, lateral_accel: float,
          braking2: float, trace: np.ndarray, count: np.ndarray) -> None:
    """Each candidate's ride (module docstring), one after another: trace[r, :count[r]] the points of
    candidate r (P[r], its end point ends[r]) from (x0, y0), until its nearest point reaches its end or
    ``steps`` steps have passed. The arithmetic of the numpy version over all candidates at once it replaced
    (git eefb9c6), element by element."""
    C, width, _ = P.shape
    for r in range(C):
        x, y, yaw, kappa = x0, y0, yaw0, kappa0
        idx = 0
        trace[r, 0, 0], trace[r, 0, 1] = x, y
        n = 1
        for n_step in range(steps):
            v2_here = max(v2 - braking2 * n_step * ds, 1e-9)
            k_max = min(max_curvature, lateral_accel / v2_here)
            best, arg = np.inf, 0
            for q in range(window):
                c = min(idx + q, width - 1)
                dx, dy = P[r, c, 0] - x, P[r, c, 1] - y
                d2 = dx * dx + dy * dy
                if d2 < best:
                    best, arg = d2, c
            idx = arg
            if idx >= ends[r]:
                break
            t = min(idx + ahead, width - 1)
            dx, dy = P[r, t, 0] - x, P[r, t, 1] - y
            dist = max(math.hypot(dx, dy), ds)
            alpha = math.atan2(dy, dx) - yaw
            want = 2.0 * math.sin(alpha) / dist
            kappa = min(max(min(max(want, kappa - rate_ds), kappa + rate_ds), -k_max), k_max)
            mid = yaw + 0.5 * kappa * ds
            x = x + ds * math.cos(mid)
            y = y + ds * math.sin(mid)
            yaw = yaw + kappa * ds
            trace[r, n, 0], trace[r, n, 1] = x, y
            n += 1
        count[r] = n


def path_curvature(path: np.ndarray) -> np.ndarray:
    """(P,) 1/m: the discrete curvature at each point of a polyline (0 at the ends), from the turn
    between neighbouring segments over their mean length."""
    path = np.asarray(path, dtype=np.float64)
    k = np.zeros(len(path))
    if len(path) < 3:
        return k
    a, b = np.diff(path[:-1], axis=0), np.diff(path[1:], axis=0)
    turn = np.arctan2(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0], (a * b).sum(axis=1))
    length = 0.5 * (np.hypot(*a.T) + np.hypot(*b.T))
    k[1:-1] = turn / np.maximum(length, 1e-12)
    return k
