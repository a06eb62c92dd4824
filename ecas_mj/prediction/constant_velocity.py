"""The constant-velocity predictor (Schöller et al. 2020): extrapolate the last observed velocity."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ecas_mj.prediction.base import check_history
from ecas_mj.data import OBS_LEN, PRED_LEN


@dataclass(frozen=True)
class ConstantVelocity:
    """Each pedestrian keeps its velocity: the mean of its last ``average_steps`` observed steps.

    A pedestrian is extrapolated from its last observed position; when that is not the last
    history step (it was missed since), the extrapolation covers the missed steps too. Steps
    with a NaN end are left out of the average; one observation only gives zero velocity.
    Needs no neighbours, so it predicts every row independently.
    """

    average_steps: int = 1  # observed steps averaged into the velocity (1 = last step only)

    def __post_init__(self) -> None:
        if not 1 <= self.average_steps <= OBS_LEN - 1:
            raise ValueError(f"average_steps must be in 1..{OBS_LEN - 1}, got {self.average_steps}")

    @property
    def name(self) -> str:
        return "cv" if self.average_steps == 1 else f"cv-avg{self.average_steps}"

    def predict(self, history: np.ndarray) -> np.ndarray:
        """(N, 8, 2) positions [m], NaN where unobserved -> (N, 12, 2) positions [m]."""
        history = check_history(history)
        n = history.shape[0]
        valid = ~np.isnan(history[..., 0])  # (N, 8)
        last = OBS_LEN - 1 - np.argmax(valid[:, ::-1], axis=1)  # index of the last observation
        rows = np.arange(n)
        origin = history[rows, last]  # (N, 2)
        steps = np.diff(history, axis=1)  # (N, 7, 2), NaN where either end is missing
        idx = np.arange(OBS_LEN - 1)[None, :]
        # step s goes from s to s+1; use the average_steps steps ending at the last observation
        use = (idx < last[:, None]) & (idx >= (last - self.average_steps)[:, None]) & ~np.isnan(steps[..., 0])
        total = np.where(use[..., None], steps, 0.0).sum(axis=1)
        count = use.sum(axis=1)
        velocity = np.where(count[:, None] > 0, total / np.maximum(count, 1)[:, None], 0.0)  # m/step
        ahead = (OBS_LEN - 1 - last)[:, None] + np.arange(1, PRED_LEN + 1)[None, :]  # (N, 12)
        return origin[:, None, :] + ahead[..., None] * velocity[:, None, :]

    def predict_windows(self, history: np.ndarray, window: np.ndarray) -> np.ndarray:
        return self.predict(history)  # rows are independent
