"""Val-file diagnostics of predictor recipes (never the test files): the numbers behind the
recipe choices in BENCHMARKS.md's Prediction section.

    python benchmarks/prediction_val.py [--split eth] [--weights FILE ...] [--train VARIANT ...]

For each model: ADE/FDE [m] on the split's val files as they are (0.4 s steps; biwi_eth_val at
its own 0.667 s) and resampled in time by 10/6 (every step 0.667 s, the ETH test scene's timing:
data.resample_scene), each also on its fast agents (mean observed step >= 0.4 m); constant
velocity on the same windows first. ``--train`` first trains the named recipe variants (VARIANTS
below; TrainConfig overrides, 8 epochs, seed 0, no test scoring) into runs/recipes/ and scores
them; an LSTM variant takes about half a minute, an SR-LSTM variant about 9 minutes on one core.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from ecas_mj.prediction.constant_velocity import ConstantVelocity
from ecas_mj.prediction.windows import load_split
from ecas_mj.prediction.metrics import ade, fde
from ecas_mj.prediction.sr_lstm import SRLSTMPredictor
from ecas_mj.prediction.train import TrainConfig, load_model, train
from _table import progress  # noqa: E402  (benchmarks/_table.py; run as python benchmarks/NAME.py)

OLD = dict(time_stretch=(1.0,), window_stride=2, val_at_test_dt=False)  # the recipe of the first weights
VARIANTS = {  # name -> TrainConfig overrides (the shipped recipe is TrainConfig())
    "lstm-old": dict(model="lstm", **OLD),
    "lstm-old-speednorm0.1": dict(model="lstm", **OLD, model_config={"speed_norm_floor": 0.1}),
    "lstm-old-speednorm0.2": dict(model="lstm", **OLD, model_config={"speed_norm_floor": 0.2}),
    "lstm-old-scale0.8-1.8": dict(model="lstm", **OLD, scale_augment=(0.8, 1.8)),
    "lstm-old-ema0.99": dict(model="lstm", **OLD, ema_decay=0.99),
    "lstm-stretch": dict(model="lstm"),
    "lstm-stretch-speednorm0.1": dict(model="lstm", model_config={"speed_norm_floor": 0.1}),
    "lstm-at-test-dt": dict(model="lstm", time_stretch=(1.0,), window_stride=1, train_at_test_dt=True),
    "sr-lstm-old": dict(model="sr-lstm", **OLD),
    "sr-lstm-stretch": dict(model="sr-lstm"),
}
FAST = 0.4  # m per step: "fast" agents


def scores(pred: np.ndarray, batch) -> str:
    a = batch.is_agent
    e, f = ade(pred[a], batch.future[a]), fde(pred[a], batch.future[a])
    speed = np.nanmean(np.linalg.norm(np.diff(batch.history[a], axis=1), axis=-1), axis=1)
    fast = speed >= FAST
    return f"{e.mean():.3f}/{f.mean():.3f} | {e[fast].mean():.3f}/{f[fast].mean():.3f} ({fast.sum()})"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--split", default="eth")
    parser.add_argument("--weights", nargs="*", type=Path, default=[], help="weight files to score")
    parser.add_argument("--train", nargs="*", default=[], choices=list(VARIANTS), help="recipe variants to train and score")
    parser.add_argument("--data-dir", default=None)
    args = parser.parse_args()
    torch.set_num_threads(1)
    models: dict[str, Path] = {str(p): p for p in args.weights}
    for name in progress(args.train, "variants trained"):
        over = dict(VARIANTS[name])
        mc = over.pop("model_config", {})
        cfg = TrainConfig(split=args.split, **over)
        cfg = replace(cfg, model_config=replace(cfg.model_config, **mc))
        out = Path("runs/recipes") / f"{name}_{args.split}.pt"
        t0 = time.perf_counter()
        train(cfg, out=out, data_dir=args.data_dir, progress=False, evaluate_test=False)
        print(f"trained {name} on {args.split} in {time.perf_counter() - t0:.0f} s", flush=True)
        models[name] = out
    sets = {k: load_split(args.split, "val", args.data_dir, 2, (k,)) for k in (1.0, 10 / 6)}
    print(f"\nsplit {args.split}, val files, >= 2 agents a window; ADE/FDE [m] all agents | fast agents "
          f"(mean observed step >= {FAST} m) (count); date {time.strftime('%Y-%m-%d')}\n")
    print("| model | val, own time steps | fast agents | val resampled x10/6 (0.667 s steps) | fast agents |")
    print("| --- | --- | --- | --- | --- |")
    print("| cv | " + " | ".join(scores(ConstantVelocity().predict(b.history), b) for b in sets.values()) + " |")
    for name, path in models.items():
        predictor = SRLSTMPredictor(load_model(path))
        cells = [scores(predictor.predict_windows(b.history, b.window), b) for b in sets.values()]
        print(f"| {name} | " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    main()
