"""Displacement errors of predicted trajectories: ADE and FDE in metres."""

from __future__ import annotations

import numpy as np


def displacement(pred: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """(M, T, 2), (M, T, 2) -> (M, T) Euclidean error [m] at each step."""
    pred, truth = np.asarray(pred, float), np.asarray(truth, float)
    if pred.shape != truth.shape or pred.shape[-1] != 2:
        raise ValueError(f"prediction {pred.shape} and truth {truth.shape} must both be (M, T, 2)")
    return np.linalg.norm(pred - truth, axis=-1)


def ade(pred: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Average displacement error of each trajectory over its steps, (M,) [m]."""
    return displacement(pred, truth).mean(axis=-1)


def fde(pred: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Final displacement error of each trajectory (last step), (M,) [m]."""
    return displacement(pred, truth)[:, -1]
