"""Pedestrians of a closed-loop run: poses for the mocap bodies and identified positions for perception.

A ``Crowd`` answers two questions at any run time t [s]: where every mocap slot stands
(``poses``), and which pedestrians are there with their true positions (``observe``, stable ids).
Two sources: the timed tracks of a ``Scenario`` (the paper's scenarios, scenario files) and a
``PedestrianReplay`` of an ETH/UCY file.
"""

from __future__ import annotations

import bisect
import math
from typing import Protocol

import numpy as np

from ecas_mj.sim.replay import PedestrianReplay, pack_intervals
from ecas_mj.types import Scenario


class Crowd(Protocol):
    n_slots: int  # mocap pedestrian bodies the world needs

    def poses(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """xy (S, 2) [m], yaw (S,) [rad], visible (S,) bool at run time t [s]."""
        ...

    def observe(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """ids (n,) int and true positions (n, 2) [m] of the pedestrians present at t."""
        ...

    def slot_ids(self, t: float) -> np.ndarray:
        """(S,) int: the pedestrian id in each mocap slot at run time t, -1 where the slot is empty."""
        ...

    def poses_and_ids(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``poses`` and ``slot_ids`` at once."""
        ...

    def react(self, t: float, x: float, y: float, yaw: float) -> None:
        """See where the scooter is (rear axle x, y [m], heading yaw [rad]); a replay ignores it."""
        ...

    def slot_colours(self) -> np.ndarray | None:
        """(S, 4) RGBA per slot where the crowd reassigns slots (so each person keeps a colour), else None."""
        ...


class ScenarioCrowd:
    """The tracks of a Scenario; each walks on at its last velocity for ``walk_on`` s after its last row.

    The paper's scenarios give about 4 s of each pedestrian; in a closed loop the scooter needs
    longer than that, so the pedestrians *move on* (constant velocity) instead of vanishing.
    """

    def __init__(self, scenario: Scenario, walk_on: float = 60.0):
        self.scenario = scenario
        self.n_slots = scenario.n_pedestrians
        tracks = []
        for track in scenario.pedestrians:
            track = np.asarray(track, dtype=float)
            if walk_on > 0 and len(track) >= 2:
                rate = (track[-1, 1:] - track[-2, 1:]) / (track[-1, 0] - track[-2, 0])
                end = np.r_[track[-1, 0] + walk_on, track[-1, 1:] + rate * walk_on]
                track = np.vstack([track, end])
            tracks.append(track)
        self._tracks = tracks
        # the tracks padded to one length for vectorised interpolation: times (S, K) padded with +inf,
        # positions (S, K, 2) padded with the last row; n (S,) rows of each track
        S, K = self.n_slots, max((len(tr) for tr in tracks), default=0)
        self._n = np.array([len(tr) for tr in tracks], dtype=int)
        self._t = np.full((S, K), np.inf)
        self._xy = np.zeros((S, K, 2))
        for i, tr in enumerate(tracks):
            self._t[i, : len(tr)] = tr[:, 0]
            self._xy[i, : len(tr)] = tr[:, 1:3]
            self._xy[i, len(tr):] = tr[-1, 1:3]
        self._first = self._t[:, 0] if K else np.zeros(S)
        self._last = self._t[np.arange(S), np.maximum(self._n - 1, 0)] if K else np.zeros(S)
        self._rows = np.arange(S)

    def _positions_at(self, times) -> np.ndarray:
        """(len(times), S, 2) [m]: every track linearly interpolated at each time, NaN outside its span."""
        times = np.asarray(times, dtype=float).reshape(-1, 1)  # (J, 1)
        S = self.n_slots
        if S == 0 or self._t.shape[1] == 0:
            return np.full((times.shape[0], S, 2), np.nan)
        # interval k..k+1 with t_k <= t < t_k+1 (the last interval at a track's end), (J, S)
        k = np.clip((self._t[None] <= times[:, :, None]).sum(axis=2) - 1, 0, np.maximum(self._n - 2, 0))
        k1 = np.minimum(k + 1, self._n - 1)
        t0, t1 = self._t[self._rows, k], self._t[self._rows, k1]
        dt = t1 - t0
        f = np.divide(times - t0, dt, out=np.zeros_like(dt), where=dt > 0)
        p0 = self._xy[self._rows, k]
        out = p0 + (self._xy[self._rows, k1] - p0) * f[..., None]
        out[~((self._first <= times) & (times <= self._last))] = np.nan
        return out

    def _positions(self, t: float) -> np.ndarray:
        return self._positions_at([t])[0]

    def poses(self, t: float):
        xy, ahead, behind = self._positions_at([t, t + 0.2, t - 0.2])
        d = np.where(np.isnan(ahead), xy - behind, ahead - xy)
        yaw = np.arctan2(d[:, 1], d[:, 0])
        visible = ~np.isnan(xy[:, 0])
        yaw = np.where(np.isfinite(yaw), yaw, 0.0)
        return np.nan_to_num(xy), yaw, visible

    def observe(self, t: float):
        xy = self._positions(t)
        ids = np.nonzero(~np.isnan(xy[:, 0]))[0]
        return ids, xy[ids]

    def slot_ids(self, t: float) -> np.ndarray:
        return np.where(np.isnan(self._positions(t)[:, 0]), -1, self._rows)

    def poses_and_ids(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``poses`` and ``slot_ids`` at once."""
        return (*self.poses(t), self.slot_ids(t))

    def react(self, t: float, x: float, y: float, yaw: float) -> None:
        """A replay does not react to the scooter (``sim.yielding.YieldingCrowd`` does)."""

    def slot_colours(self) -> None:
        """None: every slot keeps the colour the world gave it."""
        return None


class ReplayCrowd:
    """An ETH/UCY replay; run time 0 is ``lead`` s after the replay's own start (so that the
    perception can have seen the pedestrians before the run starts).

    ``walk_in`` > 0: a pedestrian whose track starts inside the window (they stepped into the
    camera's view, or the annotator started late) does not appear out of nothing: before their
    first annotation they walk in along the straight line of their first annotated velocity,
    ending exactly on it, in extra mocap slots after the replay's, for ``walk_in`` s or as long as
    it takes to come from ``walk_in_from_m`` away (beyond the perception range), whichever is
    longer; one slower than ``min_walk_in_speed`` (standing: they were there all along) stands
    on their first annotation from the start. Where the same pedestrian was seen before (a gap in
    the track, or a change of slot), they walk straight from where they were last seen instead. A
    real sensor on the scooter is not limited to the dataset camera's field of view, and a person
    who appears from nothing does so beside the scooter as likely as anywhere (biwi_hotel@627.6s:
    0.86 m from it; biwi_hotel@132.1s: a slow walker 3 m ahead of it, who had walked in for 3 s
    from a metre away). Pedestrians still vanish where their track ends.
    """

    def __init__(self, replay: PedestrianReplay, lead: float = 0.0, walk_in: float = 0.0,
                 min_walk_in_speed: float = 0.2, walk_in_from_m: float = 20.0):
        self.replay = replay
        self.lead = float(lead)
        self.walk_in = float(walk_in)
        entries = []  # (begin, end) replay time [s], end position (2,) m, velocity (2,) m/s, pedestrian id, yaw
        if walk_in > 0:
            walk, dt = replay.walk, replay.dt
            pid_of = np.where(walk >= 0, replay.walk_ped_id[np.maximum(walk, 0)], -1)  # (rows, slots)
            for s in range(replay.n_slots):
                for k in range(1, walk.shape[0]):
                    w = walk[k, s]
                    if w < 0 or walk[k - 1, s] == w:
                        continue
                    t_first = (replay.k0 + k) * dt - replay.t0
                    p_first = replay.pos[k, s].copy()
                    pid = int(replay.walk_ped_id[w])
                    seen = np.nonzero((pid_of[:k] == pid).any(axis=1))[0]
                    if seen.size:  # seen before: straight on from the last sighting
                        r = int(seen[-1])
                        t_last = (replay.k0 + r) * dt - replay.t0
                        p_last = replay.pos[r, int(np.nonzero(pid_of[r] == pid)[0][0])]
                        begin = t_last + 1e-6
                        v = (p_first - p_last) / max(t_first - t_last, 1e-9)
                    else:
                        v = replay.tan[k, s] / dt
                        speed = float(np.hypot(*v))
                        if speed < min_walk_in_speed:
                            v, begin = np.zeros(2), -math.inf
                        else:
                            begin = t_first - max(walk_in, walk_in_from_m / speed)
                    heading = math.atan2(v[1], v[0]) if np.hypot(*v) > 1e-9 else 0.0
                    if begin < t_first:
                        entries.append((begin, t_first, p_first, v, pid, heading))
        entries.sort(key=lambda e: e[0])
        slots, self.n_walk_in_slots = pack_intervals([(begin, end) for begin, end, *_ in entries])
        # the entries as arrays, for one vectorised pose query
        self._wi_begin = np.array([e[0] for e in entries], dtype=float)
        self._wi_end = np.array([e[1] for e in entries], dtype=float)
        self._wi_p = np.array([e[2] for e in entries], dtype=float).reshape(-1, 2)
        self._wi_v = np.array([e[3] for e in entries], dtype=float).reshape(-1, 2)
        self._wi_id = np.array([e[4] for e in entries], dtype=int)
        self._wi_slot = np.array(slots, dtype=int)
        self._wi_yaw = np.array([e[5] for e in entries], dtype=float)
        # who walks in is the same between two consecutive begin / end times: looked up once per such interval
        # (keyed by how many of those times are <= tr; _walking_in)
        self._wi_events = sorted(set(self._wi_begin.tolist()) | set(self._wi_end.tolist()))
        self._wi_on: dict[int, tuple] = {}
        self.n_slots = replay.n_slots + self.n_walk_in_slots

    def _walk_in_poses(self, tr: float):
        """xy (W, 2), yaw (W,), visible (W,), ids (W,) of the walk-in slots at replay time ``tr`` [s]; all but xy
        are read-only (the same between two begin / end times; the callers copy them into their own arrays)."""
        k = bisect.bisect_right(self._wi_events, tr)
        walk = self._wi_on.get(k)
        if walk is None:
            walk = self._wi_on[k] = self._walking_in(tr)
        slots, p_end, v, t_end, yaw, visible, ids = walk
        xy = np.zeros((self.n_walk_in_slots, 2))
        if slots.size:
            xy[slots] = p_end - v * (t_end - tr)[:, None]
        return xy, yaw, visible, ids

    def _walking_in(self, tr: float) -> tuple:
        """Who walks in at replay time ``tr`` [s] (and until the next begin or end time): their slots, end
        positions, velocities and end times, and the slots' yaw, visible and ids (read-only)."""
        on = np.nonzero((self._wi_begin <= tr) & (tr < self._wi_end))[0]
        n = self.n_walk_in_slots
        yaw, visible, ids = np.zeros(n), np.zeros(n, bool), np.full(n, -1)
        j = self._wi_slot[on]
        yaw[j] = self._wi_yaw[on]
        visible[j] = True
        ids[j] = self._wi_id[on]
        walk = (j, self._wi_p[on], self._wi_v[on], self._wi_end[on], yaw, visible, ids)
        for array in walk:
            array.flags.writeable = False
        return walk

    def poses(self, t: float):
        xy, yaw, visible = self.replay.poses(t + self.lead)
        if not self.n_walk_in_slots:
            return xy, yaw, visible
        wxy, wyaw, wvis, _ = self._walk_in_poses(t + self.lead)
        return np.vstack([xy, wxy]), np.concatenate([yaw, wyaw]), np.concatenate([visible, wvis])

    def slot_ids(self, t: float) -> np.ndarray:
        return self.poses_and_ids(t)[3]

    def react(self, t: float, x: float, y: float, yaw: float) -> None:
        """A replay does not react to the scooter (``sim.yielding.YieldingCrowd`` does)."""

    def slot_colours(self) -> None:
        """None: every slot keeps the colour the world gave it."""
        return None

    def poses_and_ids(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``poses`` and ``slot_ids`` at once (one pass over the slots)."""
        xy, yaw, visible = self.replay.poses(t + self.lead)
        ids = np.where(visible, self.replay.ped_ids(t + self.lead), -1)
        if not self.n_walk_in_slots:
            return xy, yaw, visible, ids
        wxy, wyaw, wvis, wids = self._walk_in_poses(t + self.lead)
        return (np.vstack([xy, wxy]), np.concatenate([yaw, wyaw]), np.concatenate([visible, wvis]),
                np.concatenate([ids, np.where(wvis, wids, -1)]))

    def observe(self, t: float):
        xy, _, visible, ids = self.poses_and_ids(t)
        keep = visible & (ids >= 0)
        return ids[keep].astype(np.int64), xy[keep]


def future_positions(crowd: Crowd, ids: np.ndarray, t: float, steps: int, dt: float) -> np.ndarray:
    """(len(ids), steps, 2) [m]: the true positions of ``ids`` at t + (k+1) dt, NaN once gone.

    The oracle predictor; a pedestrian that leaves inside the horizon is continued at its last
    velocity, as a predictor would (the planner needs full rows).
    """
    ids = np.asarray(ids)
    out = np.full((ids.size, steps, 2), np.nan)
    for k in range(steps):
        seen, xy = crowd.observe(t + (k + 1) * dt)
        index = {int(i): j for j, i in enumerate(seen)}
        for row, pid in enumerate(ids):
            j = index.get(int(pid))
            if j is not None:
                out[row, k] = xy[j]
    for row in range(ids.size):  # fill gaps, and continue a leaver at its last velocity
        valid = np.nonzero(~np.isnan(out[row, :, 0]))[0]
        if valid.size == 0 or valid.size == steps:
            continue
        last = valid[-1]
        inner = np.arange(last + 1)
        for c in range(2):
            out[row, : last + 1, c] = np.interp(inner, valid, out[row, valid, c])
        v = out[row, last] - out[row, valid[-2]] if valid.size >= 2 else np.zeros(2)
        if valid.size >= 2:
            v = v / (last - valid[-2])
        for k in range(last + 1, steps):
            out[row, k] = out[row, last] + v * (k - last)
    return out
