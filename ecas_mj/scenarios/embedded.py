"""Planning scenarios: the paper's two embedded ones, JSON scenario files and random sidewalks.

A scenario is a convex drivable polygon, a start, a goal, a reference speed and pedestrians given
as timed tracks ``[t, x, y]`` (their positions over time, the planner's input in place of
predictions). The JSON file format is documented in the README ("Scenario files")::

    {"name": "...",                                   optional
     "bounds": {"x": [x0, x1], "y": [y0, y1]}         a straight sidewalk, or
               [[x, y], [x, y], [x, y], ...],         a convex polygon (>= 3 vertices)
     "start": [x, y], "goal": [x, y],                 m, inside the bounds
     "speed": 3.5,                                    m/s, reference speed, at most 20 km/h
     "pedestrians": [[[t, x, y], [t, x, y], ...], ...]}   s, m; >= 2 rows each, t increasing
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from ecas_mj import geometry
from ecas_mj.data import DT
from ecas_mj.types import SPEED_LIMIT, Scenario

FIELDS = ("name", "description", "bounds", "start", "goal", "speed", "pedestrians")


# ----------------------------------------------------------------------------------------------
# the JSON format


class _Where:
    """Where a value sits in a scenario file, for error messages: ``file: field 'a[2][1]'``."""

    def __init__(self, source: str, field: str = ""):
        self.source, self.field = source, field

    def __getitem__(self, key: object) -> "_Where":
        return _Where(self.source, f"{self.field}[{key}]")

    def dot(self, key: str) -> "_Where":
        return _Where(self.source, f"{self.field}.{key}" if self.field else key)

    def error(self, message: str) -> ValueError:
        return ValueError(f"{self.source}: field '{self.field}': {message}" if self.field else f"{self.source}: {message}")


def _number(value: Any, where: _Where) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise where.error(f"expected a finite number, got {value!r}")
    return float(value)


def _xy(value: Any, where: _Where) -> np.ndarray:
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise where.error(f"expected [x, y] in metres, got {value!r}")
    return np.array([_number(v, where[k]) for k, v in enumerate(value)])


def _bounds(value: Any, where: _Where) -> np.ndarray:
    if isinstance(value, dict):
        if set(value) != {"x", "y"}:
            raise where.error(f'a straight sidewalk is {{"x": [x0, x1], "y": [y0, y1]}}, got keys {sorted(value)}')
        lo_hi = []
        for axis in ("x", "y"):
            pair, at = value[axis], where.dot(axis)
            if not isinstance(pair, (list, tuple)) or len(pair) != 2:
                raise at.error(f"expected [min, max] in metres, got {pair!r}")
            lo, hi = (_number(v, at[k]) for k, v in enumerate(pair))
            if not lo < hi:
                raise at.error(f"expected min < max, got {pair!r}")
            lo_hi.append((lo, hi))
        (x0, x1), (y0, y1) = lo_hi
        return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
    if isinstance(value, (list, tuple)):
        poly = np.array([_xy(v, where[k]) for k, v in enumerate(value)]).reshape(-1, 2)
        try:
            return geometry.convex_polygon(poly, "bounds")
        except ValueError as err:
            raise where.error(str(err).removeprefix("bounds: ")) from None
    raise where.error(f'expected {{"x": [x0, x1], "y": [y0, y1]}} or a list of [x, y] vertices, got {type(value).__name__}')


def _track(value: Any, where: _Where) -> np.ndarray:
    if not isinstance(value, (list, tuple)) or len(value) < 2:
        raise where.error(f"expected a list of at least 2 [t, x, y] rows, got {value!r}"[:300])
    rows = []
    for k, row in enumerate(value):
        if not isinstance(row, (list, tuple)) or len(row) != 3:
            raise where[k].error(f"expected [t, x, y] (s, m, m), got {row!r}")
        rows.append([_number(v, where[k]) for v in row])
    track = np.array(rows)
    bad = np.nonzero(np.diff(track[:, 0]) <= 0)[0]
    if bad.size:
        k = int(bad[0]) + 1
        raise where[k].error(f"times must increase strictly, got t = {track[k, 0]} after {track[k - 1, 0]}")
    return track


def scenario_from_dict(data: Any, source: str = "scenario") -> Scenario:
    """Build and check a Scenario from the JSON format; errors name ``source`` (the file) and the field."""
    top = _Where(source)
    if not isinstance(data, dict):
        raise top.error(f"expected a JSON object with fields {list(FIELDS[2:])}, got {type(data).__name__}")
    unknown = sorted(set(data) - set(FIELDS))
    if unknown:
        raise top.error(f"unknown field {unknown[0]!r} (known: {', '.join(FIELDS)})")
    for name in ("bounds", "start", "goal", "speed", "pedestrians"):
        if name not in data:
            raise top.error(f"missing field {name!r}")
    bounds = _bounds(data["bounds"], top.dot("bounds"))
    normals, offsets = geometry.halfplanes(bounds)
    points = {}
    for name in ("start", "goal"):
        q = _xy(data[name], top.dot(name))
        if not geometry.inside(q, normals, offsets, -1e-9):
            raise top.dot(name).error(f"{q.tolist()} lies outside the bounds")
        points[name] = q
    speed = _number(data["speed"], top.dot("speed"))
    if not 0 < speed <= SPEED_LIMIT + 1e-9:
        raise top.dot("speed").error(f"{speed} m/s is not in (0, {SPEED_LIMIT:.3f}] (20 km/h)")
    peds = data["pedestrians"]
    if not isinstance(peds, list):
        raise top.dot("pedestrians").error(f"expected a list of tracks, got {type(peds).__name__}")
    tracks = tuple(_track(p, top.dot("pedestrians")[i]) for i, p in enumerate(peds))
    name = data.get("name", Path(source).stem if source.endswith(".json") else "scenario")
    if not isinstance(name, str):
        raise top.dot("name").error(f"expected a string, got {name!r}")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise top.dot("description").error("expected a string")
    return Scenario(name=name, bounds=bounds, start=points["start"], goal=points["goal"], speed=speed,
                    pedestrians=tracks, description=description)


def load_scenario_file(path: str | Path) -> Scenario:
    """Read a JSON scenario file (README, "Scenario files"); ValueError naming the file and the field."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"scenario file {path} does not exist")
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise ValueError(f"{path}:{err.lineno}:{err.colno}: not valid JSON: {err.msg}") from None
    return scenario_from_dict(data, str(path))


