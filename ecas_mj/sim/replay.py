"""ETH/UCY tracks -> pedestrian poses (position, facing, presence) at any time of a run.

A pedestrian's track is cut where an annotation is missing; each contiguous piece is one walk.
Walks are packed greedily into as few mocap slots as are ever present at once, so a world with
``n_slots`` pedestrians replays the whole window.

Between annotations the position is a cubic Hermite spline with Catmull-Rom tangents
(central differences, one-sided at a walk's ends): it passes through every annotation exactly and
has a continuous velocity. The facing is the direction of motion at each annotation (held through
pauses, where the pedestrian moves less than ``still_distance``), interpolated along the shorter arc.
A pedestrian is present from its first to its last annotation and absent outside (parked below the
floor by ``World.set_pedestrians``); a pedestrian annotated only once is never shown.

Time: ``t`` is seconds of the run, 0 at ``t0``; ``t0`` is seconds of real time after the file's
first frame, at ``dt`` seconds per annotation step (``scene_dt(scene, real_time=True)``: 0.4 s,
0.667 s for ``biwi_eth``).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np

from ecas_mj.data import SceneTracks, canonical_scene, read_scene_file, scene_dt, scene_file


@dataclass(frozen=True)
class ReplayConfig:
    """How tracks become poses."""

    still_distance: float = 0.05  # m per annotation step below which the facing is held
    margin_steps: int = 1  # annotation steps of the window kept beyond [t0, t0 + duration] for the spline


def pack_intervals(intervals) -> tuple[list[int], int]:
    """Greedy packing of (begin, end) intervals, sorted by begin, into as few slots as are ever
    in use at once (optimal for intervals): each interval's slot and the number of slots. A slot
    is free again for an interval that begins after its last one ended."""
    slot_end: list = []
    slots = []
    for begin, end in intervals:
        for s, last in enumerate(slot_end):
            if last < begin:
                slot_end[s] = end
                slots.append(s)
                break
        else:
            slot_end.append(end)
            slots.append(len(slot_end) - 1)
    return slots, len(slot_end)


def _wrap(angle: np.ndarray) -> np.ndarray:
    return (angle + np.pi) % (2 * np.pi) - np.pi


class PedestrianReplay:
    """Poses of the pedestrians of one scene file over a time window, packed into slots.

    Dense arrays on the file's annotation grid (k = 0..K-1 within the window, S slots):
    ``pos[k, s]`` (m), ``tan[k, s]`` (m per step, Hermite tangent), ``yaw[k, s]`` (rad),
    ``walk[k, s]`` (walk index, -1 where the slot is empty), ``link[k, s]`` (True where the slot's
    walk goes on from step k to k+1).
    """

    def __init__(self, tracks: SceneTracks, dt: float, t0: float = 0.0, duration: float | None = None,
                 config: ReplayConfig = ReplayConfig()):
        if dt <= 0:
            raise ValueError(f"{tracks.path}: annotation step dt must be positive, got {dt}")
        if t0 < 0:
            raise ValueError(f"{tracks.path}: t0 must be >= 0 s, got {t0}")
        self.tracks = tracks
        self.dt = float(dt)  # s per annotation step (real time)
        self.t0 = float(t0)  # s after the file's first frame
        self.config = config
        n_steps = tracks.n_steps
        total = (n_steps - 1) * self.dt
        if t0 > total:
            raise ValueError(f"{tracks.path}: t0 = {t0:.1f} s is past the file's end ({total:.1f} s)")
        self.duration = float(total - t0 if duration is None else duration)  # s
        k_lo = max(0, int(math.floor(t0 / self.dt)) - config.margin_steps)
        k_hi = min(n_steps - 1, int(math.ceil((t0 + self.duration) / self.dt)) + config.margin_steps)
        self.k0 = k_lo  # first annotation step of the window in the file
        present = tracks.present[k_lo : k_hi + 1]  # (K, P)
        positions = tracks.positions[k_lo : k_hi + 1]  # (K, P, 2)
        K = present.shape[0]

        # --- walks: contiguous runs of annotations of one pedestrian ---------------------------
        walks = []  # (ped column, first k, last k) within the window, at least two annotations
        for p in range(present.shape[1]):
            col = present[:, p]
            if not col.any():
                continue
            edges = np.diff(np.concatenate([[0], col.astype(np.int8), [0]]))
            for a, b in zip(np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0] - 1):
                if b > a:
                    walks.append((p, int(a), int(b)))
        walks.sort(key=lambda w: (w[1], w[2], w[0]))
        # --- greedy interval packing into slots -------------------------------------------------
        walk_slot, S = pack_intervals([(a, b) for _, a, b in walks])
        self.n_slots = S
        self.walk_ped_id = np.array([int(tracks.ped_ids[p]) for p, _, _ in walks], dtype=int)  # (W,)
        self.pos = np.zeros((K, S, 2))
        self.tan = np.zeros((K, S, 2))
        self.yaw = np.zeros((K, S))
        self.walk = np.full((K, S), -1, dtype=int)
        self.link = np.zeros((K, S), dtype=bool)
        for w, ((p, a, b), s) in enumerate(zip(walks, walk_slot)):
            pts = positions[a : b + 1, p]  # (n, 2)
            tangent = np.gradient(pts, axis=0)  # central differences, one-sided at the ends
            step = np.linalg.norm(tangent, axis=1)
            moving = step >= config.still_distance
            heading = np.arctan2(tangent[:, 1], tangent[:, 0])
            if moving.any():
                idx = np.where(moving, np.arange(len(pts)), -1)
                idx = np.maximum.accumulate(idx)  # carry the last moving heading forward
                first = int(np.argmax(moving))
                idx[idx < 0] = first  # and the first one backward
                heading = heading[idx]
            else:
                heading = np.zeros(len(pts))
            self.pos[a : b + 1, s] = pts
            self.tan[a : b + 1, s] = tangent
            self.yaw[a : b + 1, s] = heading
            self.walk[a : b + 1, s] = w
            self.link[a:b, s] = True
        # per annotation interval k -> k+1, the polynomial in the fraction f of every slot, for poses():
        # coef[k] (4, S, 3) with [..., :2] the Hermite spline's xy and [..., 2] the linear yaw
        p0, p1 = self.pos[:-1], self.pos[1:]
        m0, m1 = self.tan[:-1], self.tan[1:]
        coef = np.zeros((max(K - 1, 0), 4, S, 3))
        coef[:, 0, :, :2] = p0
        coef[:, 1, :, :2] = m0
        coef[:, 2, :, :2] = -3 * p0 - 2 * m0 + 3 * p1 - m1
        coef[:, 3, :, :2] = 2 * p0 + m0 - 2 * p1 + m1
        coef[:, 0, :, 2] = self.yaw[:-1]
        coef[:, 1, :, 2] = _wrap(self.yaw[1:] - self.yaw[:-1])
        coef *= self.link[:-1][:, None, :, None]  # where no walk goes on to k+1 the slot is empty: 0
        self._coef = coef.reshape(max(K - 1, 0), 4, S * 3)

    # --- queries -----------------------------------------------------------------------------------
    def _grid(self, t: float) -> tuple[int, float]:
        """Annotation step k within the window and fraction in [0, 1) at run time t [s]."""
        u = (self.t0 + t) / self.dt - self.k0
        k = int(math.floor(u + 1e-9))
        return k, max(u - k, 0.0)

    def poses(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """At run time t [s]: xy (S, 2) [m], yaw (S,) [rad], visible (S,) bool."""
        S = self.n_slots
        K = self.pos.shape[0]
        k, f = self._grid(t)
        xy = np.zeros((S, 2))
        yaw = np.zeros(S)
        if k < 0 or k >= K:
            return xy, yaw, np.zeros(S, dtype=bool)
        if f < 1e-9 or k == K - 1:
            visible = self.walk[k] >= 0
            return self.pos[k].copy(), self.yaw[k].copy(), visible
        visible = self.link[k].copy()
        # cubic Hermite xy and linear yaw of every slot in one product with the interval's coefficients
        out = np.dot((1.0, f, f * f, f * f * f), self._coef[k]).reshape(S, 3)
        return out[:, :2], _wrap(out[:, 2]), visible

    def ped_ids(self, t: float) -> np.ndarray:
        """(S,) the file's pedestrian id in each slot at run time t, -1 where the slot is empty."""
        k, f = self._grid(t)
        if k < 0 or k >= self.pos.shape[0]:
            return np.full(self.n_slots, -1)
        walk = np.where(self.link[k] | (f < 1e-9), self.walk[k], -1)
        return np.where(walk >= 0, self.walk_ped_id[np.maximum(walk, 0)], -1)

    def annotations(self, t: float, steps: range) -> np.ndarray:
        """Annotated positions (S, len(steps), 2) [m] of each slot's current walk.

        ``steps`` are annotation offsets from the last annotation at or before t (``range(-7, 1)``:
        the 8 observed steps; ``range(1, 13)``: the 12 future ones, for an oracle). NaN where the
        walk is not annotated (before it starts, after it ends, or a slot with no one in it).
        """
        S, K = self.n_slots, self.pos.shape[0]
        k, f = self._grid(t)
        offsets = np.asarray(list(steps), dtype=int)
        out = np.full((S, offsets.size, 2), np.nan)
        if k < 0 or k >= K:
            return out
        current = np.where(self.link[k] | (f < 1e-9), self.walk[k], -1)  # (S,)
        rows = k + offsets
        ok_rows = (rows >= 0) & (rows < K)
        rr = np.clip(rows, 0, K - 1)
        same = (self.walk[rr] == current[None, :]) & (current[None, :] >= 0) & ok_rows[:, None]  # (T, S)
        vals = self.pos[rr]  # (T, S, 2)
        out[...] = np.where(same[..., None], vals, np.nan).transpose(1, 0, 2)
        return out

    def speeds(self) -> np.ndarray:
        """Speeds [m/s] between consecutive annotations of every walk in the window (flattened)."""
        d = np.linalg.norm(np.diff(self.pos, axis=0), axis=-1)  # (K-1, S)
        return d[self.link[:-1]] / self.dt

    def extent(self) -> tuple[np.ndarray, np.ndarray]:
        """(min xy, max xy) [m] over every annotation in the window."""
        pts = self.pos[self.walk >= 0]
        if pts.size == 0:
            raise ValueError(f"{self.tracks.path}: no pedestrian walks in the window t0={self.t0} s")
        return pts.min(axis=0), pts.max(axis=0)


def load_replay(scene: str, t0: float = 0.0, duration: float | None = None,
                data_dir: str | os.PathLike | None = None, config: ReplayConfig = ReplayConfig()) -> PedestrianReplay:
    """A scene (file name or split alias) replayed in real time: ETH at 0.667 s per step, others 0.4 s."""
    name = canonical_scene(scene)
    tracks = read_scene_file(scene_file(name, "all", data_dir))
    return PedestrianReplay(tracks, scene_dt(name, real_time=True), t0, duration, config)
