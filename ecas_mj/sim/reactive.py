"""Pedestrians who react to the scooter: each steers for where their recording has them a moment ahead,
and a pedestrian-dynamics library (ORCA, or the social force model) keeps them off each other and off it.

``ReactiveCrowd`` wraps a ``Crowd`` (a replay): the recording says who is there and where each person
wants to be; the library says where they can go. Every crowd step (``step_s``, the control period),
each pedestrian's preferred velocity is the one that would bring them to where the recording has them
``look_ahead_s`` later (capped at ``max_speed_mps``): on their recorded track, that is the recorded
velocity; off it (after stepping round the scooter, or waiting for it), it brings them back, and a
pedestrian who waited catches up with their own recording. The library turns the preferred velocities
into new velocities among the others and the scooter:

- ``"orca"`` (pyrvo, the RVO2 library's Optimal Reciprocal Collision Avoidance, the crowd of the
  CrowdNav benchmarks): pedestrians are discs of ``pedestrian_radius_m`` (+ half ``separation_margin_m``)
  that never overlap; the scooter is its footprint capsule twice over: a polygon obstacle (ORCA gives
  obstacles the whole of the avoidance, so nobody walks into a standing scooter) and a row of discs that
  move at its velocity (so they see a moving one coming);
- ``"social-force"`` (pysocialforce, Helbing's and Moussaïd's forces): the library's social force between
  pedestrians and its obstacle force from the scooter's axis (a segment, its distance less the two
  radii), and a relaxation to the preferred velocity over ``sf_relaxation_s``; integrated here with
  a speed cap (the library's own step ties the cap to the initial speed, so a standing person could
  never start). Its social force knows no body radius: pedestrians may overlap.

Pedestrians enter and leave with their recording (where it has them when they appear). Times: the
crowd's state is kept as each person's deviation from their recording at every step; between steps it
is linear, before the first it is zero (the perception's history is the recording), after the last it
is held (the oracle's future: the recording's, as far off it as they are).
"""

from __future__ import annotations

import bisect
import math
import time
from dataclasses import dataclass

import numpy as np

from ecas_mj.geometry import segment_distance
from ecas_mj.thirdparty import pysocialforce
from ecas_mj.types import FOOTPRINT_EXTENT_M, FOOTPRINT_RADIUS_M, PEDESTRIAN_RADIUS

MODELS = ("orca", "social-force")
FAR_GOAL_M = 10.0  # m, social force: the goal is put this far along the preferred direction (the library's
# pedestrians stop within 0.5 m of theirs)
SCOOTER_DISCS = 5  # ORCA discs along the scooter's axis: with its radius 0.35 m, 0.275 m apart, the row is
# at least 0.32 m wide between two of them (the capsule: 0.35 m)
DETOUR_CLEARANCE = 0.2  # m, a pedestrian's way round the scooter passes its ends this much wider than touching
CAPSULE_ARC = 6
CATCH_UP = 1.25  # a pedestrian's speed cap is at least this times their recording's pace  # polygon vertices per half circle of the scooter's footprint (ORCA's obstacle)


