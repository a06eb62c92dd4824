"""Pedestrian trajectory prediction: ETH/UCY data, predictors and their evaluation."""

from ecas_mj.prediction.base import Predictor, available_predictors, load_predictor

__all__ = ["Predictor", "available_predictors", "load_predictor"]
