"""The closed loop: perceive, predict, plan, track and step the MuJoCo scooter among pedestrians.

``Episode(cfg)`` builds every stage once; ``run`` steps them and reads top to bottom as the pipeline
does (DESIGN.md "The flow of one run"):

    every physics step (2 ms)       plant.step(command): the rider's low-level control, then mj_step
    every pedestrian step (10 ms)   the crowd's mocap bodies are re-posed; contact events are recorded
    every control step (50 ms)      ego -> tracker.step(ego, reference) -> Command; a record
    every re-plan (0.4 s)           perception.observe -> history (N, 8, 2) -> predictor -> (N, 12, 2)
      (or every replan_dt, shorter: the history still steps 0.4 s back from now)
                                    -> planning.step (candidates, their speed plans, the choice) -> Reference
    every video frame               the views with the prediction, the plan and the goal drawn in

The run ends when the scooter reaches the goal (success unless it touched someone), when it falls, or at
the time limit. The loop returns what happened (records, contacts, the re-plan log, metrics); files are
written by ``ecas_mj.evaluation``.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ecas_mj.config import RunConfig
from ecas_mj.control.registry import load_tracker
from ecas_mj.control.emergency import EmergencyBrake
from ecas_mj.control.progress import project
from ecas_mj.faults import InjectedFault, advance, describe
from ecas_mj.metrics import compute_metrics
from ecas_mj.perception import Observation, Perception
from ecas_mj.planning.candidates import PlanningStage
from ecas_mj.data import OBS_LEN, PRED_LEN
from ecas_mj.prediction.constant_velocity import ConstantVelocity
from ecas_mj.prediction.registry import load_predictor
from ecas_mj.prediction.oracle import FromHistory, Oracle
from ecas_mj.scenarios import Setup, build_setup, default_time_limit
from ecas_mj.sim.crowd import future_positions
from ecas_mj.sim.render import Overlay, VideoRecorder, draw_hud
from ecas_mj.sim.plant import ScooterPlant
from ecas_mj.sim.reactive import ReactiveCrowd
from ecas_mj.sim.yielding import YieldingCrowd
from ecas_mj.types import FOOTPRINT_EXTENT_M, FOOTPRINT_RADIUS_M, Command, EgoState

RECORDED = ("t", "x", "y", "yaw", "speed", "roll", "steer", "accel_cmd", "steer_cmd", "cross_track", "min_distance",
            "nearest_centre", "tracker_mode")  # per control step (units: see Recorder.record)
CONTACT_MARK_S = 1.0  # s a contact stays marked (red) in the video
TIMINGS = ("predict_ms", "plan_ms", "speed_ms", "solve_ms", "solve_cpu_ms", "control_ms")  # wall, per call
# CPU time (time.process_time) per call of each stage, ms: perception (observe, the emergency brake's look) and
# prediction per re-plan, the path (the planner) and the speed plan (candidates, their speed plans, the choice)
# per re-plan, control (tracker and emergency brake) and recording (the control step's record) per control step.
# The rest of the loop's CPU time (RunResult.cpu_time) is the physics, the pedestrians' poses and contacts, and
# the loop itself (benchmarks/profile_loop.py); the metrics once per run (RunResult.metrics_cpu_s).
CPU_TIMINGS = ("perception_cpu_ms", "predict_cpu_ms", "path_cpu_ms", "speed_cpu_ms", "control_cpu_ms", "record_cpu_ms")
COUNTS = ("solve_iterations",)  # per solve (beside solve_ms): the optimiser's iterations (ControlStatus.iterations)


@dataclass
class RunResult:
    """What one run did."""

    config: RunConfig
    setup: Setup
    records: dict  # name (RECORDED) -> np.ndarray, per control step
    contacts: list  # per contact event: {"t", "slot", "speed_mps", "moving"}
    perception: list  # per re-plan: {"t", "ids", "history", "prediction", "path", "candidate", ...}
    timings: dict  # stage (TIMINGS, CPU_TIMINGS) -> list of ms; COUNTS -> list of counts
    outcome: str  # "goal", "fallen", "time limit"
    sim_time: float  # s
    wall_time: float  # s, the loop without video
    video_time: float  # s spent rendering and encoding
    kerb_contacts: list = field(default_factory=list)  # per contact event with a kerb: {"t", "speed_mps"}
    emergency: list = field(default_factory=list)  # per emergency-brake onset: {"t", "speed_mps", "ttc_s"}
    faults: list = field(default_factory=list)  # per stage failure: {"t", "stage", "fault", "response", "reason"}
    plan_errors: list = field(default_factory=list)  # per re-plan after a timed plan: where the ride is against where
    # that plan put it now, {"t", "error_m", "along_m" (+: ahead of it), "across_m" (+: left of it)} (plan_error)
    cpu_time: float = math.nan  # s, the process's CPU time in the loop without video (what load does not inflate)
    metrics_cpu_s: float = math.nan  # s, CPU time of compute_metrics (after the loop)
    metrics: dict = field(default_factory=dict)


class Episode:
    """Every stage of a run, built once from its config (perception, predictor, planning, tracker, plant)."""

    def __init__(self, cfg: RunConfig):
        self.cfg = cfg
        rates = cfg.rates
        setup = build_setup(cfg.scenario)
        self.time_limit = cfg.episode.time_limit or default_time_limit(setup.start, setup.goal, setup.speed)
        if cfg.world.crowd == "yielding":  # pedestrians who wait rather than walk into the scooter
            horizon = max(cfg.prediction.oracle_horizon_s, PRED_LEN * rates.perception_dt)
            setup = dataclasses.replace(setup, crowd=YieldingCrowd(
                setup.crowd, cfg.world.yielding, t_begin=-(OBS_LEN + 1) * rates.perception_dt,
                t_end=self.time_limit + horizon + 2.0))
        elif cfg.world.crowd in ("orca", "social-force"):  # pedestrians who follow their recording and go round it
            setup = dataclasses.replace(setup, crowd=ReactiveCrowd(setup.crowd, cfg.world.reactive, cfg.world.crowd))
        self.setup = setup
        self.start, self.goal = np.asarray(setup.start, float), np.asarray(setup.goal, float)
        self.axis = (self.goal - self.start) / max(float(np.hypot(*(self.goal - self.start))), 1e-9)
        self.rng = np.random.default_rng(cfg.seed)  # the perception's noise and misses, the planner's perturbations
        self.plant = ScooterPlant(setup.bounds, setup.crowd, rates.physics_dt, cfg.world.model, cfg.world.rider,
                                   moving_speed=cfg.episode.moving_speed)
        self.tracker = load_tracker(cfg.control.tracker, config=cfg.control.tracker_config(), control_dt=rates.control_dt)
        self.predictor = self._predictor()
        self.planning = PlanningStage(cfg.planning.with_prediction_dt(rates.perception_dt), self.start, self.goal,
                                      setup.bounds, setup.speed, goal_line=cfg.episode.goal_mode == "line")
        self.perception = Perception(cfg.perception, self.rng, rates.replans_per_step)
        self.emergency = EmergencyBrake(cfg.control.emergency)
        self.lean_limits = cfg.control.tracker_config().limits  # the braking a lean allows, after every layer
        self.timings: dict = {name: [] for name in TIMINGS + CPU_TIMINGS + COUNTS}
        self.log: list = []
        self.faults: list = []  # every stage failure (injected or its own) and the response (ecas_mj.faults)
        self.plan_errors: list = []  # the plan against the ride at every re-plan (plan_error)
        self._delivered = None  # (t, ids, prediction) of the last prediction made (a late one arrives a re-plan on)
        self._plan_failed_since: float | None = None
        self.stopping = False  # the planner has failed for longer than faults.hold_s: a controlled stop
        self._mpc_failures_left = cfg.faults.mpc_fail_steps

    def _predictor(self):
        cfg, rates = self.cfg, self.cfg.rates
        if cfg.prediction.model == "oracle":  # the true future of what is perceived now
            steps = max(PRED_LEN, int(round(cfg.prediction.oracle_horizon_s / rates.perception_dt)))
            return Oracle(lambda ids, t, n, dt: future_positions(self.setup.crowd, ids, t, n, dt), steps,
                          rates.perception_dt)
        split = cfg.prediction.split or self.setup.test_split or "zara1"
        return FromHistory(load_predictor(cfg.prediction.model, split=split))

    def start_ride(self) -> None:
        """The scooter at the start, heading for the goal at the start speed; perception's history filled."""
        v_start = self.setup.speed if self.cfg.scenario.start_speed is None else float(self.cfg.scenario.start_speed)
        self.plant.reset(*self.start, math.atan2(self.axis[1], self.axis[0]), v_start)
        self.perception.warm_up(self.setup.crowd, self.start, self.cfg.rates.replan_period)

    def replan(self, t: float, ego: EgoState):
        """Perceive -> predict -> plan: the new reference (None: keep the one being followed)."""
        cpu = time.process_time()
        obs = self.perception.observe(self.setup.crowd, t, ego.position())
        step = np.nan_to_num(obs.history[:, -1] - obs.history[:, -2]) if len(obs.ids) else np.zeros((0, 2))
        self.emergency.see(t, obs.xy, step / self.cfg.rates.perception_dt)  # (unseen before: at rest)
        cpu = self.lap_cpu("perception_cpu_ms", cpu)
        t_pred = time.perf_counter()
        prediction = self.predict(obs) if len(obs.ids) else np.zeros((0, PRED_LEN, 2))
        self.timings["predict_ms"].append((time.perf_counter() - t_pred) * 1e3)
        cpu = self.lap_cpu("predict_cpu_ms", cpu)
        plan = self.plan(ego, prediction, t)
        if plan is None:
            self.log.append(_log_entry(obs, prediction, None))
            return None, prediction
        planning_ms = (time.process_time() - cpu) * 1e3
        speed_cpu_ms = plan.speed_cpu_ms if math.isfinite(plan.speed_cpu_ms) else 0.0  # (0: no speed plan ran)
        self.timings["path_cpu_ms"].append(planning_ms - speed_cpu_ms)
        self.timings["speed_cpu_ms"].append(speed_cpu_ms)
        self.timings["plan_ms"].append(plan.result.plan_time_ms)
        if plan.reference is not None:
            self.timings["speed_ms"].append(plan.speed_ms)
        self.log.append(_log_entry(obs, prediction, plan))
        return plan.reference, prediction

    def fault(self, t: float, stage: str, fault: str, response: str, reason: str) -> None:
        self.faults.append({"t": round(float(t), 4), "stage": stage, "fault": fault, "response": response,
                            "reason": reason})

    def predict(self, obs: Observation) -> np.ndarray:
        """The predictor's answer, or (it raised, answered NaN, or was late) the fallback (ecas_mj.faults)."""
        t, injected = obs.t, (self.cfg.faults.predictor if self.cfg.faults.active(obs.t) else "none")
        try:
            if injected == "raise":
                raise InjectedFault("the predictor raised (injected)")
            prediction = np.array(self.predictor.predict(obs), dtype=float)
            if injected == "nan":
                prediction[:] = np.nan
        except Exception as err:  # whatever the predictor does, the ride goes on
            self.fault(t, "prediction", injected if injected != "none" else "own", "cv-fallback", describe(err))
            return self._constant_velocity(obs, PRED_LEN)
        delivered, self._delivered = self._delivered, (t, obs.ids.copy(), prediction)
        if injected == "late":  # this answer arrives a re-plan late: the one before it, advanced to now
            stale = np.zeros((len(obs.ids), prediction.shape[1], 2))
            found = np.zeros(len(obs.ids), bool)
            if delivered is not None:
                stale, found = advance(delivered[2], delivered[1], obs.ids, t - delivered[0], self.cfg.rates.perception_dt)
            stale[~found] = self._constant_velocity(obs, prediction.shape[1])[~found]
            self.fault(t, "prediction", "late", "stale-prediction", f"{int(found.sum())} of {len(found)} advanced")
            return stale
        bad = ~np.isfinite(prediction.reshape(len(prediction), -1)).all(axis=1)
        if bad.any():
            prediction[bad] = self._constant_velocity(obs, prediction.shape[1])[bad]
            self.fault(t, "prediction", injected if injected != "none" else "own", "cv-fallback",
                       f"{int(bad.sum())} of {len(bad)} rows not finite")
        return prediction

    def _constant_velocity(self, obs: Observation, steps: int) -> np.ndarray:
        """(N, steps, 2): constant velocity from the observed history (the predictors' fallback)."""
        cv = ConstantVelocity().predict(obs.history)
        if steps > PRED_LEN:  # a longer horizon (the oracle's): the same velocity on
            step = cv[:, -1] - cv[:, -2]
            cv = np.concatenate([cv, cv[:, -1:] + step[:, None] * np.arange(1, steps - PRED_LEN + 1)[None, :, None]], 1)
        return cv[:, :steps]

    def plan(self, ego: EgoState, prediction: np.ndarray, t: float):
        """The planning stage's plan; None where it failed: the last reference is held for faults.hold_s,
        then the ride stops along it (``stopping``) until a plan comes back."""
        faults = self.cfg.faults
        try:
            if faults.planner == "raise" and faults.active(t):
                raise InjectedFault("the planner raised (injected)")
            plan = self.planning.step(ego, prediction, t, self.rng)
        except Exception as err:
            injected = faults.planner if faults.planner != "none" and faults.active(t) else "own"
            if self._plan_failed_since is None:
                self._plan_failed_since = t
            self.stopping = t - self._plan_failed_since >= faults.hold_s - 1e-9
            self.fault(t, "planning", injected, "stop" if self.stopping else "hold", describe(err))
            return None
        self._plan_failed_since, self.stopping = None, False
        return plan

    def lap_cpu(self, name: str, since: float) -> float:
        """Append the CPU time since ``since`` (process_time, s) to timings[name] [ms]; returns the time now."""
        now = time.process_time()
        self.timings[name].append((now - since) * 1e3)
        return now

    def control(self, ego: EgoState, reference) -> Command:
        t_ctl, cpu = time.perf_counter(), time.process_time()
        faults = self.cfg.faults
        if hasattr(self.tracker, "injected_failure"):  # the MPC: its solves fail for mpc_fail_steps from start_s
            failing = self._mpc_failures_left > 0 and ego.t >= faults.start_s - 1e-9
            self.tracker.injected_failure = "injected solver failure" if failing else ""
            self._mpc_failures_left -= int(failing)
        try:
            command = self.tracker.step(ego, reference)
        except Exception as err:  # a tracker that raises: a controlled stop, the steering held
            self.fault(ego.t, "control", "own", "stop", describe(err))
            command = Command(accel=-faults.stop_decel if ego.speed > 0.05 else 0.0, steer=ego.steer, speed=0.0)
        if getattr(self.tracker, "injected_failure", ""):
            self.fault(ego.t, "control", "mpc-fail", self.tracker.status.mode, self.tracker.status.message)
        if self.stopping:  # brake along the path at faults.stop_decel, the tracker steering
            command = Command(accel=-faults.stop_decel if ego.speed > 0.05 else 0.0, steer=command.steer, speed=0.0)
        command = self.lean_limits.in_lean(self.emergency.step(ego, command), ego.roll)
        self.timings["control_ms"].append((time.perf_counter() - t_ctl) * 1e3)
        self.lap_cpu("control_cpu_ms", cpu)
        status = self.tracker.status
        if np.isfinite(status.solve_ms):
            self.timings["solve_ms"].append(float(status.solve_ms))
            self.timings["solve_cpu_ms"].append(float(status.solve_cpu_ms))
            self.timings["solve_iterations"].append(int(status.iterations))
        return command

    def at_goal(self, ego: EgoState) -> bool:
        """Within goal_radius of the goal, or ("line") past the finish line through it across the axis."""
        rel = np.array([ego.x - self.goal[0], ego.y - self.goal[1]])
        if np.hypot(*rel) <= self.cfg.episode.goal_radius:
            return True
        return self.cfg.episode.goal_mode == "line" and float(rel @ self.axis) >= 0.0