@dataclass(frozen=True)
class ReactiveConfig:
    """Pedestrians who react to the scooter (``ReactiveCrowd``; the run's ``world.crowd = "orca"`` or
    ``"social-force"``): each steers for their recording ``look_ahead_s`` ahead, the library keeps them
    off each other and off the scooter."""

    look_ahead_s: float = 0.8  # s, a pedestrian steers for where their recording has them this far ahead (the
    # gain back onto it is 1 / look_ahead_s; on it, the preferred velocity is the recorded one)
    max_speed_mps: float = 2.0  # m/s, no pedestrian walks faster than this or a quarter faster than their
    # recording (catching up after waiting: the data's walkers go at 1.2-1.5 m/s, 2 m/s is a brisk walk)
    step_s: float = 0.05  # s, the crowd's time step (the control period; a run steps it at every control step)
    pedestrian_radius_m: float = PEDESTRIAN_RADIUS  # m, a pedestrian's body (the mocap capsule)
    separation_margin_m: float = 0.01  # m, ORCA: pedestrians keep this much more than two radii apart, centre to
    # centre (the discs it keeps apart are this much wider, so that they do not overlap at the step's end)
    scooter_radius_m: float = FOOTPRINT_RADIUS_M  # m, the scooter and rider as a capsule of this radius ...
    scooter_extent_m: tuple[float, float] = FOOTPRINT_EXTENT_M  # m ... along the heading from the rear axle
    scooter_margin_m: float = 0.1  # m, the capsule is this much larger for the pedestrians (the room a person
    # leaves a moving vehicle)
    orca_neighbour_dist_m: float = 5.0  # m, ORCA: the others a pedestrian takes into account, within this
    orca_max_neighbours: int = 10  # ORCA: at most this many of them
    orca_time_horizon_s: float = 1.0  # s, ORCA: how far ahead a pedestrian keeps clear of the others (and of
    # the moving scooter's discs; 3 m at its 3 m/s). On 15 benchmark windows (3 a scene) without the scooter, 2 s: mean
    # deviation from the recording 0.11 m, p95 0.53 m; 1 s: 0.06, 0.24; 0.5 s: 0.05, 0.21 (BENCHMARKS.md)
    orca_time_horizon_obst_s: float = 0.5  # s, ORCA: how far ahead they keep clear of the scooter's footprint
    sf_relaxation_s: float = 0.5  # s, social force: how fast a pedestrian takes up their preferred velocity
    # (Helbing and Molnar's tau, the library's default)
    sf_scooter_factor: float = 10.0  # social force: the obstacle force's strength (the library's default)

    def __post_init__(self) -> None:
        for name in ("look_ahead_s", "max_speed_mps", "step_s", "pedestrian_radius_m", "scooter_radius_m",
                     "orca_neighbour_dist_m", "orca_time_horizon_s", "orca_time_horizon_obst_s", "sf_relaxation_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"world.reactive.{name} must be positive, got {getattr(self, name)}")
        if self.separation_margin_m < 0 or self.scooter_margin_m < 0 or self.sf_scooter_factor < 0:
            raise ValueError("world.reactive: separation_margin_m, scooter_margin_m and sf_scooter_factor must be "
                             f">= 0, got {self.separation_margin_m}, {self.scooter_margin_m}, {self.sf_scooter_factor}")
        if self.orca_max_neighbours < 1:
            raise ValueError(f"world.reactive.orca_max_neighbours must be >= 1, got {self.orca_max_neighbours}")
        if len(self.scooter_extent_m) != 2 or not self.scooter_extent_m[0] < self.scooter_extent_m[1]:
            raise ValueError(f"world.reactive.scooter_extent_m must be (rear, front) with rear < front, "
                             f"got {self.scooter_extent_m}")


@dataclass(frozen=True)
class Scooter:
    """The scooter as the pedestrians see it: its footprint's axis from ``a`` to ``b`` [m] and its velocity [m/s]."""

    a: np.ndarray  # (2,) m, the rear end of the capsule's axis
    b: np.ndarray  # (2,) m, the front end
    velocity: np.ndarray  # (2,) m/s


def capsule_polygon(a: np.ndarray, b: np.ndarray, radius: float, n_arc: int = CAPSULE_ARC) -> np.ndarray:
    """(2 (n_arc + 1), 2) m: a convex polygon, counter-clockwise, that holds the capsule a -> b of ``radius``
    (its vertices on a circle of radius / cos(half a step), so that its edges clear the capsule)."""
    ab = b - a
    heading = math.atan2(ab[1], ab[0]) if np.hypot(*ab) > 1e-12 else 0.0
    r = radius / math.cos(math.pi / (2 * n_arc))
    front = [b + r * np.array([math.cos(u), math.sin(u)])
             for u in heading + np.linspace(-math.pi / 2, math.pi / 2, n_arc + 1)]
    back = [a + r * np.array([math.cos(u), math.sin(u)])
            for u in heading + np.linspace(math.pi / 2, 3 * math.pi / 2, n_arc + 1)]
    return np.array(front + back)


def _segments_apart(p: np.ndarray, q: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(n,) m: distance between the segments p -> q (n, 2 each) and a -> b ((2,) each); 0 where they cross."""
    d = np.minimum(np.minimum(segment_distance(p, a, b), segment_distance(q, a, b)),
                   np.minimum(segment_distance(a, p, q), segment_distance(b, p, q)))

    def side(u, v, w):  # sign of the turn u -> v -> w
        return np.sign((v[..., 0] - u[..., 0]) * (w[..., 1] - u[..., 1]) - (v[..., 1] - u[..., 1]) * (w[..., 0] - u[..., 0]))

    cross = (side(p, q, a) * side(p, q, b) < 0) & (side(a, b, p) * side(a, b, q) < 0)
    return np.where(cross, 0.0, d)


def detour(xy: np.ndarray, target: np.ndarray, scooter: Scooter, keep_off: float) -> np.ndarray:
    """(n, 2) m: where each pedestrian at ``xy`` heads for ``target`` past the scooter: the target itself where
    the straight way keeps ``keep_off`` from the footprint's axis; else the next corner of the shortest way
    round it, on a rectangle about it ``DETOUR_CLEARANCE`` wider than ``keep_off`` (a target on the footprint:
    the corner nearest it, where they wait). ORCA alone stops a pedestrian whose way runs square into a
    wide obstacle (their preferred velocity has no component along its face); a person walks round."""
    a, b = scooter.a, scooter.b
    blocked = np.nonzero(_segments_apart(xy, target, a, b) < keep_off)[0]
    if blocked.size == 0:
        return target
    axis = b - a
    u = axis / max(float(np.hypot(*axis)), 1e-9)
    n = np.array([-u[1], u[0]])
    r = keep_off + DETOUR_CLEARANCE
    corners = np.array([a - r * u + r * n, b + r * u + r * n, b + r * u - r * n, a - r * u - r * n])  # (4, 2), in turn
    side = np.hypot(*(np.roll(corners, -1, axis=0) - corners).T)  # (4,) m, corner k to k + 1
    out = target.copy()
    for m in blocked:
        p, g = xy[m], target[m]
        seen_p = _segments_apart(np.broadcast_to(p, (4, 2)), corners, a, b) >= keep_off - 1e-6
        seen_g = _segments_apart(np.broadcast_to(g, (4, 2)), corners, a, b) >= keep_off - 1e-6
        to_p, to_g = np.hypot(*(corners - p).T), np.hypot(*(corners - g).T)
        starts = np.nonzero(seen_p)[0] if seen_p.any() else np.array([int(np.argmin(to_p))])
        ends = np.nonzero(seen_g)[0] if seen_g.any() else np.array([int(np.argmin(to_g))])
        best, head = math.inf, int(starts[0])
        for i in starts:
            for j in ends:
                for step in (1, -1):  # round either way
                    chain, k = [int(i)], int(i)
                    while k != j:
                        k = (k + step) % 4
                        chain.append(k)
                    length = to_p[i] + sum(side[c if step == 1 else (c - 1) % 4] for c in chain[:-1]) + to_g[j]
                    if length < best:
                        # head for the last corner of the way that they can see from here
                        best, head = length, max((c for c in chain if seen_p[c]), key=chain.index, default=chain[0])
        out[m] = corners[head]
    return out


class OrcaModel:
    """One crowd step by ORCA (pyrvo): new positions and velocities from the preferred velocities."""

    def __init__(self, config: ReactiveConfig):
        import pyrvo

        self._rvo = pyrvo
        self.config = config

    def __call__(self, xy: np.ndarray, vel: np.ndarray, pref: np.ndarray, cap: np.ndarray, scooter: Scooter | None,
                 dt: float) -> tuple[np.ndarray, np.ndarray]:
        c = self.config
        # ORCA's only state is each agent's position and velocity: a simulator of this step's agents
        sim = self._rvo.RVOSimulator(dt, c.orca_neighbour_dist_m, c.orca_max_neighbours, c.orca_time_horizon_s,
                                     c.orca_time_horizon_obst_s, c.pedestrian_radius_m + c.separation_margin_m / 2,
                                     c.max_speed_mps)
        n = len(xy)
        for p, v, u, top in zip(xy.tolist(), vel.tolist(), pref.tolist(), cap.tolist()):
            i = sim.add_agent(p)
            sim.set_agent_max_speed(i, top)
            sim.set_agent_velocity(i, v)
            sim.set_agent_pref_velocity(i, u)
        if scooter is not None:
            r = c.scooter_radius_m + c.scooter_margin_m
            v = scooter.velocity.tolist()
            speed = float(np.hypot(*scooter.velocity)) + 1.0
            for f in np.linspace(0.0, 1.0, SCOOTER_DISCS):
                i = sim.add_agent((scooter.a + f * (scooter.b - scooter.a)).tolist(), c.orca_neighbour_dist_m,
                                  c.orca_max_neighbours, c.orca_time_horizon_s, c.orca_time_horizon_obst_s, r, speed, v)
                sim.set_agent_pref_velocity(i, v)
            sim.add_obstacle(capsule_polygon(scooter.a, scooter.b, r).tolist())
            sim.process_obstacles()
        sim.do_step()
        new_xy = np.array([sim.get_agent_position(i).to_tuple() for i in range(n)]).reshape(n, 2)
        new_vel = np.array([sim.get_agent_velocity(i).to_tuple() for i in range(n)]).reshape(n, 2)
        return new_xy, new_vel


class SocialForceModel:
    """One crowd step by the social force model: pysocialforce's social and obstacle forces, a relaxation
    to the preferred velocity, integrated here (semi-implicit Euler) with the speed cap."""

    def __init__(self, config: ReactiveConfig):
        psf = pysocialforce()
        self.config = config
        self._sim = psf.Simulator(np.zeros((1, 6)))  # the library's state and forces, re-filled every step
        self._social = next(f for f in self._sim.forces if type(f).__name__ == "SocialForce")
        self._obstacle = next(f for f in self._sim.forces if type(f).__name__ == "ObstacleForce")
        # the obstacle force measures from the scooter's axis, less this (both bodies)
        self._sim.peds.agent_radius = config.pedestrian_radius_m + config.scooter_radius_m + config.scooter_margin_m
        self._obstacle.factor = config.sf_scooter_factor

    def __call__(self, xy: np.ndarray, vel: np.ndarray, pref: np.ndarray, cap: np.ndarray, scooter: Scooter | None,
                 dt: float) -> tuple[np.ndarray, np.ndarray]:
        c = self.config
        n = len(xy)
        if n == 0:
            return xy.copy(), vel.copy()
        speed = np.hypot(pref[:, 0], pref[:, 1])
        direction = np.where(speed[:, None] > 1e-9, pref / np.maximum(speed, 1e-9)[:, None], 0.0)
        goal = xy + FAR_GOAL_M * direction
        peds = self._sim.peds
        peds.ped_states.clear()  # (the library keeps every state it was given)
        peds.group_states.clear()
        peds.update(np.c_[xy, vel, goal, np.full(n, c.sf_relaxation_s)], [])
        self._sim.env.obstacles = None if scooter is None else [(scooter.a[0], scooter.b[0], scooter.a[1], scooter.b[1])]
        force = (pref - vel) / c.sf_relaxation_s
        if n > 1:
            force = force + self._social.get_force()
        if scooter is not None:
            force = force + self._obstacle.get_force()
        new_vel = vel + dt * force
        s = np.hypot(new_vel[:, 0], new_vel[:, 1])
        new_vel *= np.minimum(1.0, cap / np.maximum(s, 1e-12))[:, None]
        return xy + dt * new_vel, new_vel


class ReactiveCrowd:
    """A ``Crowd`` whose pedestrians follow their recording and react to the scooter (the module's text).

    ``model``: ``"orca"`` or ``"social-force"``. ``react`` (every control step) or ``advance`` (without a
    scooter) steps it to a time; ``step_ms`` holds the wall time of every step [ms].
    """

    def __init__(self, base, config: ReactiveConfig = ReactiveConfig(), model: str = "orca"):
        if model not in MODELS:
            raise ValueError(f"ReactiveCrowd: model must be one of {MODELS}, got {model!r}")
        self.base = base
        self.config = config
        self.model = model
        self.n_slots = base.n_slots
        self._dynamics = OrcaModel(config) if model == "orca" else SocialForceModel(config)
        self._t: list[float] = []  # s, the crowd's step times
        self._dev: list[dict[int, np.ndarray]] = []  # at each: {id: (2,) m, where they are less where the recording has them}
        self._xy: dict[int, np.ndarray] = {}  # id -> (2,) m, now
        self._vel: dict[int, np.ndarray | None] = {}  # id -> (2,) m/s, now (None: just appeared)
        self._rec: dict[int, np.ndarray] = {}  # id -> (2,) m, where the recording has them now
        self._rec_before: dict[int, np.ndarray] = {}  # ... and a step before
        self._scooter_last: tuple[float, np.ndarray] | None = None  # (t, rear axle (2,)) at the last react
        self.step_ms: list[float] = []

    # --- stepping ---------------------------------------------------------------------------------
    def react(self, t: float, x: float, y: float, yaw: float) -> None:
        """Every control step, with the scooter's rear axle (x, y) [m] and heading yaw [rad] at run time t [s]."""
        c = self.config
        rear = np.array([x, y], dtype=float)
        u = np.array([math.cos(yaw), math.sin(yaw)])
        velocity = np.zeros(2)
        if self._scooter_last is not None and t > self._scooter_last[0] + 1e-9:
            velocity = (rear - self._scooter_last[1]) / (t - self._scooter_last[0])
        self._scooter_last = (t, rear)
        self.advance(t, Scooter(rear + c.scooter_extent_m[0] * u, rear + c.scooter_extent_m[1] * u, velocity))

    def advance(self, t: float, scooter: Scooter | None = None) -> None:
        """Step the crowd to run time t [s] (in steps of ``step_s``; the first call starts it there, on the recording)."""
        if not self._t:
            ids, xy = self.base.observe(t)
            self._xy = {int(i): p.copy() for i, p in zip(ids, xy)}
            self._vel = {int(i): None for i in ids}
            self._record(t, ids, xy)
            return
        dt = self.config.step_s
        while self._t[-1] + dt <= t + 1e-9:
            self._step(self._t[-1], dt, scooter)

    def _step(self, t0: float, dt: float, scooter: Scooter | None) -> None:
        c = self.config
        wall = time.perf_counter()
        ids = np.fromiter(self._xy, dtype=np.int64, count=len(self._xy))
        xy = np.array([self._xy[int(i)] for i in ids]).reshape(-1, 2)
        # where the recording has them look_ahead_s on (one whose track ends before: on at its last velocity)
        a_ids, a_xy = self.base.observe(t0 + c.look_ahead_s)
        ahead = {int(i): p for i, p in zip(a_ids, a_xy)}
        target = np.empty_like(xy)
        for k, i in enumerate(ids.tolist()):
            if i in ahead:
                target[k] = ahead[i]
            else:
                now, before = self._rec.get(i), self._rec_before.get(i)
                rate = (now - before) / dt if now is not None and before is not None else np.zeros(2)
                target[k] = (xy[k] if now is None else now) + rate * c.look_ahead_s
        speed = np.hypot(*(target - xy).T) / c.look_ahead_s
        pace = np.array([float(np.hypot(*(target[k] - self._rec[i]))) / c.look_ahead_s if i in self._rec else 0.0
                         for k, i in enumerate(ids.tolist())])  # m/s, the recording's own
        if scooter is not None and len(xy):  # the way round the scooter, at the speed they want
            keep_off = c.pedestrian_radius_m + c.scooter_radius_m + c.scooter_margin_m
            way = detour(xy, target, scooter, keep_off) - xy
            pref = way / np.maximum(np.hypot(*way.T), 1e-9)[:, None] * speed[:, None]
        else:
            pref = (target - xy) / c.look_ahead_s
        # each one's cap: max_speed_mps, or a quarter more than their recording's own pace (a runner catches up too)
        cap = np.maximum(c.max_speed_mps, CATCH_UP * pace)
        s = np.hypot(pref[:, 0], pref[:, 1])
        pref *= np.minimum(1.0, cap / np.maximum(s, 1e-12))[:, None]
        vel = np.array([pref[k] if self._vel[int(i)] is None else self._vel[int(i)] for k, i in enumerate(ids)]).reshape(-1, 2)
        new_xy, new_vel = self._dynamics(xy, vel, pref, cap, scooter, dt)
        t1 = t0 + dt
        ids1, rec1 = self.base.observe(t1)
        xy_of = {int(i): (p, v) for i, p, v in zip(ids, new_xy, new_vel)}
        self._xy, self._vel = {}, {}
        here = np.empty_like(rec1)
        for k, i in enumerate(ids1.tolist()):
            if i in xy_of:
                self._xy[i], self._vel[i] = xy_of[i]
            else:  # they appear where the recording has them
                self._xy[i], self._vel[i] = rec1[k].copy(), None
            here[k] = self._xy[i]
        self._record(t1, ids1, rec1, here)
        self.step_ms.append((time.perf_counter() - wall) * 1e3)

    def _record(self, t: float, ids: np.ndarray, recorded: np.ndarray, here: np.ndarray | None = None) -> None:
        here = recorded if here is None else here
        self._rec_before = self._rec
        self._rec = {int(i): recorded[k] for k, i in enumerate(ids)}
        self._t.append(float(t))
        self._dev.append({int(i): here[k] - recorded[k] for k, i in enumerate(ids)})

    # --- where they are ---------------------------------------------------------------------------
    def deviation(self, t: float, ids) -> np.ndarray:
        """(len(ids), 2) m: where each of ``ids`` is at run time t, less where their recording has them."""
        ids = np.asarray(ids, dtype=np.int64).reshape(-1)
        out = np.zeros((ids.size, 2))
        if not self._t or t <= self._t[0] or ids.size == 0:
            return out
        if t >= self._t[-1]:
            last = self._dev[-1]
            for k, i in enumerate(ids.tolist()):
                d = last.get(i)
                if d is not None:
                    out[k] = d
            return out
        j = bisect.bisect_right(self._t, t) - 1
        f = (t - self._t[j]) / (self._t[j + 1] - self._t[j])
        d0, d1 = self._dev[j], self._dev[j + 1]
        for k, i in enumerate(ids.tolist()):
            a, b = d0.get(i), d1.get(i)
            if a is not None and b is not None:
                out[k] = a + f * (b - a)
            elif a is not None or b is not None:
                out[k] = a if a is not None else b
        return out

    def deviations(self) -> np.ndarray:
        """(n,) m: every pedestrian's distance from their recording at every step so far."""
        return np.array([float(np.hypot(*d)) for dev in self._dev for d in dev.values()])

    def positions(self) -> tuple[np.ndarray, np.ndarray]:
        """ids (n,) and positions (n, 2) [m] of the pedestrians now (at the last step)."""
        ids = np.fromiter(self._xy, dtype=np.int64, count=len(self._xy))
        return ids, np.array([self._xy[int(i)] for i in ids]).reshape(-1, 2)

    # --- the Crowd protocol -----------------------------------------------------------------------
    def poses_and_ids(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        xy, yaw, visible, ids = self.base.poses_and_ids(t)
        on = np.nonzero(visible & (ids >= 0))[0]
        if on.size and self._t:
            xy = xy.copy()
            xy[on] += self.deviation(t, ids[on])
        return xy, yaw, visible, ids

    def poses(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.poses_and_ids(t)[:3]

    def observe(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        ids, xy = self.base.observe(t)
        if len(ids) and self._t:
            xy = xy + self.deviation(t, ids)
        return ids, xy

    def slot_ids(self, t: float) -> np.ndarray:
        return self.base.slot_ids(t)

    def slot_colours(self) -> None:
        """None: every pedestrian keeps their replay slot (and its colour)."""
        return None
