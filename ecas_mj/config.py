"""The configuration of one closed-loop run: frozen dataclasses under RunConfig, with overrides and JSON."""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ecas_mj.perception import TrackerConfig
from ecas_mj.scenarios import ScenarioSpec


@dataclass(frozen=True)
class RatesConfig:
    """Rates of the loop's stages, all in seconds (DESIGN.md "Rates and units")."""

    physics_dt: float = 0.002  # s, MuJoCo step
    control_dt: float = 0.05  # s, tracker period (20 Hz)
    perception_dt: float = 0.4  # s, the data's rate: the step of the observed history and the prediction
    replan_dt: float | None = None  # s, observe + predict + re-plan period; None = perception_dt. Shorter
    # (a divisor of perception_dt): the history is still sampled every perception_dt back from now

    def __post_init__(self) -> None:
        for name in ("physics_dt", "control_dt", "perception_dt", "pedestrian_dt"):
            if not getattr(self, name) > 0:
                raise ValueError(f"RatesConfig.{name} must be positive, got {getattr(self, name)}")
        if self.replan_dt is not None:
            ratio = self.perception_dt / self.replan_dt if self.replan_dt > 0 else 0.0
            if not (ratio >= 1 and abs(ratio - round(ratio)) < 1e-9):
                raise ValueError(f"RatesConfig.replan_dt must divide perception_dt = {self.perception_dt} s "
                                 f"(e.g. {self.perception_dt / 2:g}), got {self.replan_dt}")

    @property
    def replan_period(self) -> float:
        """s between re-plans."""
        return self.perception_dt if self.replan_dt is None else self.replan_dt

    @property
    def replans_per_step(self) -> int:
        """Re-plans per data step (1 unless replan_dt is shorter)."""
        return max(1, int(round(self.perception_dt / self.replan_period)))
    pedestrian_dt: float = 0.01  # s, mocap pedestrians are re-posed this often (100 Hz)


@dataclass(frozen=True)
class PerceptionConfig:
    """How the scooter perceives the pedestrians (perfect by default, as in the paper)."""

    noise_std: float = 0.0  # m, Gaussian noise on each observed coordinate
    miss_prob: float = 0.0  # probability that a pedestrian is not detected at one perception step
    range_m: float = 20.0  # m, pedestrians farther than this from the scooter are not perceived
    track: bool = False  # filter the detections per pedestrian (ecas_mj.perception.PedestrianTracker: a
    # constant-velocity Kalman filter) and keep a missed pedestrian, coasted, for up to track_coast_s; off:
    # the predictor reads the raw detections and forgets whoever was missed at that step
    track_coast_s: float = TrackerConfig.coast_s  # s
    track_accel_std: float = TrackerConfig.accel_std  # m/s^2, the filter's white-noise acceleration (its
    # measurement noise is noise_std: without noise a detection is taken as it is)

    def __post_init__(self) -> None:
        if not (self.noise_std >= 0 and 0 <= self.miss_prob < 1 and self.range_m > 0):
            raise ValueError(f"PerceptionConfig: noise_std >= 0, 0 <= miss_prob < 1 and range_m > 0 required, got "
                             f"{self.noise_std}, {self.miss_prob}, {self.range_m}")


@dataclass(frozen=True)
class YieldConfig:
    """Pedestrians that do not walk into the scooter (sim.yielding.YieldingCrowd; off: a pure replay).

    Each pedestrian keeps to their recorded walk, but where it would take them within ``gap_m`` (body to
    body) of where the scooter is now they step aside (across their path, up to ``max_sidestep_m``) and,
    where that does not clear it, wait (their clock slows to a stop at ``clock_rate_per_s``); once past,
    or once the way is clear, they go back onto their path and on at the recording's pace."""

    enabled: bool = False
    look_ahead_s: float = 0.6  # s of their own path ahead that a pedestrian checks against the scooter: walking
    # at 1.25 m/s at a standing scooter they come to rest 0.72 m from it (1.0 s: 1.22 m; 0.5 s: 0.60 m)
    gap_m: float = 0.3  # m, body-to-body distance to the scooter that a pedestrian will not walk into
    clock_rate_per_s: float = 2.0  # 1/s, how fast a clock goes from walking (1) to standing (0) and back:
    # 0.5 s to a stop, about 2.6 m/s^2 from 1.3 m/s
    sidestep_look_ahead_s: float = 2.0  # s of their path ahead that a pedestrian checks to step aside in time
    max_sidestep_m: float = 1.5  # m, how far off their path a pedestrian steps to pass the scooter (0: they only wait)
    sidestep_speed_mps: float = 0.6  # m/s, how fast they move across their path doing so (and back)
    scooter_radius_m: float = 0.35  # m, the scooter and rider as a capsule of this radius ...
    scooter_extent_m: tuple[float, float] = (-0.1, 1.0)  # m ... along the heading from the rear axle
    pedestrian_radius_m: float = 0.27  # m, a pedestrian's body (the mocap capsule)
    extra_slots: int = 24  # mocap bodies kept for pedestrians whose clock has fallen behind the replay's

    def __post_init__(self) -> None:
        for name in ("look_ahead_s", "sidestep_look_ahead_s", "sidestep_speed_mps", "clock_rate_per_s",
                     "scooter_radius_m", "pedestrian_radius_m"):
            if not getattr(self, name) > 0:
                raise ValueError(f"YieldConfig.{name} must be positive, got {getattr(self, name)}")
        if self.gap_m < 0 or self.extra_slots < 0 or self.max_sidestep_m < 0:
            raise ValueError(f"YieldConfig: gap_m, max_sidestep_m and extra_slots must be >= 0, got {self.gap_m}, "
                             f"{self.max_sidestep_m}, {self.extra_slots}")
        if len(self.scooter_extent_m) != 2 or not self.scooter_extent_m[0] < self.scooter_extent_m[1]:
            raise ValueError(f"YieldConfig.scooter_extent_m must be (rear, front) with rear < front, "
                             f"got {self.scooter_extent_m}")