def save_scenario_file(scenario: Scenario, path: str | Path) -> None:
    Path(path).write_text(json.dumps(scenario.to_dict(), indent=1) + "\n")


# ----------------------------------------------------------------------------------------------
# the paper's two scenarios (section 4.2), embedded

SIDEWALK_LENGTH = 24.0  # m, the embedded scenarios' sidewalk (x from 0)
SIDEWALK_WIDTH = 8.0  # m (y from 0): a wide campus sidewalk
TRACK_DURATION = 4.8  # s, "trajectories for around 4 secs": 12 prediction steps of 0.4 s
EMBEDDED_START = (2.0, 4.0)  # m
EMBEDDED_GOAL = (22.0, 4.0)  # m, 20 m straight ahead
EMBEDDED_SPEED = 4.5  # m/s (16 km/h): the straight ride takes 4.4 s, inside the tracks' 4.8 s


def _straight_walk(start: tuple[float, float], speed: float, heading_deg: float, t0: float = 0.0,
                   duration: float = TRACK_DURATION, dt: float = DT) -> np.ndarray:
    """(T, 3) [t, x, y]: a walk from ``start`` m at ``speed`` m/s along ``heading_deg`` (from +x)."""
    t = t0 + dt * np.arange(int(round(duration / dt)) + 1)
    h = math.radians(heading_deg)
    return np.column_stack([t, start[0] + speed * math.cos(h) * (t - t0), start[1] + speed * math.sin(h) * (t - t0)])


def _sidewalk(length: float = SIDEWALK_LENGTH, width: float = SIDEWALK_WIDTH) -> np.ndarray:
    return np.array([[0.0, 0.0], [length, 0.0], [length, width], [0.0, width]])


def _embedded(name: str, description: str, walkers: list[tuple[tuple[float, float], float, float]]) -> Scenario:
    peds = tuple(_straight_walk(p, v, h) for p, v, h in walkers)
    return Scenario(name=name, bounds=_sidewalk(), start=np.array(EMBEDDED_START), goal=np.array(EMBEDDED_GOAL),
                    speed=EMBEDDED_SPEED, pedestrians=peds, description=description)


def parallel_scenario() -> Scenario:
    """The paper's "parallel moving": 6 pedestrians walking along the sidewalk, both ways.

    Speeds are the paper's averages (2.79, 0.52, 0.71, 1.97, 1.67, 1.55 m/s); positions and
    headings are ours: two walk on the scooter's line (the straight ride meets both), the others
    in the side lanes, one of them running towards the scooter.
    """
    return _embedded("parallel", "the paper's parallel moving scenario: 6 pedestrians walking along the sidewalk", [
        # (start x, start y) m, speed m/s, heading deg (0 = the scooter's direction)
        ((21.0, 6.6), 2.79, 180.0),  # 1: runs towards the scooter in the left lane
        ((8.0, 3.7), 0.52, 2.0),  # 2: slow, ahead on the scooter's line, same way
        ((17.0, 3.6), 0.71, 181.0),  # 3: towards the scooter on its line
        ((4.0, 1.4), 1.97, 2.0),  # 4: fast, same way, right lane (overtaken late)
        ((20.0, 1.6), 1.67, 179.0),  # 5: towards the scooter, right lane
        ((11.0, 7.0), 1.55, 0.0),  # 6: same way along the left edge
    ])


