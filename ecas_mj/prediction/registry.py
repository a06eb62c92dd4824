"""The predictors by name: available_predictors, load_predictor."""

from __future__ import annotations

from typing import Callable

from ecas_mj.prediction.base import Predictor
from ecas_mj.prediction.constant_velocity import ConstantVelocity


def _constant_velocity(k: int) -> Callable[..., Predictor]:
    def make(split: str | None = None) -> Predictor:
        return ConstantVelocity(average_steps=k)

    return make


def _learned(model: str) -> Callable[..., Predictor]:
    def make(split: str | None = None) -> Predictor:
        from ecas_mj.prediction.sr_lstm import SRLSTMPredictor  # torch: imported when a learned model is asked for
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


def load_predictor(name: str, split: str | None = None) -> Predictor:
    """A predictor by name (``cv``, ``cv-avg2``, ...); learned models take the split they were trained for."""
    if name not in _REGISTRY:
        raise ValueError(f"unknown predictor {name!r}; expected one of {', '.join(available_predictors())}")
    return _REGISTRY[name](split=split)
