"""What a closed-loop run rides through: the ScenarioSpec that names it, resolved into a Setup.

An embedded scenario or a scenario file (``ecas_mj.scenarios.embedded``) or an ETH/UCY replay window,
whose drivable area is the scene's box of ``ecas_mj.data.SCENE_AREAS``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ecas_mj import geometry
from ecas_mj.data import SCENE_AREAS, canonical_scene, read_scene_file, scene_dt, scene_file, split_of_scene
from ecas_mj.scenarios.embedded import get_scenario, load_scenario_file
from ecas_mj.sim.crowd import Crowd, ReplayCrowd, ScenarioCrowd
from ecas_mj.sim.replay import PedestrianReplay
from ecas_mj.types import SPEED_LIMIT


@dataclass(frozen=True)
class ScenarioSpec:
    """Which scene the scooter rides through: an embedded scenario, a scenario file, or an ETH/UCY window."""

    name: str | None = "crossing"  # embedded scenario ("parallel", "crossing"); None with file or scene
    file: str | None = None  # a scenario JSON file (README "Scenario files")
    scene: str | None = None  # ETH/UCY scene file name or split alias (replayed pedestrians)
    t0: float = 0.0  # s of real time after the scene file's first frame (replay only)
    start: tuple[float, float] | None = None  # m, world frame; replay: required; else overrides the scenario's
    goal: tuple[float, float] | None = None  # m, world frame; as start
    speed: float | None = None  # m/s, reference speed; None = the scenario's (replay: 3.0)
    start_speed: float | None = None  # m/s, the scooter rides in at this speed; None = the reference
    # speed (a rolling start, as a rider entering the scene); 0 = from rest, a foot on the ground
    data_dir: str | None = None  # ETH/UCY directory (default $ECAS_MJ_DATA)
    walk_in_s: float = 3.0  # s, replay: a pedestrian whose track starts in the window walks in at least this
    # long beforehand at their first velocity, and from at least 20 m away (sim.crowd.ReplayCrowd: standing
    # ones are there from the start), instead of appearing out of nothing; 0: they appear

    def __post_init__(self) -> None:
        def number(v):
            return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)

        if not number(self.t0) or self.t0 < 0:
            raise ValueError(f"scenario.t0 must be >= 0 s (seconds after the scene file's first frame), got {self.t0!r}")
        if self.speed is not None and not (number(self.speed) and 0 < self.speed <= SPEED_LIMIT + 1e-9):
            raise ValueError(f"scenario.speed must be in (0, {SPEED_LIMIT:.2f}] m/s (20 km/h), got {self.speed!r}")
        if self.start_speed is not None and not (number(self.start_speed) and 0 <= self.start_speed <= SPEED_LIMIT + 1e-9):
            raise ValueError(f"scenario.start_speed must be in [0, {SPEED_LIMIT:.2f}] m/s (0: from rest), "
                             f"got {self.start_speed!r}")
        if not number(self.walk_in_s) or self.walk_in_s < 0:
            raise ValueError(f"scenario.walk_in_s must be >= 0 s, got {self.walk_in_s!r}")
        for what in ("start", "goal"):
            q = getattr(self, what)
            if q is not None and (len(q) != 2 or not all(number(v) for v in q)):
                raise ValueError(f"scenario.{what} must be two finite numbers X,Y in metres, got {q!r}")

    def label(self) -> str:
        if self.scene is not None:
            return f"{self.scene}@{self.t0:g}s"
        if self.file is not None:
            return Path(self.file).stem
        return str(self.name)


REPLAY_SPEED = 3.0  # m/s, default reference speed through a replayed scene
START_CLEARANCE = 1.0  # m, a start closer than this to a pedestrian's centre at t0 is refused
LEAD = 2.8  # s of replay before the run starts, so that perception has a full history at t = 0


def default_time_limit(start: np.ndarray, goal: np.ndarray, speed: float) -> float:
    """s, a run's time limit unless set: 2.5 x the straight-line time at the reference speed + 10 s."""
    return 2.5 * float(np.hypot(*(np.asarray(goal, float) - np.asarray(start, float)))) / speed + 10.0


