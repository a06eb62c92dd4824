"""The loop's planning stage: from where the scooter is and the prediction, candidate paths, their choice
by the timed speed plan, and the tracker's reference (DESIGN.md "The flow of one run").

Every re-plan (``PlanningStage.step``):

    plan start    the rear axle, pulled inside the drivable area if it is outside
    candidates    the planner's path and its ``candidates`` lowest-energy alternatives (each run on to the
                  finish line, or to the goal point), the rest of the previous plan (hysteresis) and, with
                  the time-aware planner, lane shifts by ``lane_offsets_m`` (smooth sideways moves)
    rideable      each candidate as the scooter would ride it from its pose and present turn
                  (``planning.rideable``: bounded curvature and curvature rate)
    choice        ``choose_reference``: the candidate whose timed speed plan costs least (yield, wait,
                  go first); its reference is followed by the clock (``follow_clock``)

Speed modes other than "timed" ride the planner's path with a speed profile and choose nothing.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np

from ecas_mj import geometry
from ecas_mj.planning.base import PlanResult
from ecas_mj.planning.descent import APFConfig
from ecas_mj.planning.kinodynamic import KinodynamicConfig, KinodynamicPlanner, plan_result, ride_reference
from ecas_mj.planning.lanes import lane_shift_paths
from ecas_mj.planning.reference import ReferenceConfig, blend_heading, build_reference_plan, choose_reference
from ecas_mj.planning.registry import make_planner
from ecas_mj.planning.rideable import RideableConfig, rideable_paths
from ecas_mj.planning.social_force import SocialForceConfig
from ecas_mj.planning.speed import SpeedPlan
from ecas_mj.planning.temporal import TemporalConfig
from ecas_mj.types import EgoState, Reference

PLANNERS = ("temporal", "paper", "straight", "social-force", "kinodynamic")


def _run_reference() -> ReferenceConfig:
    return ReferenceConfig(speed_mode="timed", extend_m=3.0, stop_at_goal=False)


def _run_temporal() -> TemporalConfig:
    return TemporalConfig(offset_return=False)  # its sideways candidates may cross the finish line beside the goal


@dataclass(frozen=True)
class PlanningConfig:
    """The planner, its candidates, and how a path becomes the tracker's reference."""

    planner: str = "kinodynamic"  # "kinodynamic" (a beam search over the scooter's own accelerations and
    # curvature rates in space-time, ``planning.kinodynamic``: its ride is the reference, none of the fields below
    # but follow_clock and kinodynamic apply to it), "temporal" (time-aware APF with lane-shift candidates and a
    # speed plan), "paper" (the paper's APF), "straight", "social-force" (the scooter as an agent of
    # pysocialforce's social force model: a baseline)
    candidates: int = 4  # the planner's lowest-energy paths the speed plan chooses among (beside its own plan)
    lane_offsets_m: tuple[float, ...] = (-2.0, -1.0, 0.0, 1.0, 2.0)  # m, the time-aware planner's lane-shift
    # candidates (left positive)
    lane_ramp_min_m: float = 4.0  # m, a lane shift's ramp is max(this, lane_ramp_s x speed) long
    lane_ramp_s: float = 2.0  # s
    lane_margin_m: float = 0.9  # m, lane shifts keep this far from the area's edges (a foot put down must
    # not land on a kerb)
    rideable: bool = True  # judge and follow every candidate as the scooter would ride it (``rideable_limits``)
    # instead of as the planner drew it (then it leaves along the heading over heading_blend_m)
    heading_blend_m: float = 2.5  # m, without rideable paths: the candidates turn from the heading over this
    follow_clock: bool = True  # the tracker follows a timed plan by the clock where it lags (Reference.start_time)
    start_speed_floor_mps: float = 1.0  # m/s, the lowest speed a non-timed reference starts at: one that
    # starts at rest would ask a tracker that reads speed off the path to stay at rest
    paper: APFConfig = field(default_factory=APFConfig)  # the paper's planner
    temporal: TemporalConfig = field(default_factory=_run_temporal)  # the time-aware planner
    social_force: SocialForceConfig = field(default_factory=SocialForceConfig)  # the social-force baseline
    kinodynamic: KinodynamicConfig = field(default_factory=KinodynamicConfig)  # the kinodynamic search
    reference: ReferenceConfig = field(default_factory=_run_reference)  # path -> reference; its speed_mode:
    # "timed" (a speed plan over time: yield, wait, go first), "proximity" (slow where near), "constant";
    # its speed_plan: the timed speed plan; extend_m: the reference runs on this far past the goal
    rideable_limits: RideableConfig = field(default_factory=RideableConfig)

    def __post_init__(self) -> None:
        if self.planner not in PLANNERS:
            raise ValueError(f"planning.planner must be one of {PLANNERS}, got {self.planner!r}")
        if isinstance(self.candidates, bool) or not isinstance(self.candidates, int) or self.candidates < 0:
            raise ValueError(f"planning.candidates must be an integer >= 0, got {self.candidates!r}")

    def planner_config(self):
        """The chosen planner's own section (None: the straight line has none)."""
        return {"paper": self.paper, "temporal": self.temporal, "social-force": self.social_force,
                "kinodynamic": self.kinodynamic}.get(self.planner)

    def with_prediction_dt(self, dt: float) -> "PlanningConfig":
        """A copy whose prediction time steps are ``dt`` s (the run's perception_dt)."""
        ref = self.reference
        return dataclasses.replace(
            self, paper=dataclasses.replace(self.paper, prediction_dt_s=dt),
            temporal=dataclasses.replace(self.temporal, prediction_dt_s=dt),
            social_force=dataclasses.replace(self.social_force, prediction_dt_s=dt),
            kinodynamic=dataclasses.replace(self.kinodynamic, prediction_dt_s=dt),
            reference=dataclasses.replace(ref, prediction_dt_s=dt,
                                          speed_plan=dataclasses.replace(ref.speed_plan, prediction_dt_s=dt)))


