"""What a closed-loop run rides through: embedded scenarios, scenario files, ETH/UCY replay windows.

The drivable area of each ETH/UCY scene is a box in the data's world frame that covers where its
pedestrians walk: the 2nd to 98th percentiles of all annotated positions of the scene file,
rounded to 0.1 m (``scene_areas`` measures it; ``SCENE_AREAS`` holds the result so no data is
needed to know it). The scene maps of ``datasets/eth_ucy/scenes/`` use other frames (axes swapped
or mirrored, see its README) and cover only some scenes, so the trajectories are the reference.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ecas_mj.planning.base import SPEED_LIMIT
from ecas_mj.prediction.data import SPLIT_TEST_SCENES, canonical_scene
from ecas_mj.sim.crowd import Crowd, ReplayCrowd, ScenarioCrowd

# scene -> (xmin, ymin, xmax, ymax) [m], the 2nd-98th percentile box of its annotations
SCENE_AREAS = {
    "biwi_eth": (-3.9, 0.8, 13.3, 8.8),
    "biwi_hotel": (-1.7, -9.3, 3.8, 3.7),
    "crowds_zara01": (0.3, 2.6, 14.9, 8.1),
    "crowds_zara02": (0.1, 3.5, 14.9, 9.2),
    "crowds_zara03": (0.3, 2.0, 14.9, 9.0),
    "students001": (0.7, 0.6, 14.9, 13.2),
    "students003": (0.6, 1.1, 14.8, 13.0),
    "uni_examples": (0.5, 0.5, 14.9, 13.4),
}
REPLAY_SPEED = 3.0  # m/s, default reference speed through a replayed scene
START_CLEARANCE = 1.0  # m, a start closer than this to a pedestrian's centre at t0 is refused
LEAD = 2.8  # s of replay before the run starts, so that perception has a full history at t = 0
MAX_TRIES = 2000  # draws per scene before benchmark_windows gives up on finding per_scene windows (students003,
# with its standing pedestrians there from the start, needed 1000-1500 for 10 clear starts of seed 0)
END_MARGIN = 2.0  # m, benchmark windows start and finish this far inside the area's ends (the scooter
# is 1 m long past its rear axle, and rides in and out at speed)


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


def scene_areas(data_dir=None) -> dict[str, tuple[float, float, float, float]]:
    """Measure SCENE_AREAS from the data (kept for re-checking the table)."""
    from ecas_mj.prediction.data import SCENES, read_scene_file, scene_file

    out = {}
    for name in SCENES:
        pos = read_scene_file(scene_file(name, "all", data_dir)).positions.reshape(-1, 2)
        pos = pos[~np.isnan(pos[:, 0])]
        lo, hi = np.percentile(pos, 2, axis=0), np.percentile(pos, 98, axis=0)
        out[name] = tuple(float(round(v, 1)) for v in (lo[0], lo[1], hi[0], hi[1]))
    return out


def split_of_scene(scene: str) -> str | None:
    """The leave-one-out split whose test set holds ``scene`` (its models never saw it)."""
    name = canonical_scene(scene)
    for split, scenes in SPLIT_TEST_SCENES.items():
        if name in scenes:
            return split
    return None


def _box(area) -> np.ndarray:
    x0, y0, x1, y1 = area
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=float)


def _inside(q: np.ndarray, bounds: np.ndarray, margin: float = 0.0) -> bool:
    from ecas_mj.planning import potential

    normals, offsets = potential.halfplanes(potential.convex_polygon(bounds))
    return bool((potential.edge_distances(q, normals, offsets) >= margin).all())


def build_setup(spec: ScenarioSpec) -> Setup:
    """Resolve a ScenarioSpec; refuses a start or goal outside the area, or a start on a pedestrian."""
    if spec.scene is not None:
        return _replay_setup(spec)
    from ecas_mj.scenarios import get_scenario, load_scenario_file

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
    from ecas_mj.sim.replay import load_replay

    name = canonical_scene(spec.scene)
    if spec.start is None or spec.goal is None:
        raise ValueError(f"--scene {spec.scene}: a replay needs --start X,Y and --goal X,Y (world frame, m); "
                         f"the drivable area of {name} is x {SCENE_AREAS[name][0]}..{SCENE_AREAS[name][2]}, "
                         f"y {SCENE_AREAS[name][1]}..{SCENE_AREAS[name][3]}")
    start, goal = np.asarray(spec.start, float), np.asarray(spec.goal, float)
    bounds = _box(SCENE_AREAS[name])
    _check_points(bounds, start, goal, spec.label())
    speed = float(spec.speed if spec.speed is not None else REPLAY_SPEED)
    lead = min(LEAD, spec.t0)
    horizon = default_time_limit(start, goal, speed) + 6.0  # s of replay after the start
    replay = load_replay(name, t0=spec.t0 - lead, duration=lead + horizon, data_dir=spec.data_dir)
    recorded = (replay.tracks.n_steps - 1) * replay.dt  # s of the whole recording
    if spec.t0 >= recorded:
        raise ValueError(f"{spec.label()}: t0 {spec.t0:g} s is past the end of {name}'s recording ({recorded:.1f} s)")
    crowd = ReplayCrowd(replay, lead=lead, walk_in=spec.walk_in_s)
    _check_start_clear(crowd, start, spec.label())
    return Setup(spec.label(), bounds, start, goal, speed, crowd, split_of_scene(name))


def _check_points(bounds: np.ndarray, start: np.ndarray, goal: np.ndarray, label: str) -> None:
    for what, q in (("start", start), ("goal", goal)):
        if q.shape != (2,) or not np.isfinite(q).all():
            raise ValueError(f"{label}: {what} must be two finite numbers X,Y in metres, got {q.tolist()}")
        if not _inside(q, bounds):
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


# --- the benchmark's replay windows ---------------------------------------------------------
BENCH_SCENES = ("biwi_eth", "biwi_hotel", "crowds_zara01", "crowds_zara02", "students003")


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
                      min_separation_s: float = 8.0) -> list[ScenarioSpec]:
    """Replay windows spread over the five test scenes in which the straight ride from start to goal
    would pass within ``conflict_m`` of a pedestrian (so avoidance is needed), with a clear start.

    Start and goal lie on the long axis of the scene's area, END_MARGIN inside its ends, at a random
    lateral offset; t0 is drawn over the file. The start is clear: nobody within START_CLEARANCE +
    0.5 m at t0, and the straight ride's first conflict no sooner than ``react_s`` s after it (a
    scooter riding in at 3 m/s cannot avoid someone walking at it from 3 m: no window is
    decided before it begins). Windows of one scene start at least ``min_separation_s`` apart (no
    near-copies of one moment). Deterministic for a seed."""
    from ecas_mj.prediction.data import read_scene_file, scene_dt, scene_file
    from ecas_mj.sim.replay import PedestrianReplay

    rng = np.random.default_rng(seed)
    specs: list[ScenarioSpec] = []
    for name in BENCH_SCENES:
        tracks = read_scene_file(scene_file(name, "all", data_dir))
        dt = scene_dt(name, real_time=True)
        total = (tracks.n_steps - 1) * dt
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
            replay = PedestrianReplay(tracks, dt, t0 - LEAD, LEAD + 40.0)
            crowd = ReplayCrowd(replay, lead=LEAD, walk_in=ScenarioSpec.walk_in_s)
            ids, xy = crowd.observe(0.0)
            if len(ids) and np.hypot(*(xy - start).T).min() < START_CLEARANCE + 0.5:
                continue
            closest, first = straight_conflict(crowd, start, goal, speed, within_m=conflict_m)
            if closest >= conflict_m or first < react_s:
                continue
            specs.append(ScenarioSpec(name=None, scene=name, t0=t0, start=tuple(np.round(start, 2).tolist()),
                                      goal=tuple(np.round(goal, 2).tolist()), speed=speed, data_dir=data_dir))
            found += 1
            taken.append(t0)
    return specs
