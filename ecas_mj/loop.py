"""The closed loop: perceive, predict, plan, track and step the MuJoCo scooter among pedestrians.

Reads top to bottom as the pipeline does (DESIGN.md "The flow of one run"):

    every physics step (2 ms)       the low-level layer drives the actuators; mj_step
    every pedestrian step (10 ms)   the crowd's mocap bodies are re-posed; contacts are checked
    every control step (50 ms)      EgoState -> tracker.step(ego, reference) -> Command; a record
    every perception step (0.4 s)   observe [-> tracks] -> history (N, 8, 2) -> predictor -> (N, 12, 2)
      (or every replan_dt, shorter: the history still steps 0.4 s back from now)
                                    -> planner (from the scooter's position) -> candidate paths,
                                    each ridden (planning.rideable) -> speed plans -> Reference
    every video frame               the views with the prediction, the plan and the goal drawn in

The run ends when the scooter is within ``goal_radius`` of the goal (success unless it collided),
when it falls, or at the time limit. Pedestrians replay their tracks and never yield.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from ecas_mj.config import RunConfig
from ecas_mj.control.registry import load_tracker
from ecas_mj.sim.rider import LowLevelController
from ecas_mj.control.progress import project
from ecas_mj.planning import make_planner
from ecas_mj.planning.lanes import lane_shift_paths
from ecas_mj.planning.reference import ReferenceConfig, blend_heading, build_reference_plan, choose_reference
from ecas_mj.planning.rideable import RideableConfig, rideable_paths
from ecas_mj.data import OBS_LEN, PRED_LEN
from ecas_mj.scenarios import Setup, build_setup
from ecas_mj.sim.crowd import future_positions
from ecas_mj.sim.world import build_world
from ecas_mj.types import Command, EgoState

START_SPEED_FLOOR = 1.0  # m/s, lowest speed a "proximity" reference starts at (see run())
HEADING_BLEND_M = 2.5  # m, without rideable paths: the candidates leave along the scooter's heading over this length
PLANNER_CANDIDATES = 4  # the planner's lowest-energy paths the speed plan chooses among (and its own plan)
LANE_OFFSETS_M = (-2.0, -1.0, 0.0, 1.0, 2.0)  # m, the temporal planner's extra lane-shift candidates
LANE_RAMP_MIN_M, LANE_RAMP_S = 4.0, 2.0  # m and s: their ramp is max(4 m, 2 s x speed) long
LANE_MARGIN_M = 0.9  # m, they keep this far from the area's edges (a foot put down must not land on a kerb)
HOLD_LEAD_S = 0.25  # s, a stop of the timed plan this far ahead is held (about the braking lag)
HOLD_DECEL = 2.0  # m/s^2, the deceleration of a held stop


# --- what a run leaves behind ---------------------------------------------------------------
@dataclass
class Records:
    """Per control step, the scooter and the command (arrays once the run is over)."""

    t: list = field(default_factory=list)  # s
    x: list = field(default_factory=list)  # m, rear axle
    y: list = field(default_factory=list)
    yaw: list = field(default_factory=list)  # rad
    speed: list = field(default_factory=list)  # m/s
    roll: list = field(default_factory=list)  # rad
    steer: list = field(default_factory=list)  # rad, handlebar
    accel_cmd: list = field(default_factory=list)  # m/s^2
    steer_cmd: list = field(default_factory=list)  # rad
    cross_track: list = field(default_factory=list)  # m, distance to the active reference
    min_distance: list = field(default_factory=list)  # m, body to body, to the nearest pedestrian
    nearest_centre: list = field(default_factory=list)  # m, centre distance to the nearest pedestrian
    tracker_mode: list = field(default_factory=list)  # "ok" / "shifted" / "stop"


class Perception:
    """The observation buffer: perception frames {id: xy}, one per re-plan, ``every`` of them per data
    step; the history is the latest frame and every ``every``-th before it (OBS_LEN in all)."""

    def __init__(self, every: int = 1):
        self.every = int(every)
        self.frames: deque = deque(maxlen=(OBS_LEN - 1) * self.every + 1)

    def add(self, ids: np.ndarray, xy: np.ndarray) -> None:
        self.frames.append({int(i): p for i, p in zip(ids, xy)})

    def history(self, ids: np.ndarray) -> np.ndarray:
        """(len(ids), OBS_LEN, 2) [m] at the data's steps back from now, NaN where not observed."""
        out = np.full((len(ids), OBS_LEN, 2), np.nan)
        picked = list(self.frames)[::-1][::self.every][::-1]
        offset = OBS_LEN - len(picked)
        for k, frame in enumerate(picked):
            for row, pid in enumerate(ids):
                p = frame.get(int(pid))
                if p is not None:
                    out[row, offset + k] = p
        return out


