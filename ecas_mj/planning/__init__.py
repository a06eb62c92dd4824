"""Artificial-potential-field path planning (the eCAS paper, sections 3.3-3.4) and its time-aware variant."""

from ecas_mj.planning.base import PlanResult
from ecas_mj.planning.registry import available_planners, default_config, make_planner

__all__ = ["PlanResult", "available_planners", "default_config", "make_planner"]
