"""The closed-loop benchmark's replay windows: seeded draws over the test scenes that need avoiding.

Three families (``benchmark_windows(family=...)``):

- "standard": the project's first set (52 rides with the paper's two at per_scene 10, seed 0): along the
  area's long axis at a lateral offset of 25-75%, the straight ride's first conflict at least 1.5 s in;
- "wide": the rides a user would pick: start and goal each at a lateral offset of 15-85% of the short side
  (so diagonal rides cross the flow), both directions, along the long axis or, where the area is at
  least ``ACROSS_MIN_M`` wide, across it; nobody within 2 m of the start; the straight ride at the
  reference speed within 1 m of someone, but not before 2 s;
- "hard": the wide family's geometry with the first conflict in the first seconds (0.6-2 s): reported on its
  own, as rides that are partly decided before any planner can act.

Window seeds are split: TUNING_SEEDS for choosing settings, HELD_OUT_SEEDS for the numbers reported
(BENCHMARKS.md); no setting is tuned on a held-out seed.
"""

from __future__ import annotations

import math

import numpy as np

from ecas_mj.data import SCENE_AREAS, read_scene_file, scene_dt, scene_file
from ecas_mj.scenarios.setup import LEAD, REPLAY_SPEED, START_CLEARANCE, ScenarioSpec
from ecas_mj.sim.crowd import Crowd, ReplayCrowd
from ecas_mj.sim.replay import PedestrianReplay

MAX_TRIES = 2000  # draws per scene before benchmark_windows gives up on finding per_scene windows (students003,
# with its standing pedestrians there from the start, needed 1000-1500 for 10 clear starts of seed 0)
END_MARGIN = 2.0  # m, benchmark windows start and finish this far inside the area's ends (the scooter
# is 1 m long past its rear axle, and rides in and out at speed)
BENCH_SCENES = ("biwi_eth", "biwi_hotel", "crowds_zara01", "crowds_zara02", "students003")
FAMILIES = ("standard", "wide", "hard")
TUNING_SEEDS = range(0, 100)  # window seeds settings may be tuned on
HELD_OUT_SEEDS = range(100, 200)  # window seeds for the reported numbers only
ACROSS_MIN_M = 10.0  # m, an area at least this wide is ridden across too (students003)


def straight_conflict(crowd: Crowd, start: np.ndarray, goal: np.ndarray, speed: float, dt: float = 0.2,
                      within_m: float = 1.0) -> tuple[float, float]:
    """(closest centre distance [m] between the straight ride start -> goal at ``speed`` and any
    pedestrian, first time [s] it comes within ``within_m`` of one: inf if never)."""
    length = float(np.hypot(*(goal - start)))
    best, first = math.inf, math.inf
    for t in np.arange(0.0, length / speed + dt, dt):
        p = start + (goal - start) * min(t * speed / length, 1.0)
        _, xy = crowd.observe(float(t))
        if len(xy):
            d = float(np.hypot(*(xy - p).T).min())
            best = min(best, d)
            if d < within_m and first == math.inf:
                first = float(t)
    return best, first


def benchmark_windows(per_scene: int = 10, seed: int = 0, data_dir=None, conflict_m: float = 1.0,
                      speed: float = REPLAY_SPEED, react_s: float = 1.5,
                      min_separation_s: float = 8.0, family: str = "standard") -> list[ScenarioSpec]:
    """Replay windows spread over the five test scenes in which the straight ride from start to goal
    would pass within ``conflict_m`` of a pedestrian (so avoidance is needed), with a clear start.

    Start and goal lie on the long axis of the scene's area, END_MARGIN inside its ends, at a random
    lateral offset; t0 is drawn over the file. The start is clear: nobody within START_CLEARANCE +
    0.5 m at t0, and the straight ride's first conflict no sooner than ``react_s`` s after it (a
    scooter riding in at 3 m/s cannot avoid someone walking at it from 3 m: no window is
    decided before it begins). Windows of one scene start at least ``min_separation_s`` apart (no
    near-copies of one moment). Deterministic for a seed. ``family`` "wide" and "hard": the module docstring
    (their own rule; ``react_s`` and ``min_separation_s`` do not apply)."""
    if family not in FAMILIES:
        raise ValueError(f"family must be one of {FAMILIES}, got {family!r}")
    if family != "standard":
        return _wide_windows(per_scene, seed, data_dir, conflict_m, speed, hard=family == "hard")
    rng = np.random.default_rng(seed)
    specs: list[ScenarioSpec] = []
    for name in BENCH_SCENES:
        tracks, dt, total = _scene(name, data_dir)
        x0, y0, x1, y1 = SCENE_AREAS[name]
        along_x = (x1 - x0) >= (y1 - y0)
        found, tries = 0, 0
        taken: list[float] = []
        while found < per_scene and tries < MAX_TRIES:
            tries += 1
            t0 = float(np.round(rng.uniform(LEAD, total - 40.0), 1))
            if any(abs(t0 - other) < min_separation_s for other in taken):  # spread over the file
                continue
            u = rng.uniform(0.25, 0.75)
            flip = rng.random() < 0.5
            if along_x:
                y = y0 + u * (y1 - y0)
                a, b = np.array([x0 + END_MARGIN, y]), np.array([x1 - END_MARGIN, y])
            else:
                x = x0 + u * (x1 - x0)
                a, b = np.array([x, y0 + END_MARGIN]), np.array([x, y1 - END_MARGIN])
            start, goal = (b, a) if flip else (a, b)
            spec = _window(tracks, dt, name, t0, start, goal, speed, data_dir, START_CLEARANCE + 0.5, conflict_m,
                           (react_s, math.inf))
            if spec is None:
                continue
            specs.append(spec)
            found += 1
            taken.append(t0)
    return specs


