"""Latency of one predict() call on one scene instant, as the closed loop makes it every 0.4 s.

    python benchmarks/prediction_latency.py [--split zara1] [--repeats 200]

Scenes of 10, 20, 50 and 70 pedestrians (students003 has 50-70 at once), one torch thread; median and
p95 per model, constant velocity in the same run for comparison. ``predict`` runs SR-LSTM on dense
(N, N) pair tensors up to ``dense_max`` pedestrians and on the edge list above; the rows "dense path"
and "edge-list path" time the same model through each path at every size.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from ecas_mj.prediction import load_predictor
from _table import progress  # noqa: E402  (benchmarks/_table.py; run as python benchmarks/NAME.py)


def scene(n: int, rng: np.random.Generator) -> np.ndarray:
    """n walkers spread over a 20 m x 20 m square (all within the refinement radius of several others)."""
    start = rng.uniform(-10, 10, size=(n, 1, 2))
    v = rng.normal(0, 0.5, size=(n, 1, 2))
    hist = start + v * np.arange(8)[None, :, None]
    hist[: n // 5, :3] = np.nan  # a fifth of them appeared during the history
    return hist


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--split", default="zara1")
    parser.add_argument("--repeats", type=int, default=200)
    parser.add_argument("--models", nargs="+", default=["cv", "lstm", "sr-lstm"])
    parser.add_argument("--no-edges", action="store_true", help="skip SR-LSTM's batched edge-list path (the one predict() used before)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    rng = np.random.default_rng(0)
    print(f"one predict() call, {torch.get_num_threads()} torch thread, split {args.split}, {args.repeats} repeats; "
          f"date {time.strftime('%Y-%m-%d')}\n")
    print("| model | pedestrians | median [ms] | p95 [ms] |")
    print("| --- | --- | --- | --- |")
    scenes = {n: scene(n, rng) for n in (10, 20, 50, 70)}
    for name in progress(args.models, "models"):
        model = load_predictor(name, split=args.split)
        calls = {name: model.predict}
        if name == "sr-lstm" and not args.no_edges:  # each path at every size, for comparison
            dense = load_predictor(name, split=args.split)
            dense.dense_max = 10**6
            calls[f"{name} (dense path)"] = dense.predict
            calls[f"{name} (edge-list path)"] = lambda h, m=model: m.predict_windows(h, np.zeros(h.shape[0], dtype=np.int64))
        for label, call in calls.items():
            for n, hist in scenes.items():
                for _ in range(10):  # warm-up
                    call(hist)
                times = []
                for _ in range(args.repeats):
                    t0 = time.perf_counter()
                    call(hist)
                    times.append((time.perf_counter() - t0) * 1e3)
                print(f"| {label} | {n} | {np.median(times):.2f} | {np.percentile(times, 95):.2f} |", flush=True)


if __name__ == "__main__":
    main()
