"""What the scooter sees of the pedestrians: range, noise, misses, tracks, and the observed history.

``Perception`` is the loop's perception stage, built once per run: every re-plan, ``observe(crowd, t,
position)`` reads the crowd's true positions, keeps those within ``range_m``, drops each with probability
``miss_prob`` (and for ``occlusion_s`` in a row once an occlusion begins, ``occlusion_prob``), reads the
crowd ``latency_s`` late, adds Gaussian noise of ``noise_std`` to what is left, optionally filters it through
``TrackFilter`` (below), and returns the ``Observation``: the ids, the positions now and the history
(N, 8, 2) at the data's 0.4 s steps back from now, NaN where a pedestrian was not observed.

Fed raw, a predictor reads noise as motion (constant velocity differences two positions 0.4 s apart:
0.1 m of noise is 0.35 m/s of velocity) and forgets a missed pedestrian for that re-plan, however close.
``TrackFilter`` is what a real stack puts between the detector and the predictor, a constant-velocity
Kalman filter per pedestrian id, state (x, y, vx, vy), independent per axis:

    predict   x' = x + v dt,   P' = F P F^T + Q(dt)      (white-noise acceleration, std ``accel_std``)
    update    K = P' H^T (H P' H^T + r^2)^-1, on a detection of std ``measurement_std``

A pedestrian detected now is reported at the filtered position; one missed now but seen within
``coast_s`` is reported where the filter predicts them (coasted), once detected ``confirm_hits``
times (before that, kept but not reported); older tracks are dropped. A new track starts at its first
detection at rest with a velocity uncertainty of ``initial_speed_std``.

With tracks on, the history the predictor reads is each track smoothed over its detections of the last
3.2 s (``TrackFilter.smoothed``, the Rauch-Tung-Striebel smoother over the filter's kept updates): the
filter's estimate now, and before it where the track was given everything seen since. A filtered history
jitters with each detection as it comes, and the predictors read the jitter as motion; smoothed, their
error is a fifth lower under 0.1 m of noise and a third under 0.2 m (``benchmarks/prediction_noise.py``),
and a missed step is filled in.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from ecas_mj.data import OBS_LEN


@dataclass(frozen=True)
class TrackFilterConfig:
    """The filter's noise model and how long a missed pedestrian is kept (SI units)."""

    enabled: bool | None = None  # filter the detections per pedestrian and coast a missed one; None: on whenever the
    # perception has noise or misses (on noisy detections it wins back about half of what the noise costs), off on
    # perfect perception; False: the predictor reads the raw detections and forgets whoever was missed at that step

    measurement_std: float | None = None  # m, std of a detected coordinate; None: the perception's noise_std
    # (0: a detection is taken as it is, and the filter only estimates the velocity a missed one is coasted on)
    accel_std: float = 0.5  # m/s^2, std of the white-noise acceleration (how fast walkers change velocity)
    initial_speed_std: float = 1.0  # m/s, velocity uncertainty of a new track (it starts at rest)
    coast_s: float = 1.2  # s, a pedestrian missed for longer than this is dropped
    confirm_hits: int = 2  # detections before a missed pedestrian is coasted (with fewer, the filter's
    # velocity is its prior, rest: a walker seen once would be coasted standing still)

    def __post_init__(self) -> None:
        for name in ("accel_std", "initial_speed_std"):
            if not getattr(self, name) > 0:
                raise ValueError(f"TrackFilterConfig.{name} must be positive, got {getattr(self, name)}")
        if self.measurement_std is not None and not self.measurement_std >= 0:
            raise ValueError(f"TrackFilterConfig.measurement_std must be >= 0 m, got {self.measurement_std}")
        if not self.coast_s >= 0:
            raise ValueError(f"TrackFilterConfig.coast_s must be >= 0 s, got {self.coast_s}")
        if self.confirm_hits < 1:
            raise ValueError(f"TrackFilterConfig.confirm_hits must be >= 1, got {self.confirm_hits}")


