"""Prediction under perception noise: what the predictors make of noisy, gappy histories, raw, filtered, smoothed.

    ECAS_MJ_DATA=../shared/datasets/eth_ucy python benchmarks/prediction_noise.py
        [--noise 0.05 0.1 0.2] [--miss 0.0 0.2] [--models cv sr-lstm] [--splits ...] [--seed 0] [--json FILE]

In the loop, perception adds Gaussian noise to each detected coordinate and drops detections at random; the
track filter (``ecas_mj.perception.TrackFilter``) sits between the detections and the predictor. This script
measures, on the test windows of ``benchmarks/prediction.py`` (Social-GAN windows, >= 2 agents, scored on the
agents against their true future), each predictor fed:

- ``clean``: the true history (the prediction table's numbers);
- ``raw``: the noisy detections as they are (a missed step NaN);
- ``filtered``: the track filter's estimate at each step, as it came (what the loop fed the predictor
  before the smoother);
- ``smoothed``: the same tracks smoothed over the whole observed history (``TrackFilter.smoothed``: what the
  loop feeds it now).

Every pedestrian of a window (agents and neighbours) is one track, begun at their first detection of the
window's 3.2 s (the loop's tracks are often older: this is the harder case); a pedestrian never detected,
or whose track was dropped by the end (missed for longer than ``coast_s``), is left out of every history (the loop
would not predict them either). The noise and misses are drawn
once per split and level (``--seed``), the same for every model and history. Cells: ADE / FDE [m], and the
p90 displacement error 1.2 s ahead, pooled over the splits (every window alike).
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np
import torch

from ecas_mj.data import OBS_LEN, SPLITS, split_test_dt
from ecas_mj.perception import TrackFilter, TrackFilterConfig
from ecas_mj.prediction.base import predict_windows
from ecas_mj.prediction.metrics import displacement
from ecas_mj.prediction.registry import load_predictor
from ecas_mj.prediction.windows import load_split
from _table import progress  # noqa: E402  (benchmarks/_table.py; run as python benchmarks/NAME.py)

HISTORIES = ("clean", "raw", "filtered", "smoothed")


def noisy_histories(history: np.ndarray, noise: float, miss: float, dt: float, rng: np.random.Generator,
                    tracks: TrackFilterConfig = TrackFilterConfig()) -> dict:
    """(M, OBS_LEN, 2) true histories -> {name: (M, OBS_LEN, 2)} for every entry of HISTORIES (``tracks``: the
    filter's settings, the loop's by default)."""
    raw = history + rng.normal(0.0, noise, history.shape)
    raw[rng.random(history.shape[:2]) < miss] = np.nan
    rows = np.arange(len(history))
    tracks = TrackFilter(tracks, measurement_std=noise, keep=OBS_LEN)
    filtered = np.full_like(history, np.nan)
    for k in range(OBS_LEN):
        seen = np.isfinite(raw[:, k, 0])
        ids, xy = tracks.update(k * dt, rows[seen], raw[seen, k])
        filtered[ids, k] = xy
    return {"clean": history, "raw": raw, "filtered": filtered, "smoothed": tracks.smoothed(rows, OBS_LEN)}


def tracked(histories: dict) -> np.ndarray:
    """(M,) bool: the rows the loop would predict, in every history alike: detected at least once, and their track
    live at the end (not dropped after ``coast_s`` of misses)."""
    return np.isfinite(histories["raw"][..., 0]).any(1) & np.isfinite(histories["smoothed"][:, -1, 0])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--noise", nargs="+", type=float, default=[0.05, 0.1, 0.2], help="m, std per coordinate")
    parser.add_argument("--miss", nargs="+", type=float, default=[0.0, 0.2], help="probability a detection is missed")
    parser.add_argument("--models", nargs="+", default=["cv", "sr-lstm"])
    parser.add_argument("--splits", nargs="+", default=list(SPLITS), choices=list(SPLITS))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--data-dir", default=None)
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    torch.set_num_threads(1)
    print(f"machine: {platform.processor() or platform.machine()}, {torch.get_num_threads()} torch thread(s); "
          f"date {time.strftime('%Y-%m-%d %H:%M')}\n")
    levels = [(n, m) for n in args.noise for m in args.miss]
    errors: dict = {}  # (noise, miss, model, history) -> list of (agents, 12) arrays
    for split in progress(args.splits, "splits"):
        batch = load_split(split, "test", args.data_dir, 2)
        predictors = {model: load_predictor(model, split=split) for model in args.models}
        agents = batch.is_agent
        clean: dict = {}  # model -> (M, 12, 2) its prediction from the true histories (one per split)
        for li, (noise, miss) in enumerate(levels):
            rng = np.random.default_rng([args.seed, SPLITS.index(split), li])
            histories = noisy_histories(batch.history, noise, miss, split_test_dt(split), rng)
            keep = tracked(histories)
            scored = agents[keep]
            for model, predictor in predictors.items():
                for name, history in histories.items():
                    if name == "clean":  # every pedestrian's true history, as in the prediction table
                        if model not in clean:
                            clean[model] = predict_windows(predictor, batch.history, batch.window)
                        pred = clean[model][keep]
                    else:
                        pred = predict_windows(predictor, history[keep], batch.window[keep])
                    errors.setdefault((noise, miss, model, name), []).append(
                        displacement(pred[scored], batch.future[keep][scored]))
    print("| noise [m] | misses | model | " + " | ".join(HISTORIES) + " |")
    print("| --- | --- | --- |" + " --- |" * len(HISTORIES))
    results = []
    for noise, miss in levels:
        for model in args.models:
            cells = []
            for name in HISTORIES:
                e = np.concatenate(errors[(noise, miss, model, name)])
                ade, fde, p90 = float(e.mean()), float(e[:, -1].mean()), float(np.quantile(e[:, 2], 0.9))
                results.append({"noise_m": noise, "miss": miss, "model": model, "history": name, "n": int(len(e)),
                                "ade": ade, "fde": fde, "p90_1.2s": p90})
                cells.append(f"{ade:.3f} / {fde:.3f} / {p90:.2f}")
            print(f"| {noise:g} | {miss:.0%} | {model} | " + " | ".join(cells) + " |", flush=True)
    print("\ncells: ADE / FDE / p90 error 1.2 s ahead [m], pooled over the splits' test windows")
    if args.json:
        args.json.write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()