@dataclass(frozen=True, eq=False)
class Plan:
    """One re-plan's outcome."""

    reference: Reference | None  # what the tracker follows (None: no path of two points)
    path: np.ndarray  # (M, 2) m, the chosen path
    result: PlanResult  # the planner's own result
    speed_plan: SpeedPlan | None  # the timed speed plan of the chosen path (timed mode)
    kind: str  # which candidate was chosen: "planner", "previous", "lane" ("kinodynamic": that planner's ride)
    speed_ms: float = float("nan")  # ms, wall time of the candidates, their speed plans and the choice
    speed_cpu_ms: float = float("nan")  # ms, the same in CPU time (time.process_time)


class PlanningStage:
    """Built once per run from its geometry, stepped once per re-plan (module docstring)."""

    def __init__(self, config: PlanningConfig, start: np.ndarray, goal: np.ndarray, bounds: np.ndarray,
                 speed: float, goal_line: bool = True):
        self.config = config
        self.start, self.goal = np.asarray(start, float), np.asarray(goal, float)
        self.bounds = np.asarray(bounds, float)
        self.speed = float(speed)
        self.goal_line = goal_line
        self.axis = (self.goal - self.start) / max(float(np.hypot(*(self.goal - self.start))), 1e-9)
        self.search = None  # the kinodynamic planner (it keeps its last plan: the warm start)
        if config.planner == "kinodynamic":
            self.search = KinodynamicPlanner(config.kinodynamic, self.goal, self.axis, self.bounds)
        else:
            self.planner = make_planner(config.planner, config.planner_config())
        self.normals, self.offsets = geometry.halfplanes(geometry.convex_polygon(self.bounds))
        self.previous_path: np.ndarray | None = None  # the path the scooter follows (a candidate of the next plan)

    def step(self, ego: EgoState, prediction: np.ndarray, t: float, rng: np.random.Generator) -> Plan:
        cfg, goal = self.config, self.goal
        plan_start = self.plan_start(ego)
        if self.search is not None:
            return self.ride(ego, plan_start, prediction, t)
        result = self.planner(plan_start, goal, prediction, self.bounds, None, None, rng, speed=self.speed)
        path = result.path
        if result.reached_goal and np.hypot(*(path[-1] - goal)) > 1e-6:
            path = np.vstack([path, goal])
        if len(path) < 2:
            return Plan(None, path, result, None, "planner")
        v0 = max(ego.speed, 0.0)
        t_ref, cpu_ref = time.perf_counter(), time.process_time()
        if cfg.reference.speed_mode != "timed":
            reference, _ = build_reference_plan(path, self.speed, prediction, cfg.reference,
                                                start_speed=max(ego.speed, cfg.start_speed_floor_mps))
            return Plan(reference, path, result, None, "planner", (time.perf_counter() - t_ref) * 1e3,
                        (time.process_time() - cpu_ref) * 1e3)
        candidates, kinds = self.candidates(plan_start, path, result, ego)
        if cfg.rideable:  # as the scooter would ride them, from its pose and present turn
            candidates = rideable_paths(candidates, plan_start, ego.yaw, present_curvature(ego), cfg.rideable_limits,
                                        speed=v0)
        else:
            candidates = [blend_heading(c, ego.yaw, cfg.heading_blend_m) for c in candidates]
        reference, speed_plan, chosen = choose_reference(candidates, self.speed, prediction, cfg.reference,
                                                         start_speed=v0, bounds=self.bounds)
        self.previous_path = candidates[chosen]
        if cfg.follow_clock:
            reference = dataclasses.replace(reference, start_time=t)  # followed by the clock
        return Plan(reference, candidates[chosen], result, speed_plan, kinds[chosen], (time.perf_counter() - t_ref) * 1e3,
                    (time.process_time() - cpu_ref) * 1e3)

    def ride(self, ego: EgoState, plan_start: np.ndarray, prediction: np.ndarray, t: float) -> Plan:
        """The kinodynamic planner's plan: its ride is the reference (no candidates, no speed plan: its time is the
        path's)."""
        kcfg = self.config.kinodynamic
        ride, info = self.search.plan(plan_start, ego.yaw, ego.speed, present_curvature(ego), prediction, self.speed, t)
        reference = ride_reference(ride, kcfg.spacing_m, kcfg.extend_m)
        if self.config.follow_clock:
            reference = dataclasses.replace(reference, start_time=t)
        crossed = bool(((np.column_stack([ride.x, ride.y]) - self.goal) @ self.axis >= 0).any())
        return Plan(reference, reference.xy, plan_result(ride, info, crossed), None, "kinodynamic")

    def candidates(self, plan_start: np.ndarray, path: np.ndarray, result: PlanResult,
                   ego: EgoState) -> tuple[list[np.ndarray], list[str]]:
        """The paths the speed plan chooses among and what each is (choose_reference drops repeats)."""
        cfg = self.config
        end = self._to_line if self.goal_line else self._to_goal
        candidates = [path] + [end(c) for c in result.info.get("candidates", [path])[:cfg.candidates]]
        kinds = ["planner"] * len(candidates)
        if self.previous_path is not None:
            candidates.append(remaining(self.previous_path, plan_start))
            kinds.append("previous")
        if cfg.planner == "temporal":  # and smooth sideways moves the scooter can lean through
            ramp = max(cfg.lane_ramp_min_m, cfg.lane_ramp_s * ego.speed)
            lanes = lane_shift_paths(plan_start, self.start, self.goal, cfg.lane_offsets_m, ramp, self.bounds,
                                     margin_m=cfg.lane_margin_m)
            candidates += lanes
            kinds += ["lane"] * len(lanes)
        return candidates, kinds

    def plan_start(self, ego: EgoState) -> np.ndarray:
        """Where the new plan starts: the rear axle, pulled inside the drivable area if it is outside."""
        q = ego.position()
        if (geometry.edge_distances(q, self.normals, self.offsets) < 0.05).any():
            q = geometry.project_inside(q, self.normals, self.offsets, 0.05)
        return q

    def _to_goal(self, path: np.ndarray) -> np.ndarray:
        """The path, ending on the goal (a straight last leg where it stopped short)."""
        path = np.asarray(path, float)
        return path if np.hypot(*(path[-1] - self.goal)) <= 1e-6 else np.vstack([path, self.goal])

    def _to_line(self, path: np.ndarray) -> np.ndarray:
        """The path, reaching the finish line through the goal (straight ahead to it where it ends short)."""
        path = np.asarray(path, float)
        short = float((self.goal - path[-1]) @ self.axis)
        return path if short <= 1e-6 else np.vstack([path, path[-1] + short * self.axis])


def remaining(path: np.ndarray, start: np.ndarray) -> np.ndarray:
    """What is left of ``path`` from its point nearest to ``start``, starting at ``start``."""
    i = int(np.argmin(np.hypot(*(path - start).T)))
    rest = path[i + 1:]
    return np.vstack([start, rest]) if len(rest) else np.vstack([start, path[-1:]])


def present_curvature(ego: EgoState) -> float:
    """1/m, the curvature the scooter is turning on (yaw rate over speed; 0 near rest, where it is not
    defined and a new plan may start any way)."""
    return ego.yaw_rate / ego.speed if ego.speed > 0.5 else 0.0