def crossing_scenario() -> Scenario:
    """The paper's "crossing moving": 10 pedestrians crossing the sidewalk at the paper's speeds
    (0.72, 0.73, 0.45, 0.90, 0.17, 0.27, 1.35, 0.19, 0.46, 0.54 m/s); positions and headings are
    ours: the crossers' trails stagger across the way, and the straight ride runs into them."""
    return _embedded("crossing", "the paper's crossing moving scenario: 10 pedestrians crossing the sidewalk", [
        # (start x, start y) m, speed m/s, heading deg (90 = crossing to the left of the scooter)
        ((5.0, 8.0), 0.72, 272.0),  # 1: comes down from the left edge
        ((9.0, -1.0), 0.73, 88.0),  # 2: comes up from the right edge
        ((12.5, 8.0), 0.45, 268.0),  # 3
        ((15.5, -1.2), 0.90, 91.0),  # 4
        ((12.0, 4.2), 0.17, 80.0),  # 5: nearly standing on the scooter's line
        ((17.5, 5.3), 0.27, 265.0),  # 6: slowly onto the line
        ((19.5, 11.0), 1.35, 268.0),  # 7: fastest, crosses from far off on the left
        ((19.5, 1.3), 0.19, 75.0),  # 8: nearly standing, right side
        ((21.5, -0.5), 0.46, 95.0),  # 9
        ((15.5, 8.6), 0.54, 272.0),  # 10
    ])


EMBEDDED = {"parallel": parallel_scenario, "crossing": crossing_scenario}


def scenario_names() -> list[str]:
    return list(EMBEDDED)


def get_scenario(name: str) -> Scenario:
    """An embedded scenario by name ('parallel', 'crossing')."""
    if name not in EMBEDDED:
        raise ValueError(f"unknown scenario {name!r}; embedded ones: {scenario_names()} (or give a JSON file)")
    return EMBEDDED[name]()


# ----------------------------------------------------------------------------------------------
# random sidewalks (the planning benchmark)


def random_sidewalk(rng: np.random.Generator, length: float = 30.0, width: float = 6.0,
                    n_pedestrians: tuple[int, int] = (5, 15), walk_speed: tuple[float, float] = (0.5, 1.8),
                    ride_speed: tuple[float, float] = (3.0, 5.0), turn_rate_sd: float = 0.1) -> Scenario:
    """A seeded random straight sidewalk with walking pedestrians on the scooter's way.

    ``length`` x ``width`` m; start and goal 1.5 m in from the two ends at random lateral
    positions; the reference speed uniform in ``ride_speed`` m/s; 5-15 pedestrians at
    ``walk_speed`` m/s with mixed headings (a third along the sidewalk either way, a third across
    it, a third any direction), each turning gently at a constant rate (normal, ``turn_rate_sd``
    rad/s), placed to meet the straight ride: each passes within about a metre of the straight
    line near the time the scooter would get there. Tracks are sampled every 0.4 s and last the
    straight ride plus 6 s, so the ground truth covers any reasonable detour.
    """
    bounds = _sidewalk(length, width)
    start = np.array([1.5, rng.uniform(1.5, width - 1.5)])
    goal = np.array([length - 1.5, rng.uniform(1.5, width - 1.5)])
    speed = float(rng.uniform(*ride_speed))
    line = goal - start
    ride_time = float(np.hypot(*line)) / speed
    t = DT * np.arange(int(math.ceil((ride_time + 6.0) / DT)) + 1)
    tracks = []
    n = int(rng.integers(n_pedestrians[0], n_pedestrians[1] + 1))
    while len(tracks) < n:
        kind = rng.integers(3)
        if kind == 0:
            heading = rng.choice([0.0, math.pi]) + rng.normal(0.0, 0.2)
        elif kind == 1:
            heading = rng.choice([0.5 * math.pi, -0.5 * math.pi]) + rng.normal(0.0, 0.4)
        else:
            heading = rng.uniform(-math.pi, math.pi)
        v = rng.uniform(*walk_speed)
        omega = rng.normal(0.0, turn_rate_sd)
        f = rng.uniform(0.15, 0.9)
        meet = start + f * line + np.array([0.0, rng.normal(0.0, 0.8)])
        t_meet = f * ride_time + rng.normal(0.0, 0.5)
        # heading(t) = heading + omega (t - t_meet); position integrates it exactly (circular arc)
        psi = heading + omega * (t - t_meet)
        if abs(omega) > 1e-6:
            x = meet[0] + v / omega * (np.sin(psi) - math.sin(heading))
            y = meet[1] - v / omega * (np.cos(psi) - math.cos(heading))
        else:
            x = meet[0] + v * math.cos(heading) * (t - t_meet)
            y = meet[1] + v * math.sin(heading) * (t - t_meet)
        if math.hypot(x[0] - start[0], y[0] - start[1]) < 2.0:
            continue  # no one on top of the scooter at t = 0 (unavoidable); resample
        tracks.append(np.column_stack([t, x, y]))
    return Scenario(name="random-sidewalk", bounds=bounds, start=start, goal=goal, speed=speed,
                    pedestrians=tuple(tracks), description=f"random {length:g} m x {width:g} m sidewalk, {n} pedestrians")
