"""Where the ego is along a reference path: windowed projection, and sampling the path by arc length.

Shared by every tracker and by the tracking metrics, so that all of them measure the same error.
A reference here is anything with the fields of ``ecas_mj.types.Reference``:
``xy`` (M, 2) world-frame points [m], ``yaw`` (M,) [rad], ``speed`` (M,) [m/s], ``s`` (M,) arc
length [m]. Beyond its ends the path continues straight along its end tangents, so that a horizon
reaching past the goal still sees a sensible target.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Projection:
    """The closest point of the path to a query point."""

    s: float  # m, arc length of the foot point (may lie before 0 or past the end)
    x: float  # m, foot point, world frame
    y: float  # m
    yaw: float  # rad, path heading at the foot point
    lateral: float  # m, signed distance of the query point from the path, positive = left of it
    speed: float  # m/s, reference speed at the foot point
    index: int  # segment index (into xy[index] -> xy[index + 1])


def check_reference(ref) -> None:
    """Raise a ValueError naming the field when ``ref`` cannot be tracked."""
    xy, s = np.asarray(ref.xy), np.asarray(ref.s)
    m = len(xy)
    if xy.ndim != 2 or xy.shape[1] != 2 or m < 2:
        raise ValueError(f"reference.xy must have shape (M >= 2, 2), got {xy.shape}")
    for name in ("yaw", "speed", "s"):
        arr = np.asarray(getattr(ref, name))
        if arr.shape != (m,):
            raise ValueError(f"reference.{name} must have shape ({m},), got {arr.shape}")
        if not np.isfinite(arr).all():
            raise ValueError(f"reference.{name} holds a non-finite value")
    if not np.isfinite(xy).all():
        raise ValueError("reference.xy holds a non-finite value")
    if np.any(np.diff(s) <= 0):
        raise ValueError(f"reference.s must increase strictly (first bad index {int(np.argmax(np.diff(s) <= 0)) + 1})")


def unwrapped_yaw(ref) -> np.ndarray:
    """The reference heading (M,) [rad] without 2*pi jumps, cached on the reference object."""
    cache = _YAW_CACHE.get(id(ref))
    if cache is not None and cache[0] is ref:
        return cache[1]
    yaw = np.unwrap(np.asarray(ref.yaw, dtype=float))
    if len(_YAW_CACHE) > 64:
        _YAW_CACHE.clear()
    _YAW_CACHE[id(ref)] = (ref, yaw)
    return yaw


_YAW_CACHE: dict[int, tuple[object, np.ndarray]] = {}


def project(ref, point: np.ndarray, s_hint: float | None = None, back: float = 2.0, ahead: float = 6.0) -> Projection:
    """Project ``point`` (2,) [m] onto the path.

    With ``s_hint`` [m] only the part of the path from ``s_hint - back`` to ``s_hint + ahead`` is
    searched, which keeps the progress from jumping to another branch where a path crosses itself
    (figure 8); without it the whole path is searched.
    """
    xy = np.asarray(ref.xy, dtype=float)
    s = np.asarray(ref.s, dtype=float)
    p = np.asarray(point, dtype=float)
    if s_hint is None:
        lo, hi = 0, len(xy) - 1
    else:
        lo = max(int(np.searchsorted(s, s_hint - back)) - 1, 0)
        hi = min(int(np.searchsorted(s, s_hint + ahead)) + 1, len(xy) - 1)
        hi = max(hi, lo + 1)
    a, b = xy[lo:hi], xy[lo + 1:hi + 1]
    seg = b - a
    seg_len2 = np.einsum("ij,ij->i", seg, seg)
    t = np.einsum("ij,ij->i", p - a, seg) / np.maximum(seg_len2, 1e-12)
    # the first and last segments extend beyond the path's ends (straight continuation)
    t_lo = np.zeros_like(t)
    t_hi = np.ones_like(t)
    if lo == 0:
        t_lo[0] = -np.inf
    if hi == len(xy) - 1:
        t_hi[-1] = np.inf
    t = np.clip(t, t_lo, t_hi)
    foot = a + t[:, None] * seg
    d2 = np.einsum("ij,ij->i", p - foot, p - foot)
    k = int(np.argmin(d2))
    i = lo + k
    seg_len = math.sqrt(seg_len2[k])
    s_foot = s[i] + t[k] * (s[i + 1] - s[i])
    yaw = unwrapped_yaw(ref)
    tk = min(max(t[k], 0.0), 1.0)
    yaw_foot = yaw[i] + tk * (yaw[i + 1] - yaw[i])
    tangent = seg[k] / max(seg_len, 1e-12)
    rel = p - foot[k]
    lateral = float(tangent[0] * rel[1] - tangent[1] * rel[0])
    speed = np.asarray(ref.speed, dtype=float)
    v = speed[i] + tk * (speed[i + 1] - speed[i])
    return Projection(float(s_foot), float(foot[k, 0]), float(foot[k, 1]), float(yaw_foot), lateral, float(v), i)


def sample(ref, s_query: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Path at arc lengths ``s_query`` (K,) [m] -> x, y, yaw (unwrapped), speed, each (K,).

    Past the ends the path continues straight along the end tangent at the end speed.
    """
    sq = np.asarray(s_query, dtype=float)
    xy = np.asarray(ref.xy, dtype=float)
    s = np.asarray(ref.s, dtype=float)
    yaw = unwrapped_yaw(ref)
    speed = np.asarray(ref.speed, dtype=float)
    x = np.interp(sq, s, xy[:, 0])
    y = np.interp(sq, s, xy[:, 1])
    th = np.interp(sq, s, yaw)
    v = np.interp(sq, s, speed)
    before, after = sq < s[0], sq > s[-1]
    if before.any():
        d = xy[1] - xy[0]
        d = d / np.linalg.norm(d)
        x[before] = xy[0, 0] + (sq[before] - s[0]) * d[0]
        y[before] = xy[0, 1] + (sq[before] - s[0]) * d[1]
    if after.any():
        d = xy[-1] - xy[-2]
        d = d / np.linalg.norm(d)
        x[after] = xy[-1, 0] + (sq[after] - s[-1]) * d[0]
        y[after] = xy[-1, 1] + (sq[after] - s[-1]) * d[1]
    return x, y, th, v


