"""The configuration of one closed-loop run: ``RunConfig``, whose sections are the stages' own frozen
dataclasses; one override syntax (``section.field=value``); JSON that round-trips.

Each stage's configuration lives beside the code that reads it (``planning.speed.SpeedPlanConfig``,
``control.mpc.MPCConfig``, ...); this module only composes them, adds the few settings that belong to
the episode itself, and reads and writes them. ``docs/config.md`` lists every field with its unit and
meaning (``python scripts/config_doc.py`` writes it; a test fails when it is stale).

Fields whose value a run derives from another section (the prediction's time step is
``rates.perception_dt``, MuJoCo's timestep is ``rates.physics_dt``) are listed in ``DERIVED``: an
override of one of them is refused with the field to set instead.
"""

from __future__ import annotations

import ast
import dataclasses
import json
import types as _pytypes
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ecas_mj.control.emergency import EmergencyConfig
from ecas_mj.control.mpc import MPCConfig
from ecas_mj.control.pure_pursuit import PurePursuitConfig
from ecas_mj.control.stanley import StanleyConfig
from ecas_mj.perception import PerceptionConfig
from ecas_mj.planning.candidates import PlanningConfig
from ecas_mj.data import DT
from ecas_mj.faults import FaultConfig
from ecas_mj.scenarios import ScenarioSpec
from ecas_mj.sim.render import RenderConfig
from ecas_mj.sim.rider import LowLevelConfig
from ecas_mj.sim.world import WorldConfig
from ecas_mj.sim.reactive import ReactiveConfig
from ecas_mj.sim.yielding import YieldConfig

PREDICTORS = ("sr-lstm", "lstm", "cv", "cv-avg2", "oracle")
TRACKERS = ("mpc", "pure-pursuit", "stanley")
CROWDS = ("replay", "orca", "social-force", "yielding")


@dataclass(frozen=True)
class RatesConfig:
    """Rates of the loop's stages, all in seconds (DESIGN.md "Rates and units")."""

    physics_dt: float = 0.002  # s, MuJoCo's timestep
    control_dt: float = 0.05  # s, the tracker's period (20 Hz)
    perception_dt: float = DT  # s, the data's rate: the step of the observed history and of the prediction
    replan_dt: float | None = None  # s, observe + predict + re-plan period; None = perception_dt. Shorter
    # (a divisor of perception_dt): the history is still sampled every perception_dt back from now
    pedestrian_dt: float = 0.01  # s, the mocap pedestrians are re-posed and contacts checked this often

    def __post_init__(self) -> None:
        for name in ("physics_dt", "control_dt", "perception_dt", "pedestrian_dt"):
            if not _number(getattr(self, name)) or not getattr(self, name) > 0:
                raise ValueError(f"rates.{name} must be a positive number of seconds, got {getattr(self, name)!r}")
        if self.replan_dt is not None:
            ratio = self.perception_dt / self.replan_dt if _number(self.replan_dt) and self.replan_dt > 0 else 0.0
            if not (ratio >= 1 and abs(ratio - round(ratio)) < 1e-9):
                raise ValueError(f"rates.replan_dt must divide perception_dt = {self.perception_dt} s "
                                 f"(e.g. {self.perception_dt / 2:g}), got {self.replan_dt!r}")

    @property
    def replan_period(self) -> float:
        """s between re-plans."""
        return self.perception_dt if self.replan_dt is None else self.replan_dt

    @property
    def replans_per_step(self) -> int:
        """Re-plans per data step (1 unless replan_dt is shorter)."""
        return max(1, int(round(self.perception_dt / self.replan_period)))

    def every(self, period_s: float) -> int:
        """Physics steps per ``period_s`` (at least 1)."""
        return max(1, int(round(period_s / self.physics_dt)))


@dataclass(frozen=True)
class PredictionConfig:
    """Which predictor forecasts the perceived pedestrians."""

    model: str = "sr-lstm"  # "sr-lstm", "lstm", "cv", "cv-avg2", or "oracle" (the true future of the replay)
    split: str | None = None  # weights trained on this split; None: the split whose test scene a replayed
    # scene is (it never saw those pedestrians), or zara1 for embedded scenarios
    oracle_horizon_s: float = 4.8  # s, how far ahead "oracle" sees (the prediction's 12 steps by default;
    # longer: a clairvoyant bound for planners with a longer horizon)

    def __post_init__(self) -> None:
        if self.model not in PREDICTORS:
            raise ValueError(f"prediction.model must be one of {PREDICTORS}, got {self.model!r}")
        if not _number(self.oracle_horizon_s) or not self.oracle_horizon_s > 0:
            raise ValueError(f"prediction.oracle_horizon_s must be a positive number of seconds, "
                             f"got {self.oracle_horizon_s!r}")


