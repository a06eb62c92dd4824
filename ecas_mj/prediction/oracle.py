"""The true future as a predictor: where the perceived pedestrians really are over the horizon.

A bound on what prediction can give a planner, not something a scooter has. It reads the simulator's
crowd through ``future(ids, t, steps, dt)`` (``sim.crowd.future_positions`` bound to the run's crowd),
so it needs the observation's ids and time rather than the history a learned predictor reads.
"""

from __future__ import annotations

from typing import Callable

import numpy as np


class Oracle:
    """``predict(observation)`` -> (N, steps, 2) m, the true positions at t + (k + 1) dt."""

    name = "oracle"

    def __init__(self, future: Callable[[np.ndarray, float, int, float], np.ndarray], steps: int, dt: float):
        self.future, self.steps, self.dt = future, int(steps), float(dt)

    def predict(self, observation) -> np.ndarray:
        return self.future(observation.ids, observation.t, self.steps, self.dt)


class FromHistory:
    """A predictor of histories (``prediction.base.Predictor``) as one of observations."""

    def __init__(self, predictor):
        self.predictor = predictor
        self.name = predictor.name

    def predict(self, observation) -> np.ndarray:
        return self.predictor.predict(observation.history)