@dataclass
class RunResult:
    config: RunConfig
    setup: Setup
    records: dict  # name -> np.ndarray, per control step
    contacts: list  # per contact event: {"t", "pedestrian", "speed", "moving", "kind"}
    perception: list  # per perception step: {"t", "ids", "history", "prediction", "path", ...} ("prediction":
    # N rows for the N ids, 2N with ``cv_hypothesis``: the predictor's, then constant velocity's)
    timings: dict  # stage -> list of ms
    outcome: str  # "goal", "fallen", "time limit", "left area"
    sim_time: float  # s
    wall_time: float  # s, the loop without video
    video_time: float  # s spent rendering and encoding
    kerb_contacts: list = field(default_factory=list)  # per contact event with a kerb: {"t", "speed_mps"}
    cpu_time: float = math.nan  # s, the process's CPU time in the loop without video (what load does not inflate)
    metrics: dict = field(default_factory=dict)


# --- geometry the metrics need --------------------------------------------------------------
class BodyDistance:
    """Closest distance between the scooter-plus-rider's geoms and each pedestrian's (mj_geomDistance)."""

    def __init__(self, world, candidate_radius: float = 3.0):
        m = world.model
        self.model, self.data = m, world.data
        self.scooter_geoms = world.scooter_collision_geom_ids
        self.ped_geoms = [world.pedestrian_geom_ids(i) for i in range(world.n_pedestrians)]
        self.ped_body = [int(m.body(f"ped_{i}").id) for i in range(world.n_pedestrians)]
        self.candidate_radius = candidate_radius
        self._fromto = np.zeros(6)

    def nearest(self, centre: np.ndarray, visible: np.ndarray) -> tuple[float, float]:
        """(body-to-body distance, centre distance) [m] to the nearest visible pedestrian (inf if none)."""
        if not visible.any():
            return math.inf, math.inf
        xpos = self.data.xpos
        ped_xy = np.array([xpos[b, :2] for b in self.ped_body])
        centre_d = np.where(visible, np.hypot(*(ped_xy - centre).T), np.inf)
        nearest_centre = float(centre_d.min())
        best = math.inf
        for i in np.nonzero(centre_d < self.candidate_radius)[0]:
            for g2 in self.ped_geoms[i]:
                for g1 in self.scooter_geoms:
                    d = mujoco.mj_geomDistance(self.model, self.data, int(g1), int(g2), best if best < 10 else 10.0, self._fromto)
                    best = min(best, d)
        if best == math.inf:  # nobody within the candidate radius: a lower bound from the centres
            best = nearest_centre - 1.0
        return best, nearest_centre


# --- the stages -------------------------------------------------------------------------------
def make_predictor(cfg: RunConfig, setup: Setup):
    """The predictor by name; ``oracle`` is handled by the loop (it reads the true future)."""
    if cfg.predictor == "oracle":
        return None
    from ecas_mj.prediction import load_predictor

    split = cfg.predictor_split or setup.test_split or "zara1"
    return load_predictor(cfg.predictor, split=split)


