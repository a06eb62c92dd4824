"""How far off is a prediction, step by step ahead? Mean and tail (p90, p99) displacement error per horizon.

    ECAS_MJ_DATA=../shared/datasets/eth_ucy python benchmarks/prediction_horizon.py
        [--models cv sr-lstm] [--splits univ zara1 zara2 eth hotel] [--json FILE]

ADE/FDE average over the 4.8 s horizon; a planner that keeps a margin round a predicted pedestrian
needs the error at each time ahead, and its tail rather than its mean: the margin that covers 90% of
the pedestrians 1.2 s ahead is not the one that covers them 3.2 s ahead. Same test windows and
protocol as ``benchmarks/prediction.py`` (Social-GAN windows, >= 2 agents, scored on agents), per
split and pooled over all five (every window alike). Step k is (k + 1) x 0.4 s ahead (0.667 s on
ETH, whose test file is at its own rate: its row says so).
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np
import torch

from ecas_mj.prediction.base import predict_windows
from ecas_mj.prediction.registry import load_predictor
from ecas_mj.data import SPLITS, split_test_dt
from ecas_mj.prediction.windows import load_split
from ecas_mj.prediction.metrics import displacement
from _table import progress  # noqa: E402  (benchmarks/_table.py; run as python benchmarks/NAME.py)

STEPS = (0, 1, 2, 4, 7, 11)  # horizon steps printed (0-based): 0.4, 0.8, 1.2, 2.0, 3.2, 4.8 s at 0.4 s
QUANTILES = (0.9, 0.99)


def step_errors(model: str, split: str, data_dir=None) -> np.ndarray:
    """(n agent windows, 12) [m] displacement error of ``model`` at every predicted step on ``split``'s test windows."""
    batch = load_split(split, "test", data_dir, 2)
    if batch.n_agents == 0:
        raise ValueError(f"split {split}: no test windows with at least 2 agents")
    pred = predict_windows(load_predictor(model, split=split), batch.history, batch.window)
    agents = batch.is_agent
    return displacement(pred[agents], batch.future[agents])


def cells(errors: np.ndarray) -> list[str]:
    """'mean / p90 / p99' at each printed step."""
    out = []
    for k in STEPS:
        e = errors[:, k]
        out.append(" / ".join(f"{v:.2f}" for v in (e.mean(), *np.quantile(e, QUANTILES))))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--models", nargs="+", default=["cv", "sr-lstm"])
    parser.add_argument("--splits", nargs="+", default=list(SPLITS), choices=list(SPLITS))
    parser.add_argument("--data-dir", default=None)
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    torch.set_num_threads(1)

    print(f"machine: {platform.processor() or platform.machine()}, {torch.get_num_threads()} torch thread(s); "
          f"date {time.strftime('%Y-%m-%d')}\n")
    header = " | ".join(f"step {k + 1} ({(k + 1) * 0.4:.1f} s)" for k in STEPS)  # (ETH: 0.667 s a step)
    print(f"| split | model | n | {header} |")
    print("| --- | --- | --- |" + " --- |" * len(STEPS))
    pooled: dict[str, list[np.ndarray]] = {m: [] for m in args.models}
    results: dict = {}
    for split in progress(args.splits, "splits"):
        dt = split_test_dt(split)
        name = split if abs(dt - 0.4) < 1e-9 else f"{split} (steps of {dt:.3g} s)"
        for model in args.models:
            t0 = time.perf_counter()
            e = step_errors(model, split, args.data_dir)
            pooled[model].append(e)
            results[f"{model}@{split}"] = {"n": int(len(e)), "step_dt_s": dt, "mean": e.mean(0).tolist(),
                                           **{f"p{round(q * 100)}": np.quantile(e, q, axis=0).tolist() for q in QUANTILES},
                                           "seconds": time.perf_counter() - t0}
            print(f"| {name} | {model} | {len(e)} | " + " | ".join(cells(e)) + " |", flush=True)
    for model, parts in pooled.items():
        e = np.concatenate(parts)
        print(f"| all (pooled) | {model} | {len(e)} | " + " | ".join(cells(e)) + " |")
    print("\ncells: mean / p90 / p99 displacement error [m] at that time ahead")
    if args.json:
        args.json.write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()
