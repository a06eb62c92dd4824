"""Pedestrian tracks from noisy, gappy detections: a constant-velocity Kalman filter per pedestrian.

The loop's perception (``PerceptionConfig``) can add Gaussian noise to every detected position and
miss a pedestrian at a perception step. Fed raw, the predictor reads noise as motion (constant
velocity differences two positions 0.4 s apart: 0.1 m of noise is 0.35 m/s of velocity) and
forgets a missed pedestrian for that re-plan, however close. ``PedestrianTracker`` is what a real
stack puts between the detector and the predictor:

    per pedestrian id, state (x, y, vx, vy), independent per axis:
        predict   x' = x + v dt,   P' = F P F^T + Q(dt)      (white-noise acceleration, std ``accel_std``)
        update    K = P' H^T (H P' H^T + r^2)^-1, on a detection of std ``measurement_std``

A pedestrian detected now is reported at the filtered position; one missed now but seen within
``coast_s`` is reported where the filter predicts them (coasted), once detected ``confirm_hits``
times; older (or unconfirmed) tracks are dropped. A new track starts at its first detection at rest
with a velocity uncertainty of ``initial_speed_std``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class TrackerConfig:
    """The filter's noise model and how long a missed pedestrian is kept (SI units)."""

    measurement_std: float = 0.1  # m, std of a detected coordinate (the detector's noise; 0: a detection is
    # taken as it is, and the filter only estimates the velocity a missed pedestrian is coasted on)
    accel_std: float = 0.5  # m/s^2, std of the white-noise acceleration (how fast walkers change velocity)
    initial_speed_std: float = 1.0  # m/s, velocity uncertainty of a new track (it starts at rest)
    coast_s: float = 1.2  # s, a pedestrian missed for longer than this is dropped
    confirm_hits: int = 2  # detections before a missed pedestrian is coasted (with fewer, the filter's
    # velocity is its prior, rest: a walker seen once would be coasted standing still)

    def __post_init__(self) -> None:
        for name in ("accel_std", "initial_speed_std"):
            if not getattr(self, name) > 0:
                raise ValueError(f"TrackerConfig.{name} must be positive, got {getattr(self, name)}")
        if not self.measurement_std >= 0:
            raise ValueError(f"TrackerConfig.measurement_std must be >= 0 m, got {self.measurement_std}")
        if not self.coast_s >= 0:
            raise ValueError(f"TrackerConfig.coast_s must be >= 0 s, got {self.coast_s}")
        if self.confirm_hits < 1:
            raise ValueError(f"TrackerConfig.confirm_hits must be >= 1, got {self.confirm_hits}")


class PedestrianTracker:
    """Per-id constant-velocity Kalman filters (module docstring); ``update`` once per perception step."""

    def __init__(self, config: TrackerConfig | None = None):
        self.config = config or TrackerConfig()
        self._ids = np.zeros(0, np.int64)
        self._x = np.zeros((0, 2, 2))  # (tracks, axis, [position, velocity])
        self._P = np.zeros((0, 2, 2))  # (tracks, 2, 2) covariance of [position, velocity], the same for both axes
        self._seen = np.zeros(0)  # s, time of the last detection
        self._hits = np.zeros(0, np.int64)  # detections so far
        self._t: float | None = None

    def update(self, t: float, ids: np.ndarray, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Detections (ids (M,), positions (M, 2) m) at time ``t`` s -> (ids, positions) of every live
        track: filtered where detected now, coasted where missed within ``coast_s``; sorted by id."""
        ids = np.asarray(ids, np.int64).reshape(-1)
        xy = np.asarray(xy, float).reshape(-1, 2)
        if ids.size != xy.shape[0]:
            raise ValueError(f"PedestrianTracker.update: {ids.size} ids for {xy.shape[0]} positions")
        if self._t is not None and t < self._t - 1e-12:
            raise ValueError(f"PedestrianTracker.update: time runs backwards ({t} s after {self._t} s)")
        cfg = self.config
        dt = 0.0 if self._t is None else t - self._t
        self._t = t
        if dt > 0 and self._ids.size:  # predict every track to now
            F = np.array([[1.0, dt], [0.0, 1.0]])
            q = cfg.accel_std ** 2
            Q = q * np.array([[dt ** 4 / 4, dt ** 3 / 2], [dt ** 3 / 2, dt ** 2]])
            self._x = self._x @ F.T
            self._P = F @ self._P @ F.T + Q
        # detections of known tracks: the Kalman update (position measured, both axes alike)
        index = {int(i): r for r, i in enumerate(self._ids)}
        rows_of = np.array([index.get(int(i), -1) for i in ids], np.intp)
        known = rows_of >= 0
        rows = rows_of[known]
        if rows.size:
            P = self._P[rows]
            s = np.maximum(P[:, 0, 0] + cfg.measurement_std ** 2, 1e-12)
            gain = P[:, :, 0] / s[:, None]  # (n, 2): position and velocity gains
            innovation = xy[known] - self._x[rows, :, 0]  # (n, 2 axes)
            self._x[rows] += gain[:, None, :] * innovation[:, :, None]
            self._P[rows] = P - gain[:, :, None] * P[:, 0, None, :]
            self._seen[rows] = t
            self._hits[rows] += 1
        # new tracks, at rest with a wide velocity prior
        new = ~known
        if new.any():
            n = int(new.sum())
            x = np.zeros((n, 2, 2))
            x[:, :, 0] = xy[new]
            P = np.tile(np.diag([cfg.measurement_std ** 2, cfg.initial_speed_std ** 2]), (n, 1, 1))
            self._ids = np.concatenate([self._ids, ids[new]])
            self._x = np.concatenate([self._x, x])
            self._P = np.concatenate([self._P, P])
            self._seen = np.concatenate([self._seen, np.full(n, t)])
            self._hits = np.concatenate([self._hits, np.ones(n, np.int64)])
        # a track lives coast_s past its last detection, once confirmed; a tentative one only while detected
        alive = (t - self._seen <= cfg.coast_s + 1e-9) & ((self._hits >= cfg.confirm_hits) | (self._seen == t))
        self._ids, self._x, self._P = self._ids[alive], self._x[alive], self._P[alive]
        self._seen, self._hits = self._seen[alive], self._hits[alive]
        out = np.argsort(self._ids)
        return self._ids[out].copy(), self._x[out, :, 0].copy()