def run(cfg: RunConfig, out_dir: str | Path | None = None, progress: bool = False) -> RunResult:
    """One closed-loop run; writes its run directory when ``out_dir`` is given."""
    from ecas_mj.evaluation import compute_metrics, write_outputs

    setup = build_setup(cfg.scenario)
    rates = cfg.rates
    start, goal = np.asarray(setup.start, float), np.asarray(setup.goal, float)
    straight_time = float(np.hypot(*(goal - start))) / setup.speed
    time_limit = cfg.time_limit if cfg.time_limit is not None else 2.5 * straight_time + 10.0
    if cfg.yielding.enabled:  # pedestrians who wait rather than walk into the scooter
        from ecas_mj.sim.yielding import YieldingCrowd

        crowd = YieldingCrowd(setup.crowd, cfg.yielding, t_begin=-(OBS_LEN + 1) * rates.perception_dt,
                              t_end=time_limit + max(cfg.oracle_horizon_s, PRED_LEN * rates.perception_dt) + 2.0)
        setup = dataclasses.replace(setup, crowd=crowd)
    reacting = hasattr(setup.crowd, "react")
    rng = np.random.default_rng(cfg.seed)
    world = build_world(setup.bounds, setup.crowd.n_slots)
    low = LowLevelController()
    tracker = load_tracker(cfg.controller, config=_tracker_config(cfg), control_dt=rates.control_dt)
    predictor = make_predictor(cfg, setup)
    second_hypothesis = None  # cv_hypothesis: constant velocity beside a predictor that is not constant velocity
    if cfg.cv_hypothesis and predictor is not None and predictor.name != "cv":
        from ecas_mj.prediction.constant_velocity import ConstantVelocity

        second_hypothesis = ConstantVelocity()
    planner = make_planner(cfg.planner, _planner_config(cfg))
    joint_search = None  # spacetime_candidate: the joint (s, l, v) search and its configuration
    if cfg.spacetime_candidate and cfg.speed_mode == "timed" and cfg.goal_mode == "line":
        from ecas_mj.planning.spacetime import plan_spacetime  # (numba: compiled on first use)

        joint_search = (plan_spacetime, _spacetime_config(cfg))
    distance = BodyDistance(world)
    kerb_events: list = []
    on_kerb = False

    heading = math.atan2(goal[1] - start[1], goal[0] - start[0])
    axis = (goal - start) / max(float(np.hypot(*(goal - start))), 1e-9)  # start -> goal: the finish line's normal
    v_start = setup.speed if cfg.scenario.start_speed is None else float(cfg.scenario.start_speed)
    world.reset_scooter(start[0], start[1], heading, speed=v_start)
    from ecas_mj.planning.speed import SpeedPlanConfig

    speed_plan_cfg = SpeedPlanConfig(**{"prediction_dt_s": rates.perception_dt,
                                        **{str(k): (tuple(v) if isinstance(v, list) else v) for k, v in cfg.speed_plan_overrides}})
    ref_cfg = ReferenceConfig(speed_mode=cfg.speed_mode, extend_m=cfg.ride_through_m, speed_plan=speed_plan_cfg,
                              stop_at_goal=cfg.ride_through_m <= 0, prediction_dt_s=rates.perception_dt)
    rideable_cfg = RideableConfig(**{str(k): v for k, v in cfg.rideable_overrides})

    n_phys = int(round(time_limit / rates.physics_dt))
    every_ctrl = max(1, int(round(rates.control_dt / rates.physics_dt)))
    every_perc = max(1, int(round(rates.replan_period / rates.physics_dt)))
    every_ped = max(1, int(round(rates.pedestrian_dt / rates.physics_dt)))

    # the perception has been watching for OBS_LEN - 1 steps before the run starts (where the
    # crowd has data then: a replay does, an embedded scenario starts at 0)
    perception = Perception(every=rates.replans_per_step)
    ped_tracks = None  # perception.track: detections filtered per pedestrian, missed ones coasted
    if cfg.perception.track:
        from ecas_mj.perception import PedestrianTracker, TrackerConfig

        ped_tracks = PedestrianTracker(TrackerConfig(measurement_std=cfg.perception.noise_std,
                                                  accel_std=cfg.perception.track_accel_std,
                                                  coast_s=cfg.perception.track_coast_s))
    for k in range((OBS_LEN - 1) * rates.replans_per_step, 0, -1):
        ids, xy = _perceive(setup, cfg, -k * rates.replan_period, start, rng, ped_tracks)
        perception.add(ids, xy)

    renderer = video = None
    frames_every = None
    video_time = 0.0
    if out_dir is not None and cfg.video.enabled:
        from ecas_mj.evaluation import open_video

        renderer, video = open_video(world, cfg, Path(out_dir) / "video.mp4")
        frames_every = max(1, int(round(1.0 / cfg.video.fps / rates.physics_dt)))

    rec = Records()
    contacts: list = []
    touching: set = set()
    log: list = []
    timings = {"predict_ms": [], "plan_ms": [], "speed_ms": [], "solve_ms": [], "solve_cpu_ms": [], "control_ms": []}
    reference = None
    command = Command(accel=0.0, steer=0.0)
    overlay_state = {"prediction": np.zeros((0, PRED_LEN, 2)), "path": None}
    outcome = "time limit"
    visible = np.zeros(setup.crowd.n_slots, bool)
    previous_path = None  # the path the scooter follows (timed mode: a candidate of the next plan)
    timed_plan = None  # (run time it was made, SpeedPlan): the latest timed plan, whose stops are held

    wall0, cpu0 = time.perf_counter(), time.process_time()
    video_cpu = 0.0
    for k in range(n_phys):
        t = k * rates.physics_dt
        control_step, perception_step = k % every_ctrl == 0, k % every_perc == 0
        if control_step or perception_step:  # the scooter's state, read once: nothing moves it before mj_step
            ego = world.ego_state()
        if reacting and control_step:  # the pedestrians look where the scooter is
            setup.crowd.react(t, ego.x, ego.y, ego.yaw)
        if k % every_ped == 0:
            xy, yaw, visible = setup.crowd.poses(t)
            world.set_pedestrians(xy, yaw, visible)
            if reacting and frames_every is not None:  # (in the video) everyone keeps their colour
                world.set_pedestrian_colours(setup.crowd.slot_colours())
            if k == 0:  # pose their geoms now: the first distance sample comes before the first step
                mujoco.mj_kinematics(world.model, world.data)
        if perception_step:
            # perceive -> predict -> plan -> reference
            ids, obs = _perceive(setup, cfg, t, ego.position(), rng, ped_tracks)
            perception.add(ids, obs)
            history = perception.history(ids)
            t_pred = time.perf_counter()
            if len(ids) == 0:
                prediction = np.zeros((0, PRED_LEN, 2))
            elif predictor is None:  # oracle: the true future of what is perceived now
                steps = max(PRED_LEN, int(round(cfg.oracle_horizon_s / rates.perception_dt)))
                prediction = future_positions(setup.crowd, ids, t, steps, rates.perception_dt)
            else:
                prediction = predictor.predict(history)
            timings["predict_ms"].append((time.perf_counter() - t_pred) * 1e3)
            if hasattr(tracker, "set_pedestrians"):  # a tracker that keeps clear itself between re-plans
                tracker.set_pedestrians(obs, prediction, t, rates.perception_dt)
            if second_hypothesis is not None and len(ids):
                # a second hypothesis per pedestrian: the planner and the speed plan keep clear of both
                prediction = np.concatenate([prediction, second_hypothesis.predict(history)])
            plan_start = _plan_start(ego, setup)
            result = planner(plan_start, goal, prediction, setup.bounds, None, None, rng, speed=setup.speed)
            timings["plan_ms"].append(result.plan_time_ms)
            path = result.path
            if result.reached_goal and np.hypot(*(path[-1] - goal)) > 1e-6:
                path = np.vstack([path, goal])
            speed_plan = None
            chosen_kind = "planner"
            if len(path) >= 2:
                t_ref = time.perf_counter()
                if cfg.speed_mode == "timed":
                    # the speed plan starts from the measured speed (it may wait) and chooses among the
                    # planner's candidate paths and the rest of the previous plan (hysteresis)
                    # (choose_reference drops the ones that repeat another)
                    candidates = [path] + [_to_line(c, goal, axis) if cfg.goal_mode == "line" else _to_goal(c, goal)
                                           for c in result.info.get("candidates", [path])[:PLANNER_CANDIDATES]]
                    kinds = ["planner"] * len(candidates)  # what each candidate is, for the log
                    if previous_path is not None:
                        candidates.append(_remaining(previous_path, plan_start))
                        kinds.append("previous")
                    if joint_search is not None:  # where and when searched at once
                        search, search_cfg = joint_search
                        joint = search(plan_start, (goal, axis), prediction, max(ego.speed, 0.0), setup.speed,
                                       setup.bounds, speed_plan_cfg, search_cfg, heading0=_off_axis(ego.yaw, axis))
                        candidates.append(joint.path)
                        kinds.append("spacetime")
                    if cfg.planner == "temporal":  # and smooth sideways moves the scooter can lean through
                        ramp = max(LANE_RAMP_MIN_M, LANE_RAMP_S * ego.speed)
                        lanes = lane_shift_paths(plan_start, start, goal, LANE_OFFSETS_M, ramp, setup.bounds,
                                                 margin_m=LANE_MARGIN_M)
                        candidates += lanes
                        kinds += ["lane"] * len(lanes)
                    if cfg.rideable:  # as the scooter would ride them, from its pose and present turn
                        candidates = rideable_paths(candidates, plan_start, ego.yaw, _present_curvature(ego),
                                                    rideable_cfg, speed=max(ego.speed, 0.0))
                    else:
                        candidates = [blend_heading(c, ego.yaw, HEADING_BLEND_M) for c in candidates]
                    reference, speed_plan, chosen = choose_reference(candidates, setup.speed, prediction, ref_cfg,
                                                                     start_speed=max(ego.speed, 0.0), bounds=setup.bounds)
                    path = candidates[chosen]
                    chosen_kind = kinds[chosen]
                    previous_path = path
                    timed_plan = (t, speed_plan)
                    if cfg.follow_clock:
                        reference = dataclasses.replace(reference, start_time=t)  # followed by the clock
                else:
                    # never below walking pace: a reference that starts at rest would ask a tracker that
                    # reads speed off the path to stay at rest
                    reference, _ = build_reference_plan(path, setup.speed, prediction, ref_cfg,
                                                        start_speed=max(ego.speed, START_SPEED_FLOOR))
                timings["speed_ms"].append((time.perf_counter() - t_ref) * 1e3)
            log.append({"t": t, "ids": ids.tolist(), "history": history, "prediction": prediction,
                        "path": path, "reached_goal": bool(result.reached_goal), "escapes": int(result.escapes),
                        "speed_plan_clearance_m": None if speed_plan is None else speed_plan.min_clearance_m,
                        "speed_plan_forbidden": None if speed_plan is None else speed_plan.forbidden,
                        "speed_plan": speed_plan, "candidate": chosen_kind})
            overlay_state = {"prediction": prediction, "path": reference.xy if reference is not None else None}
        if control_step:
            t_ctl = time.perf_counter()
            command = tracker.step(ego, reference)
            if timed_plan is not None and cfg.hold_stops_below > 0:
                command = _hold_stop(command, ego, timed_plan, t, cfg.hold_stops_below)
            timings["control_ms"].append((time.perf_counter() - t_ctl) * 1e3)
            status = getattr(tracker, "status", None)
            if status is not None and np.isfinite(status.solve_ms):
                timings["solve_ms"].append(float(status.solve_ms))
                timings["solve_cpu_ms"].append(float(status.solve_cpu_ms))
            body_d, centre_d = distance.nearest(_scooter_centre(ego), visible)
            _record(rec, ego, command, reference, body_d, centre_d, status)
            if _at_goal(ego, goal, axis, cfg):
                outcome = "goal"
                break
            if world.fallen():
                outcome = "fallen"
                break
        low.apply(world, command)
        mujoco.mj_step(world.model, world.data)
        if k % every_ped == 0:
            now = set(world.pedestrian_contacts().tolist())
            for i in sorted(now - touching):  # a contact event starts
                v = world.ego_state().speed
                contacts.append({"t": t, "slot": int(i), "speed_mps": float(v), "moving": bool(abs(v) > cfg.moving_speed)})
            touching = now
            hit = world.kerb_contact()
            if hit and not on_kerb:
                kerb_events.append({"t": t, "speed_mps": float(world.ego_state().speed)})
            on_kerb = hit
        if frames_every is not None and k % frames_every == 0:
            t_vid, c_vid = time.perf_counter(), time.process_time()
            from ecas_mj.evaluation import render_frame

            video.add(render_frame(renderer, world, cfg, overlay_state, goal))
            video_time += time.perf_counter() - t_vid
            video_cpu += time.process_time() - c_vid
    wall = time.perf_counter() - wall0 - video_time
    cpu = time.process_time() - cpu0 - video_cpu
    if video is not None:
        t_vid = time.perf_counter()
        video.__exit__(None, None, None)
        renderer.close()
        video_time += time.perf_counter() - t_vid

    records = {name: np.asarray(values) for name, values in vars(rec).items()}
    result = RunResult(cfg, setup, records, contacts, log, timings, outcome,
                       sim_time=float(world.data.time), wall_time=wall, video_time=video_time, kerb_contacts=kerb_events,
                       cpu_time=cpu)
    result.metrics = compute_metrics(result)
    if out_dir is not None:
        write_outputs(result, Path(out_dir))
    return result


