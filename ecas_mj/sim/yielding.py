"""Pedestrians who do not walk into the scooter: a replay in which everyone may step aside or wait.

A replayed pedestrian walks the recorded track as if the scooter were not there; a person on a
sidewalk walks round a scooter in their way, or waits for it. ``YieldingCrowd`` wraps any ``Crowd``:
each pedestrian keeps to their recorded walk, but at run time t stands where the recording had them
at their own time t - lag, shifted by an offset across their path. Every control step (``react``),
each pedestrian near the scooter looks along their own path as they would walk it from where they
are:

- ``sidestep_look_ahead_s`` ahead: if it comes within ``gap_m`` (body to body) of where the scooter is
  *now*, and nearer than they are, they head for the smallest shift across their walking direction
  (0.25 m steps, up to ``max_sidestep_m``) that keeps off it, at ``sidestep_speed_mps``; once their own
  path is clear of it, back onto it;
- ``look_ahead_s`` ahead, as far aside as they are: if it still comes within ``gap_m``, their clock slows
  to a stop (at ``clock_rate_per_s``, 0.5 s from walking), and speeds up again once the way is clear.

Their lag only grows (the time they lost waiting): the crowd's cost of a ride is the sum of lags.

What it does not model: pedestrians reacting to each other anew (someone stepping aside may walk
through a companion who did not), walls and kerbs (they step where the data's people never did), or
reacting to a scooter coming at them from behind. A scooter that rides into someone still touches
them: with this crowd a contact is the scooter's doing, whether the person was walking or waiting.

Times: lag and offset are piecewise linear in time, set at each react. ``poses`` (the mocap bodies,
the present) follows them; ``observe`` at a time after the last react (the true future, for the
oracle predictor) holds both where they are now: the recording's future, at its pace, as far aside as
they are. A pedestrian off the recording is drawn in one of ``extra_slots`` extra mocap bodies (their
replay slot may be somebody else's by then), freed when they leave; with none free, a pedestrian
walks on as recorded (counted in ``overflow``).

Where everyone stands at their own time comes from a table of the recording, every ``TABLE_DT`` s
over [``t_begin``, ``t_end``] (linear in between), filled as the run reaches it, so that a clock of
one's own costs no more than a look-up.
"""

from __future__ import annotations

import bisect
import math

from dataclasses import dataclass

import numpy as np

from ecas_mj.geometry import segment_distance
from ecas_mj.types import FOOTPRINT_EXTENT_M, FOOTPRINT_RADIUS_M, PEDESTRIAN_RADIUS

_SAMPLES_SIDE = 10  # points along the longer of the two look-aheads at which the path is checked
SIDESTEP_STEP = 0.25  # m, the shifts across their path a pedestrian considers
TABLE_DT = 0.05  # s, step of the table of the recording (linear in between: under a millimetre off the spline)
TABLE_CHUNK_S = 2.0  # s of the table filled at a time, as the run comes to it



