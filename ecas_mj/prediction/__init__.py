"""Pedestrian trajectory prediction: predictors, their training windows, training and evaluation."""

from ecas_mj.prediction.base import Predictor
from ecas_mj.prediction.registry import available_predictors, load_predictor

__all__ = ["Predictor", "available_predictors", "load_predictor"]