@dataclass(frozen=True, eq=False)
class Setup:
    """A ride, resolved: area, start, goal, speed and the pedestrians."""

    label: str
    bounds: np.ndarray  # (K, 2) m, convex drivable polygon
    start: np.ndarray  # (2,) m
    goal: np.ndarray  # (2,) m
    speed: float  # m/s, reference speed
    crowd: Crowd
    test_split: str | None = None  # the split whose test scene this is (replays), for the predictor


def build_setup(spec: ScenarioSpec) -> Setup:
    """Resolve a ScenarioSpec; refuses a start or goal outside the area, or a start on a pedestrian."""
    if spec.scene is not None:
        return _replay_setup(spec)
    if spec.file is not None:
        scenario = load_scenario_file(spec.file)
    else:
        scenario = get_scenario(spec.name or "crossing")
    start = np.asarray(spec.start if spec.start is not None else scenario.start, float)
    goal = np.asarray(spec.goal if spec.goal is not None else scenario.goal, float)
    speed = float(spec.speed if spec.speed is not None else scenario.speed)
    _check_points(scenario.bounds, start, goal, spec.label())
    crowd = ScenarioCrowd(scenario)
    _check_start_clear(crowd, start, spec.label())
    return Setup(spec.label(), np.asarray(scenario.bounds, float), start, goal, speed, crowd, None)


def _replay_setup(spec: ScenarioSpec) -> Setup:
    name = canonical_scene(spec.scene)
    if spec.start is None or spec.goal is None:
        raise ValueError(f"--scene {spec.scene}: a replay needs --start X,Y and --goal X,Y (world frame, m); "
                         f"the drivable area of {name} is x {SCENE_AREAS[name][0]}..{SCENE_AREAS[name][2]}, "
                         f"y {SCENE_AREAS[name][1]}..{SCENE_AREAS[name][3]}")
    start, goal = np.asarray(spec.start, float), np.asarray(spec.goal, float)
    bounds = geometry.box(SCENE_AREAS[name])
    _check_points(bounds, start, goal, spec.label())
    speed = float(spec.speed if spec.speed is not None else REPLAY_SPEED)
    lead = min(LEAD, spec.t0)
    horizon = default_time_limit(start, goal, speed) + 6.0  # s of replay after the start
    tracks = read_scene_file(scene_file(name, "all", spec.data_dir))
    recorded = (tracks.n_steps - 1) * scene_dt(name, real_time=True)  # s of the whole recording
    if spec.t0 >= recorded:
        raise ValueError(f"{spec.label()}: t0 {spec.t0:g} s is past the end of {name}'s recording ({recorded:.1f} s)")
    replay = PedestrianReplay(tracks, scene_dt(name, real_time=True), spec.t0 - lead, lead + horizon)
    crowd = ReplayCrowd(replay, lead=lead, walk_in=spec.walk_in_s)
    _check_start_clear(crowd, start, spec.label())
    return Setup(spec.label(), bounds, start, goal, speed, crowd, split_of_scene(name))


def _check_points(bounds: np.ndarray, start: np.ndarray, goal: np.ndarray, label: str) -> None:
    for what, q in (("start", start), ("goal", goal)):
        if q.shape != (2,) or not np.isfinite(q).all():
            raise ValueError(f"{label}: {what} must be two finite numbers X,Y in metres, got {q.tolist()}")
        if not geometry.inside_polygon(q, bounds):
            lo, hi = bounds.min(axis=0), bounds.max(axis=0)
            raise ValueError(f"{label}: {what} {q.round(2).tolist()} m is outside the drivable area "
                             f"(x {lo[0]:.1f}..{hi[0]:.1f}, y {lo[1]:.1f}..{hi[1]:.1f} m)")
    if np.hypot(*(goal - start)) < 2.0:
        raise ValueError(f"{label}: start and goal are {np.hypot(*(goal - start)):.2f} m apart; need at least 2 m")


def _check_start_clear(crowd: Crowd, start: np.ndarray, label: str) -> None:
    ids, xy = crowd.observe(0.0)
    if len(ids):
        d = np.hypot(*(xy - start).T)
        if d.min() < START_CLEARANCE:
            raise ValueError(f"{label}: the start {start.round(2).tolist()} m is {d.min():.2f} m from pedestrian "
                             f"{int(ids[np.argmin(d)])} at t0 (need {START_CLEARANCE} m): choose another start or t0")