@dataclass(frozen=True)
class YieldConfig:
    """Pedestrians that do not walk into the scooter (``YieldingCrowd``; the run's ``world.crowd = "yielding"``).

    Each pedestrian keeps to their recorded walk, but where it would take them within ``gap_m`` (body to
    body) of where the scooter is now they step aside (across their path, up to ``max_sidestep_m``) and,
    where that does not clear it, wait (their clock slows to a stop at ``clock_rate_per_s``); once past,
    or once the way is clear, they go back onto their path and on at the recording's pace."""

    look_ahead_s: float = 0.6  # s of their own path ahead that a pedestrian checks against the scooter: walking
    # at 1.25 m/s at a standing scooter they come to rest 0.72 m from it (1.0 s: 1.22 m; 0.5 s: 0.60 m)
    gap_m: float = 0.3  # m, body-to-body distance to the scooter that a pedestrian will not walk into
    clock_rate_per_s: float = 2.0  # 1/s, how fast a clock goes from walking (1) to standing (0) and back:
    # 0.5 s to a stop, about 2.6 m/s^2 from 1.3 m/s
    sidestep_look_ahead_s: float = 2.0  # s of their path ahead that a pedestrian checks to step aside in time
    max_sidestep_m: float = 1.5  # m, how far off their path a pedestrian steps to pass the scooter (0: they only wait)
    sidestep_speed_mps: float = 0.6  # m/s, how fast they move across their path doing so (and back)
    scooter_radius_m: float = FOOTPRINT_RADIUS_M  # m, the scooter and rider as a capsule of this radius ...
    scooter_extent_m: tuple[float, float] = FOOTPRINT_EXTENT_M  # m ... along the heading from the rear axle
    pedestrian_radius_m: float = PEDESTRIAN_RADIUS  # m, a pedestrian's body (the mocap capsule)
    extra_slots: int = 24  # mocap bodies kept for pedestrians whose clock has fallen behind the replay's

    def __post_init__(self) -> None:
        for name in ("look_ahead_s", "sidestep_look_ahead_s", "sidestep_speed_mps", "clock_rate_per_s",
                     "scooter_radius_m", "pedestrian_radius_m"):
            if not getattr(self, name) > 0:
                raise ValueError(f"world.yielding.{name} must be positive, got {getattr(self, name)}")
        if self.gap_m < 0 or self.extra_slots < 0 or self.max_sidestep_m < 0:
            raise ValueError(f"world.yielding: gap_m, max_sidestep_m and extra_slots must be >= 0, got {self.gap_m}, "
                             f"{self.max_sidestep_m}, {self.extra_slots}")
        if len(self.scooter_extent_m) != 2 or not self.scooter_extent_m[0] < self.scooter_extent_m[1]:
            raise ValueError(f"world.yielding.scooter_extent_m must be (rear, front) with rear < front, "
                             f"got {self.scooter_extent_m}")


