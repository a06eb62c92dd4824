"""The planners by name: available_planners, default_config, make_planner."""

from __future__ import annotations

from typing import Any, Callable

from ecas_mj.planning.base import PlanResult, StraightConfig, plan_straight
from ecas_mj.planning.descent import APFConfig, plan_paper
from ecas_mj.planning.social_force import SocialForceConfig, plan_social_force
from ecas_mj.planning.temporal import TemporalConfig, plan_temporal


def _registry() -> dict[str, tuple[Callable[..., PlanResult], Callable[[], Any]]]:
    return {
        "straight": (plan_straight, StraightConfig),
        "paper": (plan_paper, APFConfig),
        "temporal": (plan_temporal, TemporalConfig),
        "social-force": (plan_social_force, SocialForceConfig),
    }


def available_planners() -> list[str]:
    return ["straight", "paper", "temporal", "social-force"]


def default_config(name: str) -> Any:
    """The default config of planner ``name``."""
    reg = _registry()
    if name not in reg:
        raise ValueError(f"unknown planner {name!r}; choose one of {available_planners()}")
    return reg[name][1]()


def make_planner(name: str, config: Any = None) -> Callable[..., PlanResult]:
    """The planner ``name`` ('straight', 'paper', 'temporal', 'social-force') with ``config`` (default: its own) bound."""
    reg = _registry()
    if name not in reg:
        raise ValueError(f"unknown planner {name!r}; choose one of {available_planners()}")
    fn, default = reg[name]
    bound_config = config if config is not None else default()

    def planner(start, goal, prediction, bounds, static_obstacles=None, config=None, rng=None, *, speed=None):
        return fn(start, goal, prediction, bounds, static_obstacles, config if config is not None else bound_config,
                  rng, speed=speed)

    planner.__name__ = f"plan_{name}"
    planner.name = name  # type: ignore[attr-defined]
    planner.config = bound_config  # type: ignore[attr-defined]
    return planner