def _perceive(setup: Setup, cfg: RunConfig, t: float, position: np.ndarray, rng: np.random.Generator,
              tracks=None):
    """ids and observed positions at t: within range, with the configured noise and misses (with
    ``tracks``, a PedestrianTracker: its tracks, filtered, and coasted where missed)."""
    ids, xy = setup.crowd.observe(t)
    if len(ids):
        p = cfg.perception
        keep = np.hypot(*(xy - position).T) <= p.range_m
        if p.miss_prob > 0:
            keep &= rng.random(len(ids)) >= p.miss_prob
        ids, xy = ids[keep], xy[keep]
        if p.noise_std > 0:
            xy = xy + rng.normal(0.0, p.noise_std, size=xy.shape)
    if tracks is not None:
        return tracks.update(t, ids, xy)
    return ids, xy


def _hold_stop(command: Command, ego: EgoState, timed_plan, t: float, below: float) -> Command:
    """The tracker's command, or a stop where the timed plan keeps clear, is at rest ``HOLD_LEAD_S``
    from now and the scooter is slower than ``below`` m/s: brake at ``HOLD_DECEL`` to rest and hold. A
    tracker that lags the plan's stop, or rolls past the point where it was to stop, would otherwise
    read the path's speed beyond the wait and ride on into what the plan waited for."""
    made, plan = timed_plan
    tau = t - made + HOLD_LEAD_S
    if plan.forbidden:  # no plan kept clear: its stop is the least bad guess, not a wait to hold
        return command
    if ego.speed >= below or tau > plan.t[-1] or float(np.interp(tau, plan.t, plan.v)) > 1e-6:
        return command
    return dataclasses.replace(command, accel=-HOLD_DECEL, speed=0.0)