def run(cfg: RunConfig, video_path: str | Path | None = None, progress=None) -> RunResult:
    """One closed-loop run (with ``video_path`` and ``cfg.video.enabled``, its video streamed there);
    ``progress(t, time_limit)`` [s] is called at every re-plan."""
    ep = Episode(cfg)
    plant, rates = ep.plant, cfg.rates
    ep.start_ride()
    recorder = Recorder(ep, video_path if cfg.video.enabled else None)
    every_ctrl, every_plan, every_ped = rates.every(rates.control_dt), rates.every(rates.replan_period), rates.every(rates.pedestrian_dt)
    reference, prediction, command = None, np.zeros((0, PRED_LEN, 2)), Command(accel=0.0, steer=0.0)
    outcome = "time limit"
    wall0, cpu0 = time.perf_counter(), time.process_time()
    for k in range(int(round(ep.time_limit / rates.physics_dt))):
        t = k * rates.physics_dt
        control_step, plan_step = k % every_ctrl == 0, k % every_plan == 0
        if control_step or plan_step:  # the scooter's state, read once: nothing moves it before the physics step
            ego = plant.ego_state()
        if control_step:  # pedestrians who react look where the scooter is
            plant.react(t, ego)
        if k % every_ped == 0:
            plant.pose_pedestrians(t, first=k == 0)
        if plan_step:
            error = plan_error(reference, ego)
            if error is not None:
                ep.plan_errors.append(error)
            new_reference, prediction = ep.replan(t, ego)
            reference = new_reference or reference
            recorder.overlay(prediction, reference)
            if progress is not None:
                progress(t, ep.time_limit)
        if control_step:
            command = ep.control(ego, reference)
            plant.apply(command)
            cpu = time.process_time()
            recorder.record(ego, command, reference, *plant.nearest(ego), ep.tracker.status.mode)
            ep.lap_cpu("record_cpu_ms", cpu)
            ended = "goal" if ep.at_goal(ego) else "fallen" if plant.fallen() else None
            if ended:
                outcome = ended
                break
        plant.step()
        if k % every_ped == 0:
            plant.detect_contacts(t)
        recorder.frame(k)
    wall, cpu = time.perf_counter() - wall0 - recorder.video_time, time.process_time() - cpu0 - recorder.video_cpu
    recorder.close()  # (the encoder's flush counts as video time, not loop time)
    result = RunResult(cfg, ep.setup, recorder.arrays(), plant.contacts, ep.log, ep.timings, outcome,
                       sim_time=plant.time, wall_time=wall, video_time=recorder.video_time,
                       kerb_contacts=plant.kerb_contacts, emergency=ep.emergency.triggers, faults=ep.faults,
                       plan_errors=ep.plan_errors, cpu_time=cpu)
    cpu = time.process_time()
    result.metrics = compute_metrics(result)
    result.metrics_cpu_s = time.process_time() - cpu
    return result


