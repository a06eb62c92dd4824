"""The Predictor protocol every model implements, and load_predictor() to get one by name."""

from __future__ import annotations

from typing import Callable, Protocol, runtime_checkable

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


def _constant_velocity(k: int) -> Callable[..., Predictor]:
    def make(split: str | None = None) -> Predictor:
        from ecas_mj.prediction.constant_velocity import ConstantVelocity

        return ConstantVelocity(average_steps=k)

    return make


def _learned(model: str) -> Callable[..., Predictor]:
    def make(split: str | None = None) -> Predictor:
        from ecas_mj.prediction.sr_lstm import SRLSTMPredictor
        from ecas_mj.prediction.train import load_model, weights_path

        if split is None:
            raise ValueError(f"{model} needs split= (the leave-one-out split it was trained for: eth, hotel, univ, zara1, zara2)")
        path = weights_path(model, split)
        if not path.is_file():
            raise FileNotFoundError(f"{path}: no shipped {model} weights for split {split!r}; train them with "
                                    f"`ecas-mj predict train --model {model} --split {split}`")
        return SRLSTMPredictor(load_model(path), name=model)

    return make


# name -> factory(split)
_REGISTRY: dict[str, Callable[..., Predictor]] = {
    "cv": _constant_velocity(1),
    "cv-avg2": _constant_velocity(2),
    "cv-avg3": _constant_velocity(3),
    "lstm": _learned("lstm"),
    "sr-lstm": _learned("sr-lstm"),
}


def available_predictors() -> list[str]:
    return sorted(_REGISTRY)


def register_predictor(name: str, factory: Callable[..., Predictor]) -> None:
    """Add a model to load_predictor(); ``factory(split)`` builds it."""
    _REGISTRY[name] = factory


def load_predictor(name: str, split: str | None = None) -> Predictor:
    """A predictor by name (``cv``, ``cv-avg2``, ...); learned models take the split they were trained for."""
    if name not in _REGISTRY:
        raise ValueError(f"unknown predictor {name!r}; expected one of {', '.join(available_predictors())}")
    return _REGISTRY[name](split=split)