def _spacetime_config(cfg: RunConfig):
    """The joint search's configuration for this run."""
    from ecas_mj.planning.spacetime import SpaceTimeConfig

    if cfg.spacetime_max_curvature > 0:
        return SpaceTimeConfig(horizon_s=cfg.spacetime_horizon_s, headings_deg=tuple(np.arange(-30.0, 30.1, 7.5)),
                               max_curvature=cfg.spacetime_max_curvature)
    return SpaceTimeConfig(horizon_s=cfg.spacetime_horizon_s)


def _off_axis(yaw: float, axis: np.ndarray) -> float:
    """rad, the heading ``yaw`` relative to the direction ``axis``, in (-pi, pi]."""
    return math.remainder(yaw - math.atan2(axis[1], axis[0]), 2 * math.pi)


def _at_goal(ego: EgoState, goal: np.ndarray, axis: np.ndarray, cfg: RunConfig) -> bool:
    """Within goal_radius of the goal, or ("line") past the finish line through it across ``axis``
    (the unit start -> goal direction)."""
    rel = np.array([ego.x - goal[0], ego.y - goal[1]])
    if np.hypot(*rel) <= cfg.goal_radius:
        return True
    return cfg.goal_mode == "line" and float(rel @ axis) >= 0.0


def _tracker_config(cfg: RunConfig):
    """The tracker's configuration for this run (None: its defaults)."""
    overrides = {str(k): v for k, v in cfg.tracker_overrides}
    if cfg.controller == "mpc":
        from ecas_mj.control.mpc import MPCConfig

        return MPCConfig(**{"timeout_clock": cfg.solver_clock, "w_pedestrian": cfg.keep_clear_weight,
                            "pedestrian_slots": cfg.keep_clear_slots, **overrides})
    if overrides:
        from ecas_mj.control.pure_pursuit import PurePursuitConfig
        from ecas_mj.control.stanley import StanleyConfig

        return {"pure-pursuit": PurePursuitConfig, "stanley": StanleyConfig}[cfg.controller](**overrides)
    return None