def _run_mpc() -> MPCConfig:
    return MPCConfig(jit=True)  # compiled once per machine (control/jit_cache.py; tests/test_jit_cache.py)


@dataclass(frozen=True)
class ControlConfig:
    """The tracker that follows the plan, and each tracker's settings."""

    tracker: str = "mpc"  # "mpc", "pure-pursuit", "stanley"
    mpc: MPCConfig = field(default_factory=_run_mpc)  # (a run's MPC is JIT-compiled: the same solves, 4x faster)
    pure_pursuit: PurePursuitConfig = field(default_factory=PurePursuitConfig)
    stanley: StanleyConfig = field(default_factory=StanleyConfig)
    emergency: EmergencyConfig = field(default_factory=EmergencyConfig)  # the brake after the tracker (AEB)

    def __post_init__(self) -> None:
        if self.tracker not in TRACKERS:
            raise ValueError(f"control.tracker must be one of {TRACKERS}, got {self.tracker!r}")

    def tracker_config(self):
        """The chosen tracker's own section."""
        return {"mpc": self.mpc, "pure-pursuit": self.pure_pursuit, "stanley": self.stanley}[self.tracker]


@dataclass(frozen=True)
class WorldSectionConfig:
    """The plant: the MuJoCo sidewalk world, the rider's low-level control, and how the pedestrians move."""

    crowd: str = "replay"  # "replay": they walk their recorded tracks as if the scooter were not there;
    # "orca": they follow their recording and go round the scooter, ORCA (pyrvo) keeping them off it and off
    # each other (``reactive`` below); "social-force": the same with pysocialforce's forces (bodies may
    # overlap); "yielding": the home-made rule, they step aside or wait (``yielding`` below)
    reactive: ReactiveConfig = field(default_factory=ReactiveConfig)
    yielding: YieldConfig = field(default_factory=YieldConfig)
    model: WorldConfig = field(default_factory=WorldConfig)  # (its physics_dt is rates.physics_dt)
    rider: LowLevelConfig = field(default_factory=LowLevelConfig)

    def __post_init__(self) -> None:
        if self.crowd not in CROWDS:
            raise ValueError(f"world.crowd must be one of {CROWDS}, got {self.crowd!r}")


@dataclass(frozen=True)
class EpisodeConfig:
    """When a run ends, and what counts in its records."""

    goal_mode: str = "line"  # "line": the goal is reached when the rear axle crosses the finish line through the
    # goal, across the start -> goal direction (the far end of a sidewalk); "point": within goal_radius of it
    goal_radius: float = 1.0  # m, a rear axle this close to the goal has reached it (both modes)
    time_limit: float | None = None  # s; None: 2.5 x the straight-line time at the reference speed + 10 s
    moving_speed: float = 0.3  # m/s, above this the scooter counts as moving (contact records)
    intrusion_distance: float = 0.5  # m, a body-to-body distance under this counts as an intrusion

    def __post_init__(self) -> None:
        if self.goal_mode not in ("line", "point"):
            raise ValueError(f"episode.goal_mode must be 'line' or 'point', got {self.goal_mode!r}")
        if self.time_limit is not None and (not _number(self.time_limit) or not self.time_limit > 0):
            raise ValueError(f"episode.time_limit must be None or a positive number of seconds, got {self.time_limit!r}")
        for name in ("goal_radius", "moving_speed", "intrusion_distance"):
            if not _number(getattr(self, name)) or getattr(self, name) < 0:
                raise ValueError(f"episode.{name} must be a number >= 0, got {getattr(self, name)!r}")


def _video_render() -> RenderConfig:
    return RenderConfig(width=480, height=360, fps=20.0, camera="follow+top")


@dataclass(frozen=True)
class VideoConfig:
    """The run's video.mp4."""

    enabled: bool = True  # write video.mp4 (the loop runs about twice as fast without)
    render: RenderConfig = field(default_factory=_video_render)  # each view's size, the frame rate, the cameras
    # ("follow": behind the rider, turning with it; "top": the whole area from above)