def horizon_arc_lengths(ref, s0: float, dts: np.ndarray, min_speed: float = 0.0,
                        t_now: float | None = None) -> np.ndarray:
    """Arc lengths (K+1,) [m] of the reference at the stage boundaries of steps ``dts`` (K,) [s]
    (the first half of :func:`horizon`)."""
    return horizon(ref, s0, dts, min_speed, t_now)[0]


def horizon(ref, s0: float, dts: np.ndarray, min_speed: float = 0.0,
            t_now: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Arc lengths (K+1,) [m] of the reference at the stage boundaries of steps ``dts`` (K,) [s],
    and the speeds (K+1,) [m/s] the reference asks for there.

    Where the vehicle should be at each stage if it rode the reference's timing from s0 [m]: by
    the time stamps ``t`` when they are finite and increasing (so a profile that starts from rest
    still moves off: v = 0 at s0 would otherwise hold the window in place), else by integrating
    the speed profile (at least ``min_speed`` m/s). Past the end the window continues at the end
    speed (held, if that is 0). A reference with a finite ``start_time`` is a timed plan: given the
    run time ``t_now`` [s], the window starts where the plan is at ``t_now - start_time`` if that is
    ahead of where the vehicle is (a vehicle that lags catches up; one that arrives early at a
    wait waits), else from where the vehicle is: a vehicle that rolls past a stop point (its braking
    lags the plan) has its position's time stamp as the wait's end, and the window rides on. The
    speeds are the reference's at those arc lengths.
    """
    dts = np.asarray(dts, dtype=float)
    tau = np.concatenate([[0.0], np.cumsum(dts)])
    speed = np.asarray(ref.speed, dtype=float)
    s = np.asarray(ref.s, dtype=float)
    t_ref = np.asarray(ref.t, dtype=float)
    if np.isfinite(t_ref).all() and np.all(np.diff(t_ref) > 0):
        t0 = float(np.interp(s0, s, t_ref))
        start_time = float(ref.start_time)
        if t_now is not None and math.isfinite(start_time):
            t0 = max(t0, t_now - start_time)
        tk = t0 + tau
        out = np.interp(tk, t_ref, s)
        past = tk > t_ref[-1]
        out[past] = s[-1] + max(float(speed[-1]), min_speed) * (tk[past] - t_ref[-1])
        if s0 < s[0]:
            out += s0 - s[0]  # before the start: ride the start's timing from where we are
        s_k = np.maximum(out, s0)
        return s_k, np.interp(s_k, s, speed)
    out = np.empty(len(dts) + 1)
    out[0] = s0
    for k, dt in enumerate(dts):
        # trapezoid on the speed profile, one fixed-point pass
        v0 = max(float(np.interp(out[k], s, speed)), min_speed)
        v1 = max(float(np.interp(out[k] + v0 * dt, s, speed)), min_speed)
        out[k + 1] = out[k] + 0.5 * (v0 + v1) * dt
    return out, np.interp(out, s, speed)


def along_prediction(ref, s0: float, xy: np.ndarray, v_end: float, dt_end: float) -> tuple[np.ndarray, np.ndarray]:
    """Arc lengths (K+1,) [m] of the path's points closest to predicted positions ``xy`` (K+1, 2) [m],
    and the speeds (K+1,) [m/s] the reference asks for there: the reference by place, not by clock.

    ``xy[0]`` is replaced by the vehicle's own progress ``s0``; each later point is projected near
    the one before (the progress never runs back). The last point is not projected but continued
    ``v_end * dt_end`` m beyond the one before it (a prediction shifted by one control period has
    no position of its own for its last stage).
    """
    xy = np.asarray(xy, dtype=float)
    s_last = float(np.asarray(ref.s)[-1])
    out = np.empty(len(xy))
    out[0] = s0
    for k in range(1, len(xy) - 1):  # (a hint past the end searches the last segment, which runs on straight)
        out[k] = max(project(ref, xy[k], s_hint=min(out[k - 1], s_last), back=0.5).s, out[k - 1])
    out[-1] = out[-2] + max(v_end, 0.0) * dt_end
    return out, np.interp(out, np.asarray(ref.s, dtype=float), np.asarray(ref.speed, dtype=float))


def reference_speed_ahead(ref, s0: float, preview: float) -> float:
    """The reference speed [m/s] where the reference's timing puts the vehicle ``preview`` s after s0 [m]."""
    return float(horizon(ref, s0, np.array([preview]))[1][-1])