class YieldingCrowd:
    """A ``Crowd`` whose pedestrians wait rather than walk into the scooter (see the module's text).

    ``t_begin`` / ``t_end`` [s of run time]: the span anyone's own clock may be asked about (the
    perception's history before the start; the run's time limit plus the longest look ahead after it).
    """

    def __init__(self, base, config: YieldConfig = YieldConfig(), t_begin: float = -4.0, t_end: float = 60.0):
        if not t_end > t_begin:
            raise ValueError(f"YieldingCrowd: t_end must be after t_begin, got [{t_begin}, {t_end}]")
        self.base = base
        self.config = config
        self.n_slots = base.n_slots + config.extra_slots
        self._t: list[float] = []  # react times with someone off the recording (behind it or aside)
        self._state: list[dict] = []  # at each: {id: (lag [s], clock rate, offset x, y [m], its rate x, y [m/s])}
        self._t_last: float | None = None
        self._extra: dict[int, int] = {}  # id -> extra slot (index from 0)
        self._colour = np.arange(self.n_slots)  # each mocap slot's colour (an extra slot: that of its pedestrian's own)
        self.waited: set[int] = set()  # every pedestrian whose clock has slowed for the scooter
        self.stepped_aside: set[int] = set()  # every pedestrian who has stepped off their path for it
        self.overflow: set[int] = set()  # pedestrians who would have reacted, with no extra slot free
        self._build_table(float(t_begin), float(t_end))

    def _build_table(self, t_begin: float, t_end: float) -> None:
        """The table's grid; its columns are filled as the run comes to them (``_fill``)."""
        self._tab_t0 = t_begin
        self._tab_g = int(round((t_end - t_begin) / TABLE_DT)) + 1  # grid points
        self._tab_done = 0  # columns filled
        self._row_of = np.full(64, -1, dtype=np.int64)  # pedestrian id -> table row
        self._tab_xy = np.zeros((0, self._tab_g, 2))
        self._tab_yaw = np.zeros((0, self._tab_g))
        self._tab_on = np.zeros((0, self._tab_g), dtype=bool)

    def _fill(self, tau_max: float) -> None:
        """Fill the table's columns up to run time ``tau_max`` (and TABLE_CHUNK_S beyond, at a time)."""
        need = min(self._tab_g, int(math.ceil((tau_max - self._tab_t0) / TABLE_DT)) + 2)
        if need <= self._tab_done:
            return
        upto = min(self._tab_g, max(need, self._tab_done + int(round(TABLE_CHUNK_S / TABLE_DT))))
        for g in range(self._tab_done, upto):
            xy, yaw, visible, ids = self._poses_and_ids(self._tab_t0 + g * TABLE_DT)
            on = visible & (ids >= 0)
            ids = ids[on].astype(np.int64)
            if ids.size and ids.max() >= self._row_of.size:
                grown = np.full(max(2 * self._row_of.size, int(ids.max()) + 1), -1, dtype=np.int64)
                grown[: self._row_of.size] = self._row_of
                self._row_of = grown
            new = np.unique(ids[self._row_of[ids] < 0])
            if new.size:  # pedestrians not seen before: rows of their own
                n0 = self._tab_on.shape[0]
                self._row_of[new] = n0 + np.arange(new.size)
                self._tab_xy = np.concatenate([self._tab_xy, np.zeros((new.size, self._tab_g, 2))])
                self._tab_yaw = np.concatenate([self._tab_yaw, np.zeros((new.size, self._tab_g))])
                self._tab_on = np.concatenate([self._tab_on, np.zeros((new.size, self._tab_g), dtype=bool)])
            rows = self._row_of[ids]
            self._tab_xy[rows, g], self._tab_yaw[rows, g], self._tab_on[rows, g] = xy[on], yaw[on], True
        self._tab_done = upto

    def _poses_and_ids(self, t: float):
        return self.base.poses_and_ids(t)

    def _own(self, pids, tau) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Where the recording has each of ``pids`` (n,) at their own times ``tau`` (n, …) [s]:
        xy (n, …, 2), yaw (n, …), present (n, …) bool."""
        tau = np.asarray(tau, dtype=float)
        if tau.size:
            self._fill(float(tau.max()))
        pids = np.asarray(pids, dtype=np.int64).reshape(-1)
        known = (pids >= 0) & (pids < self._row_of.size)
        rows = np.where(known, self._row_of[np.where(known, pids, 0)], -1)
        rows_b = rows.reshape((-1,) + (1,) * (tau.ndim - 1))
        G = self._tab_done
        if G < 2 or rows.size == 0:
            return np.zeros(tau.shape + (2,)), np.zeros(tau.shape), np.zeros(tau.shape, dtype=bool)
        u = (tau - self._tab_t0) / TABLE_DT
        i = np.clip(np.floor(u).astype(np.int64), 0, G - 2)
        f = np.clip(u - i, 0.0, 1.0)[..., None]
        ok = (rows_b >= 0) & (u >= -1e-9) & (u <= G - 1 + 1e-9)
        r = np.maximum(rows_b, 0)
        on = ok & self._tab_on[r, i] & self._tab_on[r, i + 1]
        xy = self._tab_xy[r, i] * (1.0 - f) + self._tab_xy[r, i + 1] * f
        yaw = np.where(f[..., 0] < 0.5, self._tab_yaw[r, i], self._tab_yaw[r, i + 1])
        return xy, yaw, on

    # --- clocks and offsets ---------------------------------------------------------------------
    def _entry(self, t: float) -> tuple[float, dict]:
        if not self._t or t < self._t[0] - 1e-12:
            return t, {}
        i = bisect.bisect_right(self._t, t + 1e-12) - 1
        return self._t[i], self._state[i]

    def deviations(self, t: float, hold_future: bool = True) -> dict[int, tuple[float, np.ndarray]]:
        """{id: (lag [s], offset (2,) [m])} of every pedestrian off the recording at run time t (the
        others: none). ``hold_future``: past the last react, both as they are then (the pedestrian
        walks on at the recording's pace, as far aside as they are)."""
        t_k, state = self._entry(t)
        if hold_future and self._t_last is not None and t > self._t_last:
            t = self._t_last
        h = max(t - t_k, 0.0)
        return {pid: (lag + (1.0 - rate) * h, np.array([ox + vx * h, oy + vy * h]))
                for pid, (lag, rate, ox, oy, vx, vy) in state.items()}

    def lags(self, t: float, hold_future: bool = True) -> dict[int, float]:
        """{id: lag [s]}: how far behind the recording each pedestrian off it is at run time t."""
        return {pid: lag for pid, (lag, _) in self.deviations(t, hold_future).items()}

    def delay_s(self) -> float:
        """s: the time everyone together has lost waiting for the scooter, so far."""
        return float(sum(self.lags(np.inf if self._t_last is None else self._t_last).values()))

    def _where(self, pids: list, t: float, dev: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """xy (n, 2), yaw (n,), present (n,) of ``pids`` off the recording, at run time t."""
        lag = np.array([dev[p][0] for p in pids])
        off = np.array([dev[p][1] for p in pids]).reshape(-1, 2)
        xy, yaw, on = self._own(pids, t - lag)
        return xy + off, yaw, on

    def slot_colours(self) -> np.ndarray:
        """(n_slots,) int: the colour each mocap slot is drawn in (World.set_pedestrian_colours), so that a
        pedestrian drawn in an extra slot keeps the colour of their replay slot."""
        return self._colour

    # --- the Crowd protocol ------------------------------------------------------------------------
    def observe(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        return self._observe(t, self.deviations(t))

    def _observe(self, t: float, dev: dict) -> tuple[np.ndarray, np.ndarray]:
        ids, xy = self.base.observe(t)
        if not dev:
            return ids, xy
        off = np.fromiter(dev, dtype=np.int64, count=len(dev))
        keep = ~np.isin(ids, off)
        d_xy, _, on = self._where(list(dev), t, dev)
        return (np.concatenate([ids[keep].astype(np.int64), off[on]]),
                np.vstack([xy[keep].reshape(-1, 2), d_xy[on]]))

    def slot_ids(self, t: float) -> np.ndarray:
        dev = self.deviations(t, hold_future=False)
        ids = self.base.slot_ids(t)
        out = np.concatenate([np.where(np.isin(ids, list(dev)), -1, ids), np.full(self.config.extra_slots, -1)])
        if dev:
            _, _, on = self._where(list(dev), t, dev)
            for pid, present in zip(dev, on):
                e = self._extra.get(pid)
                if e is not None and present:
                    out[self.base.n_slots + e] = pid
        return out

    def poses(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        S, E = self.base.n_slots, self.config.extra_slots
        dev = self.deviations(t, hold_future=False)
        if not dev:
            xy, yaw, visible = self.base.poses(t)
            return (np.vstack([xy, np.zeros((E, 2))]), np.concatenate([yaw, np.zeros(E)]),
                    np.concatenate([visible, np.zeros(E, dtype=bool)]))
        xy, yaw, visible, ids = self._poses_and_ids(t)
        xy, yaw = np.vstack([xy, np.zeros((E, 2))]), np.concatenate([yaw, np.zeros(E)])
        visible = np.concatenate([visible, np.zeros(E, dtype=bool)])
        pids = list(dev)
        visible[:S] &= ~np.isin(ids, pids)  # drawn where their own clock and offset have them
        d_xy, d_yaw, on = self._where(pids, t, dev)
        for j, pid in enumerate(pids):
            e = self._extra.get(pid)
            if e is not None and on[j]:
                xy[S + e], yaw[S + e], visible[S + e] = d_xy[j], d_yaw[j], True
        return xy, yaw, visible

    # --- reacting to the scooter ------------------------------------------------------------------
    def react(self, t: float, x: float, y: float, yaw: float) -> None:
        """Every control step, with the scooter's rear axle (x, y) [m] and heading yaw [rad] at run time t [s]."""
        cfg = self.config
        dt = 0.0 if self._t_last is None else max(t - self._t_last, 0.0)
        dev = self.deviations(t, hold_future=False)  # accrued at the old rates up to now
        _, state = self._entry(t)
        self._t_last = t
        ids, xy = self._observe(t, dev)
        u = np.array([np.cos(yaw), np.sin(yaw)])
        rear = np.array([x, y], dtype=float)
        a, b = rear + cfg.scooter_extent_m[0] * u, rear + cfg.scooter_extent_m[1] * u
        keep_off = cfg.pedestrian_radius_m + cfg.scooter_radius_m + cfg.gap_m  # centre to the scooter's axis
        reach = max(cfg.look_ahead_s, cfg.sidestep_look_ahead_s)
        blocked: set[int] = set()
        aside: dict[int, np.ndarray] = {}  # the offset each pedestrian near the scooter heads for
        near_ids: set[int] = set()
        if ids.size:
            lag, off = np.zeros(ids.size), np.zeros((ids.size, 2))
            if dev:
                row = {int(pid): k for k, pid in enumerate(ids)}
                for pid, (l_pid, o_pid) in dev.items():
                    k = row.get(pid)
                    if k is not None:
                        lag[k], off[k] = l_pid, o_pid
            # everyone's own path ahead (the recording from where their clock stands), as far aside as they are
            deltas = np.linspace(reach / _SAMPLES_SIDE, reach, _SAMPLES_SIDE)
            ahead, _, on = self._own(ids, (t - lag)[:, None] + deltas[None, :])  # (n, J, 2)
            ahead = ahead + off[:, None, :]
            d_ahead = np.where(on, segment_distance(ahead, a, b), np.inf)  # (n, J)
            # those whose path comes near enough the scooter that they might step aside or wait
            near = d_ahead.min(axis=1) < keep_off + cfg.max_sidestep_m
            if near.any():
                n_ids = ids[near]
                near_ids = {int(p) for p in n_ids}
                short = deltas <= cfg.look_ahead_s + 1e-9
                d_near = np.where(short[None, :], d_ahead[near], np.inf).min(axis=1)
                d_now = segment_distance(xy[near], a, b)
                blocked = {int(pid) for pid, da, dn in zip(n_ids, d_near, d_now) if da < keep_off and da < dn - 1e-3}
                if cfg.max_sidestep_m > 0:
                    aside = self._sidesteps(n_ids, xy[near], off[near], ahead[near], on[near], a, b, keep_off)
        present = set(int(i) for i in ids)
        new_state: dict[int, tuple] = {}
        for pid in near_ids | set(dev):  # (the others walk on as recorded)
            lag, offset = dev.get(pid, (0.0, np.zeros(2)))
            rate = state[pid][1] if pid in state else 1.0
            target = 0.0 if pid in blocked else 1.0
            if pid in aside:
                goal = aside[pid]
            elif pid in near_ids:  # no step clears their path, or they stand: as far aside as they are
                goal = offset
            else:  # far from the scooter: back onto their path
                goal = np.zeros(2)
            reacting = target < rate or lag > 0.0 or rate < 1.0 or np.any(goal != 0.0) or np.any(offset != 0.0)
            if pid not in present:  # gone (their track ended, or a gap): lag and offset stay, the body is freed
                self._extra.pop(pid, None)
                target, goal = 1.0, offset
            elif pid not in self._extra and reacting:
                free = sorted(set(range(cfg.extra_slots)) - set(self._extra.values()))
                if not free:  # nobody to draw them with: they walk on as recorded
                    self.overflow.add(pid)
                    if lag <= 0.0 and rate >= 1.0 and not np.any(offset != 0.0):
                        continue
                    target, goal = 1.0, offset
                else:
                    self._extra[pid] = free[0]
                    was = np.nonzero(self.base.slot_ids(t) == pid)[0]  # drawn in the colour of the slot they leave
                    self._colour[self.base.n_slots + free[0]] = int(was[0]) if was.size else self.base.n_slots + free[0]
            step = cfg.clock_rate_per_s * dt if dt > 0 else 1.0
            rate = float(np.clip(rate + np.clip(target - rate, -step, step), 0.0, 1.0))
            # the offset moves towards its goal at the sidestep speed, reaching it within the next control period
            gap = goal - offset
            dist = float(np.hypot(*gap))
            period = dt if dt > 0 else 0.05
            vel = gap / max(dist / cfg.sidestep_speed_mps, period) if dist > 1e-9 else np.zeros(2)
            if target < 1.0:
                self.waited.add(pid)
            if np.any(goal != 0.0):
                self.stepped_aside.add(pid)
            if lag > 0.0 or rate < 1.0 or dist > 1e-9 or np.any(offset != 0.0):
                new_state[pid] = (lag, rate, float(offset[0]), float(offset[1]), float(vel[0]), float(vel[1]))
        if new_state or self._state:
            self._t.append(t)
            self._state.append(new_state)

    def _sidesteps(self, ids, xy, off, ahead, on, a, b, keep_off) -> dict[int, np.ndarray]:
        """For each pedestrian near the scooter, the offset off their path they head for: the smallest
        shift across their walking direction (in steps of ``SIDESTEP_STEP``, up to ``max_sidestep_m``,
        nearest where they are now) at which their path ahead no longer comes within ``keep_off`` of the
        scooter, and nearer than they are; none (back onto it) where their path is clear unshifted. Left
        out: those who (nearly) stand, and those whom no shift clears (they stay as far aside as they
        are, and wait)."""
        cfg = self.config
        n, J = on.shape
        shifts = np.arange(-cfg.max_sidestep_m, cfg.max_sidestep_m + 1e-9, SIDESTEP_STEP)  # (C,)
        base = ahead - off[:, None, :]  # the recording ahead, unshifted (n, J, 2)
        here = xy - off  # where the recording has them now (n, 2)
        last = J - 1 - np.argmax(on[:, ::-1], axis=1)  # the last point of their path in the look-ahead
        walk = base[np.arange(n), last] - here  # (n, 2)
        length = np.hypot(walk[:, 0], walk[:, 1])
        moving = (on.sum(axis=1) >= 2) & (length >= 0.2)
        normal = np.stack([-walk[:, 1], walk[:, 0]], axis=1) / np.maximum(length, 1e-9)[:, None]  # (n, 2)
        cand = shifts[None, :, None] * normal[:, None, :]  # (n, C, 2)
        d = np.where(on[:, None, :], segment_distance(base[:, None] + cand[:, :, None], a, b), np.inf).min(axis=2)
        d0 = segment_distance(here[:, None] + cand, a, b)  # (n, C)
        now = np.sum(off * normal, axis=1)  # (n,) m, how far aside they are
        # clear: the shifted path, from here on, keeps off the scooter; or, as far aside as they are now,
        # it leads away from it
        clear = (np.minimum(d, d0) >= keep_off) | ((np.abs(shifts[None] - now[:, None]) < SIDESTEP_STEP / 2)
                                                   & (d >= d0 - 1e-3))
        zero = int(np.argmin(np.abs(shifts)))
        best = np.argmin(np.where(clear, np.abs(shifts)[None] + np.abs(shifts[None] - now[:, None]), np.inf), axis=1)
        out: dict[int, np.ndarray] = {}
        for j in np.nonzero(moving & clear.any(axis=1))[0]:
            out[int(ids[j])] = np.zeros(2) if clear[j, zero] else cand[j, best[j]]
        return out
