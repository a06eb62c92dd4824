"""ADE/FDE of a predictor on the test windows of the leave-one-out splits."""

from __future__ import annotations

import os
import time
from dataclasses import asdict, dataclass

import numpy as np

from ecas_mj.prediction.base import Predictor, predict_windows
from ecas_mj.prediction.registry import load_predictor
from ecas_mj.data import SPLITS
from ecas_mj.prediction.windows import WindowBatch, load_split
from ecas_mj.prediction.metrics import ade, fde


@dataclass(frozen=True)
class SplitScore:
    ade: float  # m, mean over agent windows
    fde: float  # m
    n: int  # evaluated pedestrian windows (one per agent per window)
    seconds: float  # wall time of loading, predicting and scoring


def score_batch(predictor: Predictor, batch: WindowBatch) -> tuple[np.ndarray, np.ndarray]:
    """Per-agent ADE and FDE [m] of ``predictor`` on every window of ``batch``."""
    pred = predict_windows(predictor, batch.history, batch.window)
    agents = batch.is_agent
    return ade(pred[agents], batch.future[agents]), fde(pred[agents], batch.future[agents])


def evaluate(
    model: str,
    splits: list[str] | tuple[str, ...] = SPLITS,
    min_agents: int = 2,
    data_dir: str | os.PathLike | None = None,
    part: str = "test",
    on_split=None,
) -> dict:
    """Score ``model`` on each split; returns ``{"splits": {name: {...}}, "avg": {...}}``.

    The average is the unweighted mean over the splits, as the field reports it. Each split loads
    the model trained for it (constant velocity needs none). ``on_split(name, score)`` is called as each
    split is done (progress).
    """
    results: dict[str, dict] = {}
    for split in splits:
        start = time.perf_counter()
        predictor = load_predictor(model, split=split)
        batch = load_split(split, part, data_dir, min_agents)
        if batch.n_agents == 0:
            raise ValueError(f"split {split}: no {part} windows with at least {min_agents} agents")
        a, f = score_batch(predictor, batch)
        results[split] = asdict(SplitScore(float(a.mean()), float(f.mean()), int(a.size), time.perf_counter() - start))
        if on_split is not None:
            on_split(split, results[split])
    avg = {
        "ade": float(np.mean([r["ade"] for r in results.values()])),
        "fde": float(np.mean([r["fde"] for r in results.values()])),
    }
    return {
        "model": model,
        "part": part,
        "min_agents": min_agents,
        "splits": results,
        "avg": avg,
        "seconds": float(sum(r["seconds"] for r in results.values())),
    }