def _planner_config(cfg: RunConfig):
    """The planner's configuration for this run (None: its defaults)."""
    if cfg.planner == "temporal" and cfg.goal_mode == "line":
        from ecas_mj.planning.temporal import TemporalConfig

        return TemporalConfig(offset_return=False)  # its sideways candidates may cross the line beside the goal
    return None


def _to_goal(path: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """The path, ending on the goal (a straight last leg where it stopped short)."""
    path = np.asarray(path, float)
    return path if np.hypot(*(path[-1] - goal)) <= 1e-6 else np.vstack([path, goal])


def _to_line(path: np.ndarray, goal: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """The path, reaching the finish line through the goal across ``axis`` (straight ahead to it
    where it ends short)."""
    path = np.asarray(path, float)
    short = float((goal - path[-1]) @ axis)
    return path if short <= 1e-6 else np.vstack([path, path[-1] + short * axis])


def _remaining(path: np.ndarray, start: np.ndarray) -> np.ndarray:
    """What is left of ``path`` from its point nearest to ``start``, starting at ``start``."""
    i = int(np.argmin(np.hypot(*(path - start).T)))
    rest = path[i + 1:]
    return np.vstack([start, rest]) if len(rest) else np.vstack([start, path[-1:]])


def _plan_start(ego: EgoState, setup: Setup) -> np.ndarray:
    """Where the new plan starts: the rear axle, pulled inside the drivable area if it is outside."""
    from ecas_mj.planning import potential

    q = ego.position()
    normals, offsets = potential.halfplanes(potential.convex_polygon(setup.bounds))
    if (potential.edge_distances(q, normals, offsets) < 0.05).any():
        q = potential.project_inside(q, normals, offsets, 0.05)
    return q


def _present_curvature(ego: EgoState) -> float:
    """1/m, the curvature the scooter is turning on (yaw rate over speed; 0 near rest, where it is
    not defined and a new plan may start any way)."""
    return ego.yaw_rate / ego.speed if ego.speed > 0.5 else 0.0


def _scooter_centre(ego: EgoState) -> np.ndarray:
    """Midpoint of the wheelbase (the rider stands over it)."""
    from ecas_mj.sim import constants as C

    half = 0.5 * C.WHEELBASE
    return np.array([ego.x + half * math.cos(ego.yaw), ego.y + half * math.sin(ego.yaw)])


def _record(rec: Records, ego: EgoState, command: Command, reference, body_d: float, centre_d: float, status) -> None:
    rec.t.append(ego.t)
    rec.x.append(ego.x)
    rec.y.append(ego.y)
    rec.yaw.append(ego.yaw)
    rec.speed.append(ego.speed)
    rec.roll.append(ego.roll)
    rec.steer.append(ego.steer)
    rec.accel_cmd.append(command.accel)
    rec.steer_cmd.append(command.steer)
    rec.cross_track.append(abs(project(reference, ego.position()).lateral) if reference is not None else math.nan)
    rec.min_distance.append(body_d)
    rec.nearest_centre.append(centre_d)
    rec.tracker_mode.append(status.mode if status is not None else "ok")