class TrackFilter:
    """Per-id constant-velocity Kalman filters (module docstring); ``update`` once per perception step."""

    def __init__(self, config: TrackFilterConfig | None = None, measurement_std: float = 0.1, keep: int = OBS_LEN):
        self.config = config or TrackFilterConfig()
        self.measurement_std = measurement_std if self.config.measurement_std is None else self.config.measurement_std
        self._ids = np.zeros(0, np.int64)
        self._life = np.zeros(0, np.int64)  # a serial number per track (an id dropped and seen again is a new life)
        self._x = np.zeros((0, 2, 2))  # (tracks, axis, [position, velocity])
        self._P = np.zeros((0, 2, 2))  # (tracks, 2, 2) covariance of [position, velocity], the same for both axes
        self._seen = np.zeros(0)  # s, time of the last detection
        self._hits = np.zeros(0, np.int64)  # detections so far
        self._t: float | None = None
        self._lives = 0
        # the last ``keep`` updates, for the smoother: (F of the prediction into it, the lives, their predicted x
        # and P (NaN for a track begun there), their updated x and P), one row per track live after it
        self._steps: deque = deque(maxlen=max(1, int(keep)))

    def update(self, t: float, ids: np.ndarray, xy: np.ndarray, ahead: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """Detections (ids (M,), positions (M, 2) m) at time ``t`` s -> (ids, positions) of every live
        track: filtered where detected now, coasted where missed within ``coast_s``; sorted by id; each
        predicted ``ahead`` s past ``t`` (a perception latency made up for)."""
        ids = np.asarray(ids, np.int64).reshape(-1)
        xy = np.asarray(xy, float).reshape(-1, 2)
        if ids.size != xy.shape[0]:
            raise ValueError(f"TrackFilter.update: {ids.size} ids for {xy.shape[0]} positions")
        if self._t is not None and t < self._t - 1e-12:
            raise ValueError(f"TrackFilter.update: time runs backwards ({t} s after {self._t} s)")
        cfg = self.config
        dt = 0.0 if self._t is None else t - self._t
        self._t = t
        F = np.array([[1.0, dt], [0.0, 1.0]])
        if dt > 0 and self._ids.size:  # predict every track to now
            q = cfg.accel_std ** 2
            Q = q * np.array([[dt ** 4 / 4, dt ** 3 / 2], [dt ** 3 / 2, dt ** 2]])
            self._x = self._x @ F.T
            self._P = F @ self._P @ F.T + Q
        prior = {int(life): r for r, life in enumerate(self._life)}, self._x.copy(), self._P.copy()
        # detections of known tracks: the Kalman update (position measured, both axes alike)
        index = {int(i): r for r, i in enumerate(self._ids)}
        rows_of = np.array([index.get(int(i), -1) for i in ids], np.intp)
        known = rows_of >= 0
        rows = rows_of[known]
        if rows.size:
            P = self._P[rows]
            s = np.maximum(P[:, 0, 0] + self.measurement_std ** 2, 1e-12)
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
            P = np.tile(np.diag([self.measurement_std ** 2, cfg.initial_speed_std ** 2]), (n, 1, 1))
            self._ids = np.concatenate([self._ids, ids[new]])
            self._life = np.concatenate([self._life, self._lives + np.arange(n)])
            self._lives += n
            self._x = np.concatenate([self._x, x])
            self._P = np.concatenate([self._P, P])
            self._seen = np.concatenate([self._seen, np.full(n, t)])
            self._hits = np.concatenate([self._hits, np.ones(n, np.int64)])
        # a track lives coast_s past its last detection; it is reported where detected now or, once confirmed,
        # coasted. A tentative one missed is kept unreported, so that its next detection is an update (the
        # velocity from the two) and not a new track at rest again: with 20% misses, a walker who appears at a
        # re-plan was otherwise restarted at rest at every miss and predicted standing until the second hit
        alive = t - self._seen <= cfg.coast_s + 1e-9
        self._ids, self._x, self._P = self._ids[alive], self._x[alive], self._P[alive]
        self._seen, self._hits, self._life = self._seen[alive], self._hits[alive], self._life[alive]
        rows, x_prior, P_prior = prior
        at = np.array([rows.get(int(life), -1) for life in self._life], np.intp)
        predicted = at >= 0  # (a new track has no prediction into this update)
        xp, Pp = np.full_like(self._x, np.nan), np.full_like(self._P, np.nan)
        xp[predicted], Pp[predicted] = x_prior[at[predicted]], P_prior[at[predicted]]
        self._steps.append((F, self._life.copy(), xp, Pp, self._x.copy(), self._P.copy()))
        reported = (self._hits >= cfg.confirm_hits) | (self._seen == t)
        out = np.flatnonzero(reported)[np.argsort(self._ids[reported], kind="stable")]
        return self._ids[out].copy(), self._x[out, :, 0] + ahead * self._x[out, :, 1]

    def smoothed(self, ids: np.ndarray, count: int, every: int = 1, ahead: float = 0.0) -> np.ndarray:
        """(len(ids), count, 2) m: where the live tracks ``ids`` were at every ``every``-th of the kept updates back
        from the latest (the last column), smoothed over every detection kept up to the latest (the
        Rauch-Tung-Striebel smoother; the latest column is the filter's own estimate), each predicted ``ahead``
        s on; NaN before a track began (and for an id with no live track).

        A filtered history reacts to each noisy detection as it comes; the smoothed one knows what came after:
        offline, on the ETH/UCY test windows with 0.1 m of noise, the predictors' ADE is 22% lower than from
        the filtered history (BENCHMARKS "Prediction under perception noise")."""
        ids = np.asarray(ids, np.int64).reshape(-1)
        out = np.full((ids.size, count, 2), np.nan)
        if not self._steps or not ids.size:
            return out
        index = {int(i): r for r, i in enumerate(self._ids)}
        lives = np.array([self._life[index[int(i)]] if int(i) in index else -1 for i in ids], np.int64)
        steps = list(self._steps)

        def rows_of(step_lives: np.ndarray) -> np.ndarray:  # each id's row at an update, -1: not a track then
            where = {int(life): r for r, life in enumerate(step_lives)}
            return np.array([where.get(int(life), -1) for life in lives], np.intp)

        here = rows_of(steps[-1][1])
        x = np.full((ids.size, 2, 2), np.nan)  # the smoothed state at the update looked at, going back
        x[here >= 0] = steps[-1][4][here[here >= 0]]
        for back in range(min(len(steps), (count - 1) * every + 1)):
            j = len(steps) - 1 - back  # x is the smoothed state at update j
            if back % every == 0:
                out[:, count - 1 - back // every] = x[:, :, 0] + ahead * x[:, :, 1]
            if j == 0 or back == (count - 1) * every:
                break
            F, _, x_prior, P_prior, _, _ = steps[j]  # the prediction into update j ...
            nxt, here = here, rows_of(steps[j - 1][1])  # ... from update j - 1
            _, _, _, _, x_post, P_post = steps[j - 1]
            ok = (here >= 0) & (nxt >= 0) & np.isfinite(x[:, 0, 0])
            x[~ok] = np.nan  # (a track that began at update j)
            if ok.any():
                a, b = here[ok], nxt[ok]
                # C = P F^T P_prior^-1 (both symmetric): the gain of the Rauch-Tung-Striebel smoother
                gain = np.swapaxes(np.linalg.solve(P_prior[b] + 1e-12 * np.eye(2), F @ P_post[a]), 1, 2)
                x[ok] = x_post[a] + np.einsum("nap,nqp->naq", x[ok] - x_prior[b], gain)
        return out


# --- the loop's perception stage ----------------------------------------------------------------
@dataclass(frozen=True)
class PerceptionConfig:
    """How the scooter perceives the pedestrians (perfect within range by default, as in the paper)."""

    noise_std: float = 0.0  # m, Gaussian noise on each observed coordinate
    miss_prob: float = 0.0  # probability that a pedestrian is not detected at one perception step
    range_m: float = 20.0  # m, pedestrians farther than this from the scooter are not perceived
    occlusion_prob: float = 0.0  # probability per pedestrian and perception step that an occlusion begins: they
    # are then missed for occlusion_s in a row (someone walking behind someone else), on top of miss_prob
    occlusion_s: float = 1.0  # s, how long an occlusion lasts
    latency_s: float = 0.0  # s, detections reach the planner this late (they show the crowd at t - latency_s); the
    # track filter, knowing the detections' time, predicts them forward to now
    tracks: TrackFilterConfig = field(default_factory=TrackFilterConfig)  # the per-pedestrian filter (on
    # whenever the perception is not perfect)

    def __post_init__(self) -> None:
        values = (self.noise_std, self.miss_prob, self.range_m, self.occlusion_prob, self.occlusion_s, self.latency_s)
        ok = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)
        if not (ok and self.noise_std >= 0 and 0 <= self.miss_prob < 1 and self.range_m > 0
                and 0 <= self.occlusion_prob < 1 and self.occlusion_s > 0 and 0 <= self.latency_s <= 2.0):
            raise ValueError("perception: noise_std >= 0 m, 0 <= miss_prob < 1, range_m > 0 m, 0 <= occlusion_prob < 1, "
                             "occlusion_s > 0 s and 0 <= latency_s <= 2 s required, got "
                             f"{self.noise_std!r}, {self.miss_prob!r}, {self.range_m!r}, {self.occlusion_prob!r}, "
                             f"{self.occlusion_s!r}, {self.latency_s!r}")

    @property
    def perfect(self) -> bool:
        """No noise, misses, occlusions or latency."""
        return self.noise_std == 0 and self.miss_prob == 0 and self.occlusion_prob == 0 and self.latency_s == 0


class Observable(Protocol):
    """What perception reads of the pedestrians: ids and true positions of those present at t."""

    def observe(self, t: float) -> tuple[np.ndarray, np.ndarray]: ...


@dataclass(frozen=True, eq=False)
class Observation:
    """One perception step: who is seen, where, and their observed history."""

    t: float  # s, run time
    ids: np.ndarray  # (N,) int, stable pedestrian ids
    xy: np.ndarray  # (N, 2) m, observed positions now
    history: np.ndarray  # (N, OBS_LEN, 2) m, at the data's steps back from now (the last is now), NaN = unobserved


class Perception:
    """The perception stage (module docstring): ``observe`` once per re-plan.

    The history keeps one frame per re-plan, ``replans_per_step`` of them per data step; it is the latest
    frame and every ``replans_per_step``-th before it. ``rng`` draws the noise and misses (the run's
    generator, shared with the planner's perturbations: its order of draws is part of a run's seed)."""

    def __init__(self, config: PerceptionConfig, rng: np.random.Generator, replans_per_step: int = 1):
        self.config = config
        self.rng = rng
        self.every = int(replans_per_step)
        self.frames: deque = deque(maxlen=(OBS_LEN - 1) * self.every + 1)
        tracks = config.tracks
        on = tracks.enabled if tracks.enabled is not None else not config.perfect
        self.filter = TrackFilter(tracks, measurement_std=config.noise_std, keep=self.frames.maxlen) if on else None
        self.occluded_until: dict[int, float] = {}  # pedestrian id -> run time [s] their occlusion ends

    def detect(self, crowd: Observable, t: float, position: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """ids and observed positions at t: within range, with the configured noise, misses, occlusions and
        latency (and tracks)."""
        p = self.config
        seen_at = t - p.latency_s  # what reaches the planner at t was detected then
        ids, xy = crowd.observe(seen_at)
        if len(ids):
            keep = np.hypot(*(xy - position).T) <= p.range_m
            if p.miss_prob > 0:
                keep &= self.rng.random(len(ids)) >= p.miss_prob
            if p.occlusion_prob > 0:
                keep &= self._visible(ids, seen_at)
            ids, xy = ids[keep], xy[keep]
            if p.noise_std > 0:
                xy = xy + self.rng.normal(0.0, p.noise_std, size=xy.shape)
        if self.filter is not None:
            return self.filter.update(seen_at, ids, xy, ahead=p.latency_s)
        return ids, xy

    def _visible(self, ids: np.ndarray, t: float) -> np.ndarray:
        """(len(ids),) bool: not occluded at t; occlusions begin with occlusion_prob and last occlusion_s."""
        p = self.config
        begins = self.rng.random(len(ids)) < p.occlusion_prob
        visible = np.ones(len(ids), bool)
        for row, pid in enumerate(ids):
            pid = int(pid)
            if t < self.occluded_until.get(pid, -np.inf) - 1e-9:
                visible[row] = False
            elif begins[row]:
                self.occluded_until[pid] = t + p.occlusion_s
                visible[row] = False
        return visible

    def add(self, ids: np.ndarray, xy: np.ndarray) -> None:
        """Keep this step's detections for ``history`` (with tracks, the filter keeps its own updates instead)."""
        if self.filter is None:
            self.frames.append({int(i): p for i, p in zip(ids, xy)})

    def history(self, ids: np.ndarray) -> np.ndarray:
        """(len(ids), OBS_LEN, 2) [m] at the data's steps back from now, NaN where not observed; with tracks, the
        smoothed track (``TrackFilter.smoothed``: every step since the track began, a missed one too)."""
        if self.filter is not None:
            return self.filter.smoothed(ids, OBS_LEN, self.every, ahead=self.config.latency_s)
        out = np.full((len(ids), OBS_LEN, 2), np.nan)
        picked = list(self.frames)[::-1][::self.every][::-1]
        offset = OBS_LEN - len(picked)
        for k, frame in enumerate(picked):
            for row, pid in enumerate(ids):
                p = frame.get(int(pid))
                if p is not None:
                    out[row, offset + k] = p
        return out

    def warm_up(self, crowd: Observable, position: np.ndarray, replan_period: float) -> None:
        """Watch from the scooter's start for the OBS_LEN - 1 data steps before the run (where the crowd has
        data then: a replay does, an embedded scenario starts at 0)."""
        for k in range((OBS_LEN - 1) * self.every, 0, -1):
            self.add(*self.detect(crowd, -k * replan_period, position))

    def observe(self, crowd: Observable, t: float, position: np.ndarray) -> Observation:
        ids, xy = self.detect(crowd, t, position)
        self.add(ids, xy)
        return Observation(t, ids, xy, self.history(ids))