@dataclass(frozen=True)
class RunConfig:
    """Everything a run depends on; written as config.json beside its outputs."""

    scenario: ScenarioSpec = field(default_factory=ScenarioSpec)
    rates: RatesConfig = field(default_factory=RatesConfig)
    perception: PerceptionConfig = field(default_factory=PerceptionConfig)
    prediction: PredictionConfig = field(default_factory=PredictionConfig)
    planning: PlanningConfig = field(default_factory=PlanningConfig)
    control: ControlConfig = field(default_factory=ControlConfig)
    world: WorldSectionConfig = field(default_factory=WorldSectionConfig)
    episode: EpisodeConfig = field(default_factory=EpisodeConfig)
    video: VideoConfig = field(default_factory=VideoConfig)
    faults: FaultConfig = field(default_factory=FaultConfig)  # stage failures injected (benchmarks/faults.py), none by default
    seed: int = 0  # seeds the planner's perturbations and the perception's noise and misses

    def __post_init__(self) -> None:
        if isinstance(self.seed, bool) or not isinstance(self.seed, int):
            raise ValueError(f"seed must be an integer, got {self.seed!r}")

    def label(self) -> str:
        """The default run directory's name: scenario-predictor-planner-tracker, then what else differs from the
        defaults among the usual flags (seed, speeds, perception noise and misses, tracks, a reacting crowd)."""
        parts = [self.scenario.label().replace("@", "-"), self.prediction.model, self.planning.planner,
                 self.control.tracker]
        extras = (("seed", self.seed, 0), ("v", self.scenario.speed, None), ("v0", self.scenario.start_speed, None),
                  ("noise", self.perception.noise_std, 0.0), ("miss", self.perception.miss_prob, 0.0))
        parts += [f"{name}{value:g}" for name, value, default in extras if value != default]
        if self.perception.tracks.enabled:
            parts.append("tracks")
        if self.world.crowd != "replay":
            parts.append(self.world.crowd)
        return "-".join(parts)


# Fields a run sets from another one (override that one instead).
DERIVED = {
    "planning.paper.prediction_dt_s": "rates.perception_dt",
    "planning.temporal.prediction_dt_s": "rates.perception_dt",
    "planning.social_force.prediction_dt_s": "rates.perception_dt",
    "planning.kinodynamic.prediction_dt_s": "rates.perception_dt",
    "planning.reference.prediction_dt_s": "rates.perception_dt",
    "planning.reference.speed_plan.prediction_dt_s": "rates.perception_dt",
    "world.model.physics_dt": "rates.physics_dt",
}


def _number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


# --- JSON ------------------------------------------------------------------------------------
def to_dict(cfg: Any) -> dict:
    """A config as plain JSON values (tuples become lists)."""
    return json.loads(json.dumps(dataclasses.asdict(cfg)))


def _hints(cls) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _build(cls, values: Any, where: str):
    if not isinstance(values, dict):
        raise ValueError(f"{where}: expected an object of {cls.__name__}'s fields, got {type(values).__name__} {values!r}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(values) - set(fields))
    if unknown:
        raise ValueError(f"{where}: unknown field(s) {unknown}; expected some of {sorted(fields)}")
    hints = _hints(cls)
    kwargs = {}
    for name, value in values.items():
        kwargs[name] = _coerce(hints[name], value, f"{where}.{name}" if where else name)
    try:
        return cls(**kwargs)
    except TypeError as err:
        raise ValueError(f"{where or cls.__name__}: {err}") from None


def _coerce(hint: Any, value: Any, where: str) -> Any:
    """``value`` (plain JSON or a Python literal) as a value of the annotated type; ValueError otherwise."""
    if dataclasses.is_dataclass(hint):
        return value if isinstance(value, hint) else _build(hint, value, where)
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, _pytypes.UnionType):
        if value is None and type(None) in args:
            return None
        errors = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _coerce(arg, value, where)
            except ValueError as err:
                errors.append(str(err))
        raise ValueError(errors[0] if len(errors) == 1 else f"{where}: {value!r} fits none of {hint}")
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise ValueError(f"{where}: expected a tuple, e.g. (1.0, 2.0), got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(args[0], v, where) for v in value)
        if args and len(args) != len(value):
            raise ValueError(f"{where}: expected {len(args)} values, got {value!r}")
        return tuple(_coerce(a, v, where) for a, v in zip(args, value)) if args else tuple(value)
    if hint is bool:
        if not isinstance(value, bool):
            raise ValueError(f"{where}: expected True or False, got {value!r}")
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"{where}: expected an integer, got {value!r}")
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"{where}: expected a number, got {value!r}")
        return float(value)
    if hint is str:
        if not isinstance(value, str):
            raise ValueError(f"{where}: expected a string, got {value!r}")
        return value
    return value


def from_dict(values: dict, where: str = "") -> RunConfig:
    """The inverse of to_dict (a config.json read back); ValueError naming the first bad field."""
    return _build(RunConfig, values, where)