def plan_error(reference, ego: EgoState) -> dict | None:
    """Where the scooter's rear axle is against where the timed plan being followed put it at this time (the
    plan's point at run time minus its start time, between its points): {"t", "error_m", "along_m" (+: ahead of
    the plan), "across_m" (+: left of it)}; None for no plan, an untimed one (``start_time`` NaN), or a time past
    the plan's end. Read at every re-plan, before the next plan replaces it: the tracker's error
    over one re-plan period, what the search did not plan for."""
    if reference is None or not math.isfinite(reference.start_time):
        return None
    tau = ego.t - reference.start_time
    if not 0.0 <= tau <= reference.t[-1]:
        return None
    x, y = np.interp(tau, reference.t, reference.xy[:, 0]), np.interp(tau, reference.t, reference.xy[:, 1])
    yaw = float(np.interp(tau, reference.t, reference.yaw))
    dx, dy = ego.x - x, ego.y - y
    c, s = math.cos(yaw), math.sin(yaw)
    return {"t": round(float(ego.t), 4), "error_m": float(math.hypot(dx, dy)), "along_m": float(c * dx + s * dy),
            "across_m": float(-s * dx + c * dy)}


def footprint_outline(ego: EgoState, n: int = 24) -> np.ndarray:
    """(2n + 1, 2) m, the outline of the scooter's footprint capsule (types.FOOTPRINT_*) at its pose."""
    h = np.array([math.cos(ego.yaw), math.sin(ego.yaw)])
    left = np.array([-h[1], h[0]])
    rear = np.array([ego.x, ego.y])
    a, b = rear + FOOTPRINT_EXTENT_M[0] * h, rear + FOOTPRINT_EXTENT_M[1] * h
    front = [b + FOOTPRINT_RADIUS_M * (math.cos(u) * h + math.sin(u) * left) for u in np.linspace(-np.pi / 2, np.pi / 2, n)]
    back = [a + FOOTPRINT_RADIUS_M * (math.cos(u) * h + math.sin(u) * left) for u in np.linspace(np.pi / 2, 3 * np.pi / 2, n)]
    return np.array(front + back + front[:1])