def _wide_windows(per_scene: int, seed: int, data_dir, conflict_m: float, speed: float, hard: bool) -> list[ScenarioSpec]:
    """The "wide" and "hard" families (module docstring)."""
    rng = np.random.default_rng([seed, 2 if hard else 1])  # the families draw apart
    first_range = (0.6, 2.0) if hard else (2.0, math.inf)
    specs: list[ScenarioSpec] = []
    for name in BENCH_SCENES:
        tracks, dt, total = _scene(name, data_dir)
        x0, y0, x1, y1 = SCENE_AREAS[name]
        long_x = (x1 - x0) >= (y1 - y0)
        short = min(x1 - x0, y1 - y0)
        found, tries, taken = 0, 0, set()
        while found < per_scene and tries < 4 * MAX_TRIES:
            tries += 1
            t0 = float(np.round(rng.uniform(LEAD, total - 40.0), 1))
            along_x = long_x if (short < ACROSS_MIN_M or rng.random() < 0.5) else not long_x
            u_a, u_b = rng.uniform(0.15, 0.85, size=2)
            if along_x:
                a = np.array([x0 + END_MARGIN, y0 + u_a * (y1 - y0)])
                b = np.array([x1 - END_MARGIN, y0 + u_b * (y1 - y0)])
            else:
                a = np.array([x0 + u_a * (x1 - x0), y0 + END_MARGIN])
                b = np.array([x0 + u_b * (x1 - x0), y1 - END_MARGIN])
            start, goal = (b, a) if rng.random() < 0.5 else (a, b)
            if t0 in taken:  # one ride per moment: a window's label (scene@t0) names it
                continue
            spec = _window(tracks, dt, name, t0, start, goal, speed, data_dir, 2.0, conflict_m, first_range)
            if spec is None:
                continue
            specs.append(spec)
            found += 1
            taken.add(t0)
    return specs


def _scene(name: str, data_dir):
    """A test scene's tracks, their real-time step [s] and the file's length [s]."""
    tracks = read_scene_file(scene_file(name, "all", data_dir))
    dt = scene_dt(name, real_time=True)
    return tracks, dt, (tracks.n_steps - 1) * dt


def _window(tracks, dt: float, name: str, t0: float, start: np.ndarray, goal: np.ndarray, speed: float, data_dir,
            clear_m: float, conflict_m: float, first_range: tuple[float, float]) -> ScenarioSpec | None:
    """The window start -> goal at t0, if nobody stands within ``clear_m`` of the start and the straight ride
    comes within ``conflict_m`` of someone, first at a time in [first_range); else None."""
    replay = PedestrianReplay(tracks, dt, t0 - LEAD, LEAD + 40.0)
    crowd = ReplayCrowd(replay, lead=LEAD, walk_in=ScenarioSpec.walk_in_s)
    ids, xy = crowd.observe(0.0)
    if len(ids) and np.hypot(*(xy - start).T).min() < clear_m:
        return None
    closest, first = straight_conflict(crowd, start, goal, speed, within_m=conflict_m)
    if closest >= conflict_m or not first_range[0] <= first < first_range[1]:
        return None
    return ScenarioSpec(name=None, scene=name, t0=t0, start=tuple(np.round(start, 2).tolist()),
                        goal=tuple(np.round(goal, 2).tolist()), speed=speed, data_dir=data_dir)
