"""Pedestrians of a closed-loop run: poses for the mocap bodies and identified positions for perception.

A ``Crowd`` answers two questions at any run time t [s]: where every mocap slot stands
(``poses``), and which pedestrians are there with their true positions (``observe``, stable ids).
Two sources: the timed tracks of a ``Scenario`` (the paper's scenarios, scenario files) and a
``PedestrianReplay`` of an ETH/UCY file.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from ecas_mj.scenarios import Scenario
from ecas_mj.sim.replay import PedestrianReplay


class Crowd(Protocol):
    n_slots: int  # mocap pedestrian bodies the world needs

    def poses(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """xy (S, 2) [m], yaw (S,) [rad], visible (S,) bool at run time t [s]."""
        ...

    def observe(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """ids (n,) int and true positions (n, 2) [m] of the pedestrians present at t."""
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


class ReplayCrowd:
    """An ETH/UCY replay; run time 0 is ``lead`` s after the replay's own start (so that the
    perception can have seen the pedestrians before the run starts)."""

    def __init__(self, replay: PedestrianReplay, lead: float = 0.0):
        self.replay = replay
        self.lead = float(lead)
        self.n_slots = replay.n_slots

    def poses(self, t: float):
        return self.replay.poses(t + self.lead)

    def observe(self, t: float):
        xy, _, visible = self.replay.poses(t + self.lead)
        ids = self.replay.ped_ids(t + self.lead)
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
