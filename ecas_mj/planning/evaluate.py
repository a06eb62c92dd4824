"""Plan one scenario with a named planner and measure the plan (timed clearance, length, time)."""

from __future__ import annotations

from typing import Any

import numpy as np

from ecas_mj.data import DT, PRED_LEN
from ecas_mj.planning.base import PlanResult, timed_clearance
from ecas_mj.planning.registry import make_planner
from ecas_mj.types import Scenario

CLEARANCE_TARGET = 0.8  # m, the timed clearance a plan should keep from every pedestrian


def path_length(path: np.ndarray) -> float:
    """m, the length of a polyline (M, 2)."""
    return float(np.hypot(*np.diff(np.asarray(path), axis=0).T).sum()) if len(path) > 1 else 0.0


def plan_scenario(scenario: Scenario, planner: str = "paper", seed: int = 0, config: Any = None,
                  t: float = 0.0) -> tuple[PlanResult, dict[str, Any]]:
    """Plan ``scenario`` from its start at time ``t`` s with the ground-truth "prediction" of its
    pedestrians (12 steps of 0.4 s), and measure it. Returns the PlanResult and a JSON-ready
    summary: path, reached_goal, iterations, escapes, indirect_points, min_clearance_m (the path
    timed at the scenario's reference speed against the pedestrians at those times, over the
    whole ride), path_length_m, straight_distance_m, plan_time_ms."""
    plan = make_planner(planner, config)
    prediction = scenario.prediction(t, PRED_LEN, DT)
    result = plan(scenario.start, scenario.goal, prediction, scenario.bounds, scenario.static_obstacles,
                  rng=np.random.default_rng(seed), speed=scenario.speed)
    clearance = timed_clearance(result.path, scenario.speed, lambda times: scenario.positions_at(t + times))
    summary = {
        "scenario": scenario.name,
        "planner": planner,
        "seed": seed,
        "speed_mps": scenario.speed,
        "path": result.path.round(4).tolist(),
        "reached_goal": bool(result.reached_goal),
        "iterations": int(result.iterations),
        "escapes": int(result.escapes),
        "indirect_points": result.indirect_points.round(4).tolist(),
        "min_clearance_m": None if not np.isfinite(clearance) else round(float(clearance), 4),
        "path_length_m": round(path_length(result.path), 4),
        "straight_distance_m": round(float(np.hypot(*(scenario.goal - scenario.start))), 4),
        "plan_time_ms": round(float(result.plan_time_ms), 3),
    }
    return result, summary