def load_config(path: str | Path) -> RunConfig:
    """A run's config.json (``ecas-mj run --config``)."""
    path = Path(path)
    try:
        values = json.loads(path.read_text())
    except FileNotFoundError:
        raise ValueError(f"{path}: no such file (expected a run's config.json)") from None
    except json.JSONDecodeError as err:
        raise ValueError(f"{path}:{err.lineno}: not valid JSON ({err.msg})") from None
    return from_dict(values, str(path))


# --- overrides: section.field=value -----------------------------------------------------------
def parse_assignments(items: list[str]) -> dict[str, Any]:
    """``["section.field=VALUE", ...]`` -> {dotted name: value}. VALUE is a Python literal; a bare word that
    is not one (``world.crowd=yielding``) is taken as a string. ValueError naming a bad item."""
    out: dict[str, Any] = {}
    for item in items:
        name, sep, text = item.partition("=")
        if not sep or not name.strip():
            raise ValueError(f"{item!r}: expected section.field=VALUE, e.g. planning.planner=paper")
        try:
            value = ast.literal_eval(text)
        except (ValueError, SyntaxError):
            if not text.strip() or not text.replace("-", "").replace("_", "").replace("+", "").isalnum():
                raise ValueError(f"{item!r}: {text!r} is not a value (a number, True/False, None, a word, "
                                 "a string in quotes, a tuple ...)") from None
            value = text
        out[name.strip()] = value
    return out


def with_overrides(cfg: RunConfig, overrides: dict[str, Any]) -> RunConfig:
    """A copy with dotted-path overrides, e.g. ``{"rates.control_dt": 0.1, "planning.planner": "paper"}``;
    ValueError naming the bad key (an unknown section or field, a value of the wrong type, a derived field)."""
    values = to_dict(cfg)
    for key, value in overrides.items():
        if key in DERIVED:
            raise ValueError(f"{key} is set from {DERIVED[key]} in a run: set that instead")
        node, cls = values, RunConfig
        parts = key.split(".")
        for depth, part in enumerate(parts):
            names = {f.name: f for f in dataclasses.fields(cls)}
            if part not in names:
                where = ".".join(parts[:depth]) or "the run"
                raise ValueError(f"{key}: {where} has no field {part!r}; fields: {', '.join(sorted(names))}")
            hint = _hints(cls)[part]
            if depth < len(parts) - 1:
                if not dataclasses.is_dataclass(hint):
                    raise ValueError(f"{key}: {'.'.join(parts[:depth + 1])} is a value, not a section")
                node, cls = node[part], hint
            else:
                if dataclasses.is_dataclass(hint):
                    raise ValueError(f"{key} is a section; set one of its fields, e.g. {key}."
                                     f"{dataclasses.fields(hint)[0].name}=...")
                node[part] = _coerce(hint, value, key)  # checked now, so the error names the key
                if isinstance(node[part], tuple):
                    node[part] = list(node[part])
    return from_dict(values)


def field_docs() -> list[tuple[str, str, str, str]]:
    """(dotted name, type, default, comment) of every field of RunConfig, sections first-level in order
    (what docs/config.md lists); the comment is the one after the field in its source file."""
    import inspect
    import re

    rows: list[tuple[str, str, str, str]] = []

    def comments(cls) -> dict[str, str]:
        out: dict[str, str] = {}
        for klass in reversed(cls.__mro__):
            if not dataclasses.is_dataclass(klass):
                continue
            try:
                lines = inspect.getsource(klass).splitlines()
            except (OSError, TypeError):
                continue
            current = None
            for line in lines:
                m = re.match(r"^    (\w+): [^=]+(?:=.*?)?(?:  # (.*))?$", line)
                if m and not line.strip().startswith("#"):
                    current = m.group(1)
                    out[current] = (m.group(2) or "").strip()
                elif current and re.match(r"^    # (?!---)", line):
                    out[current] = (out[current] + " " + line.strip()[2:]).strip()
                else:
                    current = None
        return out

    def walk(cls, prefix: str, instance) -> None:
        notes = comments(cls)
        hints = _hints(cls)
        for f in dataclasses.fields(cls):
            value = getattr(instance, f.name)
            name = f"{prefix}{f.name}"
            if dataclasses.is_dataclass(hints[f.name]):
                walk(hints[f.name], name + ".", value)
                continue
            note = notes.get(f.name, "")
            if name in DERIVED:
                note = f"(set from {DERIVED[name]} in a run) {note}".strip()
            type_name = getattr(hints[f.name], "__name__", str(hints[f.name])).replace("typing.", "")
            rows.append((name, type_name, repr(value), note))

    walk(RunConfig, "", RunConfig())
    return rows
