"""The Predictor protocol every model implements, the history check and batched prediction over many scenes."""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from ecas_mj.data import OBS_LEN, PRED_LEN


@runtime_checkable
class Predictor(Protocol):
    """Predicts every pedestrian of one scene instant.

    ``predict(history)``: ``history`` is (N, OBS_LEN=8, 2) world-frame positions [m] of the N
    pedestrians of one scene instant at 0.4 s steps (the last step is "now"), NaN where a
    pedestrian was not observed; returns (N, PRED_LEN=12, 2) world-frame positions [m] for the
    12 steps after the last observed one.

    A model may also offer ``predict_windows(history, window)`` for many independent scenes at
    once (``window`` (M,) labels each row's scene, rows of a scene contiguous); the evaluation
    uses it when present and falls back to one ``predict`` call per scene.
    """

    name: str

    def predict(self, history: np.ndarray) -> np.ndarray: ...


def check_history(history: np.ndarray) -> np.ndarray:
    """Validate a (N, 8, 2) history; returns it as float64. Every row needs one observation."""
    history = np.asarray(history, dtype=np.float64)
    if history.ndim != 3 or history.shape[1:] != (OBS_LEN, 2):
        raise ValueError(f"history must have shape (N, {OBS_LEN}, 2), got {history.shape}")
    x_nan = np.isnan(history[..., 0])
    if not np.array_equal(x_nan, np.isnan(history[..., 1])):
        raise ValueError("history has a NaN in x without one in y (or the reverse) at the same step")
    if np.isinf(history).any():
        raise ValueError("history holds an infinite position")
    unseen = x_nan.all(axis=1)
    if unseen.any():
        raise ValueError(f"history rows {np.nonzero(unseen)[0].tolist()} have no observation at all")
    return history


def predict_windows(predictor: Predictor, history: np.ndarray, window: np.ndarray) -> np.ndarray:
    """Predict many scenes: the model's batched path when it has one, else one call per scene."""
    batched = getattr(predictor, "predict_windows", None)
    if batched is not None:
        return batched(history, window)
    out = np.empty((history.shape[0], PRED_LEN, 2))
    bounds = np.flatnonzero(np.diff(window)) + 1
    for rows in np.split(np.arange(history.shape[0]), bounds):
        if rows.size:
            out[rows] = predictor.predict(history[rows])
    return out