@dataclass(frozen=True)
class VideoConfig:
    """The run's video."""

    enabled: bool = True
    width: int = 480  # px, of each view
    height: int = 360  # px
    fps: float = 20.0  # frames per second
    camera: str = "follow+top"  # views side by side ("follow": behind the rider, turning with it)


@dataclass(frozen=True)
class RunConfig:
    """Everything a run depends on; written as config.json beside its outputs."""

    scenario: ScenarioSpec = field(default_factory=ScenarioSpec)
    predictor: str = "sr-lstm"  # "sr-lstm", "lstm", "cv", "cv-avg2", "oracle"
    predictor_split: str | None = None  # weights of this split; None: the split whose test scene a
    # replayed scene is (never seen in training), or zara1 for embedded scenarios
    planner: str = "temporal"  # "paper", "temporal", "straight"
    speed_mode: str = "timed"  # how the speed along the plan reacts to the predicted pedestrians:
    # "timed" (a speed plan over time: yield, wait, go first), "proximity" (slow where near), "constant"
    controller: str = "mpc"  # "mpc", "pure-pursuit", "stanley"
    speed_plan_overrides: tuple = ()  # (field, value) pairs set on planning.speed.SpeedPlanConfig
    rideable: bool = True  # timed plans: judge and follow every candidate path as the scooter would ride
    # it (planning.rideable: bounded curvature and curvature rate) instead of as the planner drew it
    rideable_overrides: tuple = ()  # (field, value) pairs set on planning.rideable.RideableConfig
    hold_stops_below: float = 0.0  # m/s; > 0: where the timed plan keeps clear and is at rest 0.25 s ahead and
    # the scooter is slower than this, brake to rest and hold, whatever the tracker asks (0: the tracker alone).
    # The MPC creeps on at 0.1-0.7 m/s through a plan's wait. 1.5 on 200 tuning rides: SR-LSTM 174 -> 173 (1 won,
    # 2 lost), true future 183 -> 185 (3 won, 1 lost); holding forbidden plans' stops too: 174 / 181
    # (BENCHMARKS "Closed loop", 2026-12-17 late evening)
    cv_hypothesis: bool = False  # plan against constant velocity as well as the predictor: every pedestrian
    # twice, the planner and the speed plan keep clear of both (the MPC's keep-clear term sees the predictor's
    # only). 200 tuning rides: SR-LSTM 174 -> 178 successes (6 won, 2 lost); held-out seeds 8-9: 94 -> 92 (0 won,
    # 2 lost); the speed plan and the planner cost 1.5-2x (BENCHMARKS "Closed loop", late evening)
    spacetime_candidate: bool = False  # timed plans: one more candidate path from a joint search over where and
    # when (planning.spacetime: dynamic programming over (s, l, v) in time in the corridor to the finish line)
    spacetime_horizon_s: float = 6.0  # s, how far ahead that search plans
    spacetime_max_curvature: float = 0.0  # 1/m; > 0: that search turns no tighter (the heading a state on a
    # 7.5 deg grid, SpaceTimeConfig.max_curvature); 0: any heading from one 0.4 s stage to the next
    oracle_horizon_s: float = 4.8  # s, how far ahead the true future goes with predictor "oracle" (the
    # prediction's 12 steps by default; longer: a clairvoyant upper bound for the planners' horizons)
    tracker_overrides: tuple = ()  # (field, value) pairs set on the tracker's config, e.g. (("w_speed", 20.0),)
    keep_clear_weight: float = 0.0  # the MPC's pedestrian term in the loop (MPCConfig.w_pedestrian): between
    # re-plans it keeps the footprint 0.95 m from where the latest prediction puts the nearest pedestrians;
    # 0: it only tracks. Off: 3000 took the 197 tuning rides from 173 / 174 to 176 / 182 successes (SR-LSTM /
    # true future) but the 99 held-out rides not at all (82 / 86 both ways), and cost a quarter of the
    # real-time factor (slowest ride 0.9x -> 0.7x) with 2.5% of the solves past 40 ms (BENCHMARKS.md)
    keep_clear_slots: int = 3  # how many pedestrians, nearest the reference, that term counts (6: 176 / 181)
    solver_clock: str = "none"  # the MPC's solve deadline (MPCConfig.timeout, 40 ms): "none" = the
    # simulation waits for the solver, so a run does not depend on the machine's load (metrics report
    # solve_ms to show the deadline would hold); "cpu" = the solving thread's CPU time; "wall" = live
    seed: int = 0  # seeds the planner's perturbations and the perception noise
    rates: RatesConfig = field(default_factory=RatesConfig)
    perception: PerceptionConfig = field(default_factory=PerceptionConfig)
    video: VideoConfig = field(default_factory=VideoConfig)
    yielding: YieldConfig = field(default_factory=YieldConfig)  # pedestrians that do not walk into the
    # scooter (--set yielding.enabled=True); off: they replay their tracks as if it were not there. On the
    # benchmark's 52 rides the default then succeeds in 94% (92% replayed); with the speed plan trusting them
    # at rest (SpeedPlanConfig.standing_is_safe, hard_clearance_m 0.7, foot_clearance_m 0, hold_stops_below
    # 1.5): no contact in 52 + 102 held-out rides, 88% / 91% success, the rest time limits; 200 tuning rides:
    # 93% either way, 14 rides with a contact as planned, 4 trusting them (replayed: 87%, 26) (BENCHMARKS.md)
    goal_mode: str = "line"  # "line": the goal is reached when the rear axle crosses the finish line
    # through the goal, across the start -> goal direction (the far end of a sidewalk); "point": within
    # goal_radius of the goal
    goal_radius: float = 1.0  # m, the run succeeds when the rear axle is this close to the goal
    follow_clock: bool = True  # the tracker follows a timed plan by the clock where it lags (Reference.start_time)
    ride_through_m: float = 3.0  # m, the reference runs on this far past the goal (no stop on it)
    time_limit: float | None = None  # s; None: 2.5 x the straight-line time at the reference speed + 10 s
    moving_speed: float = 0.3  # m/s, above this the scooter counts as moving (collision records)
    intrusion_distance: float = 0.5  # m, body-to-body distance that counts as an intrusion

    def __post_init__(self) -> None:
        for name in ("spacetime_horizon_s", "oracle_horizon_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"RunConfig.{name} must be positive (seconds), got {getattr(self, name)}")
        if self.spacetime_max_curvature < 0:
            raise ValueError(f"RunConfig.spacetime_max_curvature must be >= 0 (1/m), got {self.spacetime_max_curvature}")


def to_dict(cfg: Any) -> dict:
    return json.loads(json.dumps(dataclasses.asdict(cfg)))


def _build(cls, values: dict, where: str):
    if not isinstance(values, dict):
        raise ValueError(f"{where}: expected an object, got {type(values).__name__}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = set(values) - set(fields)
    if unknown:
        raise ValueError(f"{where}: unknown field(s) {sorted(unknown)}; expected {sorted(fields)}")
    kwargs = {}
    for name, value in values.items():
        ftype = fields[name].type
        sub = {"ScenarioSpec": ScenarioSpec, "RatesConfig": RatesConfig, "PerceptionConfig": PerceptionConfig,
               "VideoConfig": VideoConfig, "YieldConfig": YieldConfig}.get(str(ftype))
        if sub is not None:
            value = _build(sub, value, f"{where}.{name}")
        elif isinstance(value, list):
            value = tuple(value)
        kwargs[name] = value
    return cls(**kwargs)


def from_dict(values: dict, where: str = "config") -> RunConfig:
    """The inverse of to_dict (a config.json read back)."""
    return _build(RunConfig, values, where)


def load_config(path: str | Path) -> RunConfig:
    path = Path(path)
    try:
        values = json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise ValueError(f"{path}:{err.lineno}: not valid JSON ({err.msg})") from None
    return from_dict(values, str(path))


def parse_assignments(items: list[str]) -> tuple[tuple[str, Any], ...]:
    """``["FIELD=VALUE", ...]`` (VALUE a Python literal) -> ((field, value), ...); ValueError naming a bad item."""
    import ast

    out = []
    for item in items:
        name, sep, text = item.partition("=")
        if not sep or not name:
            raise ValueError(f"{item!r}: expected FIELD=VALUE, e.g. keep_clear_weight=0")
        try:
            value = ast.literal_eval(text)
        except (ValueError, SyntaxError):
            raise ValueError(f"{item!r}: {text!r} is not a Python literal (a number, a string in quotes, "
                             "a tuple ...)") from None
        out.append((name, value))
    return tuple(out)


def with_overrides(cfg: RunConfig, overrides: dict[str, Any]) -> RunConfig:
    """A copy with dotted-path overrides, e.g. ``{"rates.control_dt": 0.1, "planner": "paper"}``."""
    values = to_dict(cfg)
    for key, value in overrides.items():
        node = values
        parts = key.split(".")
        for part in parts[:-1]:
            if part not in node or not isinstance(node[part], dict):
                raise ValueError(f"override {key!r}: no section {part!r}")
            node = node[part]
        if parts[-1] not in node:
            raise ValueError(f"override {key!r}: no field {parts[-1]!r}")
        node[parts[-1]] = value
    return from_dict(values, "overrides")