def _log_entry(obs: Observation, prediction: np.ndarray, plan) -> dict:
    if plan is None:  # the planner failed (Episode.plan)
        return {"t": obs.t, "ids": obs.ids.tolist(), "history": obs.history, "prediction": prediction, "path": None,
                "reached_goal": False, "escapes": 0, "speed_plan_clearance_m": None, "speed_plan_forbidden": None,
                "speed_plan": None, "candidate": "failed"}
    sp = plan.speed_plan
    return {"t": obs.t, "ids": obs.ids.tolist(), "history": obs.history, "prediction": prediction, "path": plan.path,
            "reached_goal": bool(plan.result.reached_goal), "escapes": int(plan.result.escapes),
            "speed_plan_clearance_m": None if sp is None else sp.min_clearance_m,
            "speed_plan_forbidden": None if sp is None else sp.forbidden, "speed_plan": sp, "candidate": plan.kind}


class Recorder:
    """The run's records per control step, and its video (one frame every 1 / fps s of simulated time)."""

    def __init__(self, ep: Episode, video_path: str | Path | None):
        self.rows: dict[str, list] = {name: [] for name in RECORDED}
        self.plant, self.goal = ep.plant, ep.goal
        self.state = {"prediction": np.zeros((0, PRED_LEN, 2)), "path": None}
        self.video = None
        if video_path is not None:
            render = ep.cfg.video.render
            self.video = VideoRecorder(self.plant.model, render, Path(video_path))
            self.every = ep.cfg.rates.every(1.0 / render.fps)
            self.plant.colours = True  # in the video, a pedestrian keeps their colour when they change slot
        self.near_miss_m = ep.cfg.episode.intrusion_distance  # body to body: the video marks a near miss

    @property
    def video_time(self) -> float:
        return self.video.wall_s if self.video is not None else 0.0

    @property
    def video_cpu(self) -> float:
        return self.video.cpu_s if self.video is not None else 0.0

    def record(self, ego: EgoState, command: Command, reference, body_d: float, centre_d: float, mode: str) -> None:
        """t [s], rear axle x, y [m], yaw [rad], speed [m/s], roll, steer [rad], the command (m/s^2, rad), the
        distance to the active reference [m], to the nearest pedestrian body to body and centre to centre [m]."""
        cross = abs(project(reference, ego.position()).lateral) if reference is not None else math.nan
        for name, value in zip(RECORDED, (ego.t, ego.x, ego.y, ego.yaw, ego.speed, ego.roll, ego.steer, command.accel,
                                          command.steer, cross, body_d, centre_d, mode)):
            self.rows[name].append(value)

    def overlay(self, prediction: np.ndarray, reference) -> None:
        self.state = {"prediction": prediction, "path": reference.xy if reference is not None else None}

    def frame(self, k: int) -> None:
        if self.video is None or k % self.every:
            return
        ego = self.plant.ego_state()
        overlay = Overlay()
        overlay.add_goal(self.goal)
        if self.state["path"] is not None:
            overlay.add_path(self.state["path"])
        for traj in self.state["prediction"]:
            overlay.add_points(traj, radius=0.05)
        overlay.add_path(footprint_outline(ego), rgba=(0.9, 0.1, 0.9, 1.0), width=0.08)  # legible from the top
        now = self.plant.time
        marks = [c["point"] for c in self.plant.contacts if now - c["t"] < CONTACT_MARK_S]
        if marks:  # where a contact happened, for a second
            overlay.add_points(np.asarray(marks), rgba=(1.0, 0.0, 0.0, 1.0), radius=0.18)
        body = self.rows["min_distance"][-1] if self.rows["min_distance"] else math.inf
        alert = "contact" if marks else ("near miss" if body < self.near_miss_m else None)
        lines = [f"t {now:5.2f} s   {ego.speed * 3.6:4.1f} km/h ({ego.speed:.2f} m/s)",
                 f"closest body {body:.2f} m" if math.isfinite(body) else "closest body -",
                 f"contacts {len(self.plant.contacts)}"]
        self.video.frame(self.plant.data, overlay=overlay, ego=ego, draw=lambda image: draw_hud(image, lines, alert))

    def close(self) -> None:
        if self.video is not None:
            self.video.close()

    def arrays(self) -> dict:
        return {name: np.asarray(values) for name, values in self.rows.items()}
