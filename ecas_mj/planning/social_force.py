"""A social-force baseline planner: the scooter as an agent of pysocialforce's social force model, heading
for the goal and repelled by the predicted pedestrians (kept inside the area); its simulated walk is the path.

The scooter is agent 0 of the library's simulator; the perceived pedestrians within
``interaction_range_m`` are the others, put at every step where the prediction (N, T, 2) has them then
(linear between its 0.4 s steps, constant velocity beyond), moving at its velocity. The library's forces
act (its desired force towards the goal at ``speed``, its social force between agents, ``social_factor``
strong); its own step moves the scooter (capped at ``speed``), and the pedestrians are put back where the
prediction has them. The area's edges keep the walk inside (projected back), not the library's obstacle
force. ``horizon_s`` of that, then straight on to the goal, is the path; the speed the scooter had along
it is in ``info["speed_mps"]`` (in a run, the speed plan times the path, as it does any planner's).

What the library's model knows of bodies: nothing; its social force falls off with the centre distance,
over a range that grows with the relative velocity.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ecas_mj import geometry
from ecas_mj.data import DT
from ecas_mj.planning.base import PlanResult, check_inputs, densify, predicted_positions
from ecas_mj.thirdparty import pysocialforce


@dataclass(frozen=True)
class SocialForceConfig:
    """The social-force planner (``planning.planner = "social-force"``): pysocialforce's model with the scooter
    as one of its agents."""

    speed_mps: float = 3.0  # m/s, the scooter's desired speed when plan() gets no speed
    horizon_s: float = 4.8  # s of the model simulated (the prediction's 12 steps); then straight to the goal
    step_s: float = 0.1  # s, the model's time step
    relaxation_s: float = 0.5  # s, how fast the scooter takes up its desired velocity (the library's tau)
    social_factor: float = 80.0  # the social force's strength: the library's default, 5.1, passes a pedestrian standing on
    # the line at 0.21 m centre to centre (through them); 40: 0.60 m; 80: 0.94 m (head on at 1.2 m/s: 0.81 m)
    interaction_range_m: float = 8.0  # m, the pedestrians within this of the scooter act on it (the social force
    # falls off as exp(-d / B), B = 0.35 x |2 v_rel + e|: at 3 m/s head on about 2.5 m)
    edge_margin_m: float = 0.9  # m, the walk keeps this far inside the area's edges (as the lane shifts do,
    # planning.lane_margin_m: a foot put down must not land on a kerb; closed loop, 12 rides: kerb touched in
    # 2 with 0.35 m, in 1 with 0.9 m, 3 falls with either)
    goal_tolerance_m: float = 0.5  # m, the simulated scooter within this of the goal has reached it
    max_step_m: float = 0.25  # m, the path's points at most this far apart
    prediction_dt_s: float = DT  # s, time step of the prediction rows (the run's perception_dt)

    def __post_init__(self) -> None:
        for name in ("speed_mps", "horizon_s", "step_s", "relaxation_s", "interaction_range_m", "goal_tolerance_m",
                     "max_step_m", "prediction_dt_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"planning.social_force.{name} must be positive, got {getattr(self, name)}")
        if self.social_factor < 0 or self.edge_margin_m < 0:
            raise ValueError(f"planning.social_force: social_factor and edge_margin_m must be >= 0, "
                             f"got {self.social_factor}, {self.edge_margin_m}")


def plan_social_force(start, goal, prediction, bounds, static_obstacles=None, config: SocialForceConfig | None = None,
                      rng: np.random.Generator | None = None, *, speed: float | None = None) -> PlanResult:
    """The scooter's walk in the social force model from ``start`` towards ``goal`` (the module's text)."""
    t_start = time.perf_counter()
    cfg = config or SocialForceConfig()
    inp = check_inputs(start, goal, prediction, bounds, static_obstacles)
    v_des = float(speed if speed is not None else cfg.speed_mps)
    psf = pysocialforce()
    n_steps = max(1, int(round(cfg.horizon_s / cfg.step_s)))
    times = np.arange(n_steps + 1) * cfg.step_s
    peds = predicted_positions(inp.prediction, times, cfg.prediction_dt_s) if len(inp.prediction) else np.zeros((0, n_steps + 1, 2))
    ped_vel = np.gradient(peds, cfg.step_s, axis=1) if peds.shape[1] > 1 and len(peds) else np.zeros_like(peds)
    direction = (inp.goal - inp.start) / max(float(np.hypot(*(inp.goal - inp.start))), 1e-9)
    margin = min(cfg.edge_margin_m, 0.5 * float(geometry.edge_distances(inp.start, inp.normals, inp.offsets).min()))
    scooter = np.r_[inp.start, v_des * direction, inp.goal]
    sim = psf.Simulator(np.c_[scooter[None], cfg.relaxation_s], groups=None, obstacles=None)
    sim.peds.step_width = cfg.step_s
    sim.peds.max_speed_multiplier = 1.0
    for force in sim.forces:
        if type(force).__name__ == "SocialForce":
            force.factor = cfg.social_factor
    walk, speeds, reached = [inp.start.copy()], [v_des], False
    for k in range(n_steps):
        # the scooter and those pedestrians near it now (the library's forces are over every pair: the far
        # ones would cost time and add nothing); a pedestrian's goal is where they walk (they are put back)
        near = np.nonzero(np.hypot(*(peds[:, k] - scooter[:2]).T) < cfg.interaction_range_m)[0] if len(peds) else []
        state = np.zeros((1 + len(near), 7))
        state[0, :6] = scooter
        state[1:, 0:2], state[1:, 2:4] = peds[near, k], ped_vel[near, k]
        state[1:, 4:6] = peds[near, k] + ped_vel[near, k]
        state[:, 6] = cfg.relaxation_s
        sim.peds.ped_states.clear()  # (the library keeps every state it was given)
        sim.peds.group_states.clear()
        # every agent's speed cap, which the library's desired force also drives at: the scooter's the desired
        # speed, the pedestrians' their own
        sim.peds.initial_speeds = np.r_[v_des, np.hypot(*ped_vel[near, k].T)] if len(near) else np.array([v_des])
        sim.peds.update(state, [])
        with np.errstate(divide="ignore", invalid="ignore"):  # (the library's cap divides by a standing one's 0 speed)
            sim.step_once()
        scooter = sim.peds.state[0, :6].copy()
        # the area's edges: the walk is kept inside them (the library's obstacle force, summed over points
        # every 0.1 m of every edge for every agent, costs more than the rest together)
        scooter[:2] = geometry.project_inside(scooter[:2], inp.normals, inp.offsets, margin)
        walk.append(scooter[:2].copy())
        speeds.append(float(np.hypot(*scooter[2:4])))
        if np.hypot(*(scooter[:2] - inp.goal)) <= cfg.goal_tolerance_m:
            reached = True
            break
    walk = np.array(walk)
    pieces, point_speed = [walk[:1]], [np.array([speeds[0]])]
    for i in range(1, len(walk)):
        piece = densify(walk[i - 1], walk[i], cfg.max_step_m) if np.hypot(*(walk[i] - walk[i - 1])) > 1e-9 else walk[i:i + 1]
        pieces.append(piece)
        point_speed.append(np.full(len(piece), speeds[i]))
    if np.hypot(*(walk[-1] - inp.goal)) > 1e-9:  # beyond the horizon: straight on to the goal
        piece = densify(walk[-1], inp.goal, cfg.max_step_m)
        pieces.append(piece)
        point_speed.append(np.full(len(piece), v_des))
    path = np.vstack(pieces)
    # the walk may stand still (a wall of people ahead): the path's points are kept apart
    keep = np.r_[True, np.hypot(*np.diff(path, axis=0).T) > 1e-6]
    # the path ends on the goal (past the horizon, straight on); whether the model's walk got there is in info
    return PlanResult(path=path[keep], reached_goal=True, iterations=len(walk) - 1, escapes=0,
                      indirect_points=np.zeros((0, 2)), plan_time_ms=(time.perf_counter() - t_start) * 1e3,
                      info={"speed_mps": np.concatenate(point_speed)[keep], "walk": walk, "walk_reached_goal": reached})
