"""Latency of one predict() call on one scene instant, as the closed loop makes it every 0.4 s: the code as it
is against an older revision of ecas_mj/prediction/sr_lstm.py (or of the compiled kernel,
ecas_mj/prediction/sr_lstm_infer.py), in the same run, and their largest difference.

    python benchmarks/prediction_latency.py [--split zara1] [--repeats 200] [--old 98f7508 | --old-kernel REV]

Scenes of 10, 20, 50 and 70 pedestrians (students003 has 50-70 at once), one torch thread. The old module
is read with ``git show REV:ecas_mj/prediction/sr_lstm.py`` (default: the torch version before the numba
kernel) and given the same weights; with ``--old-kernel REV`` the old one is instead
``sr_lstm_infer.py`` at REV on the same weights, wrapped as the current ``SRLSTMPredictor.predict`` wraps
its kernel (compiled once into numba's cache beside a copy of the file); old and new calls alternate, so
that both see the same load. Median and p95 of the wall time and the median CPU time (thread_time) per
call; "max diff" is the largest |new - old| over every predicted coordinate of the scene [m]. Constant
velocity in the same run for scale.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from ecas_mj.prediction import load_predictor
from ecas_mj.prediction.base import check_history
from ecas_mj.prediction.sr_lstm import _extrapolate_gone
from ecas_mj.prediction.train import weights_path
from _table import module_at, progress  # noqa: E402  (benchmarks/_table.py; run as python benchmarks/NAME.py)

OLD_REV = "98f7508"  # the last revision whose predict() ran the torch module (dense (N, N) pair tensors)


def scene(n: int, rng: np.random.Generator) -> np.ndarray:
    """n walkers spread over a 20 m x 20 m square (all within the refinement radius of several others)."""
    start = rng.uniform(-10, 10, size=(n, 1, 2))
    v = rng.normal(0, 0.5, size=(n, 1, 2))
    hist = start + v * np.arange(8)[None, :, None]
    hist[: n // 5, :3] = np.nan  # a fifth of them appeared during the history
    return hist


def old_predictor(rev: str, model_name: str, split: str):
    """The SRLSTMPredictor of ``sr_lstm.py`` at git revision ``rev``, on the shipped weights."""
    module = module_at(rev, "ecas_mj/prediction/sr_lstm.py", f"sr_lstm_{rev}")
    blob = torch.load(weights_path(model_name, split), map_location="cpu", weights_only=True)
    model = module.SRLSTM(module.SRLSTMConfig(**blob["config"]))
    model.load_state_dict(blob["state_dict"])
    return module.SRLSTMPredictor(model.eval(), name=f"{model_name}@{rev}")


class OldKernel:
    """``predict`` of the current SRLSTMPredictor with the compiled kernel of ``sr_lstm_infer.py`` at ``rev``."""

    def __init__(self, rev: str, model_name: str, split: str):
        self.kernel = module_at(rev, "ecas_mj/prediction/sr_lstm_infer.py", f"sr_lstm_infer_{rev}")
        model = load_predictor(model_name, split=split).model
        state = {k: v.detach().cpu().numpy() for k, v in model.state_dict().items()}
        self.weights = self.kernel.SceneWeights.from_state(state, model.cfg)

    def predict(self, history: np.ndarray) -> np.ndarray:
        history = check_history(history)
        return _extrapolate_gone(history, self.kernel.predict_scene(self.weights, history))


def timed(call, hist) -> tuple[float, float]:
    """(wall, CPU) seconds of one call."""
    w0, c0 = time.perf_counter(), time.thread_time()
    call(hist)
    return time.perf_counter() - w0, time.thread_time() - c0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--split", default="zara1")
    parser.add_argument("--repeats", type=int, default=200)
    parser.add_argument("--models", nargs="+", default=["sr-lstm", "lstm"], help="learned models (old vs new)")
    parser.add_argument("--old", default=OLD_REV, help="git revision of the old sr_lstm.py (default: %(default)s)")
    parser.add_argument("--old-kernel", metavar="REV", help="compare against sr_lstm_infer.py at this revision instead")
    parser.add_argument("--sizes", nargs="+", type=int, default=[10, 20, 50, 70])
    args = parser.parse_args()
    torch.set_num_threads(1)
    rng = np.random.default_rng(0)
    scenes = {n: scene(n, rng) for n in args.sizes}
    print(f"one predict() call, {torch.get_num_threads()} torch thread, split {args.split}, {args.repeats} repeats, "
          f"old = {'sr_lstm_infer.py at ' + args.old_kernel if args.old_kernel else 'sr_lstm.py at ' + args.old}; date {time.strftime('%Y-%m-%d %H:%M')} UTC\n")
    print("| model | pedestrians | old median / p95 [ms] | new median / p95 [ms] | old / new CPU median [ms] | speed-up (median) | max diff [m] |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    cv = load_predictor("cv")
    for name in progress(args.models, "models"):
        new = load_predictor(name, split=args.split)
        old = OldKernel(args.old_kernel, name, args.split) if args.old_kernel else old_predictor(args.old, name, args.split)
        for n, hist in scenes.items():
            diff = float(np.abs(new.predict(hist) - old.predict(hist)).max())
            for _ in range(5):  # warm-up (the first call of the new one compiles or loads the kernel)
                new.predict(hist)
                old.predict(hist)
            times = {"old": [], "new": []}
            for _ in range(args.repeats):  # interleaved: both see the same load
                times["old"].append(timed(old.predict, hist))
                times["new"].append(timed(new.predict, hist))
            wall = {k: 1e3 * np.array(v)[:, 0] for k, v in times.items()}
            cpu = {k: 1e3 * np.median(np.array(v)[:, 1]) for k, v in times.items()}
            print(f"| {name} | {n} | {np.median(wall['old']):.2f} / {np.percentile(wall['old'], 95):.2f} | "
                  f"{np.median(wall['new']):.2f} / {np.percentile(wall['new'], 95):.2f} | {cpu['old']:.2f} / {cpu['new']:.2f} | "
                  f"{np.median(wall['old']) / np.median(wall['new']):.1f}x | {diff:.1e} |", flush=True)
    cv_ms = []
    for n, hist in scenes.items():
        cv_ms.append(1e3 * np.median([timed(cv.predict, hist)[0] for _ in range(args.repeats)]))
    print(f"| cv | {' / '.join(map(str, scenes))} | | {' / '.join(f'{t:.2f}' for t in cv_ms)} (median) | | | |")


if __name__ == "__main__":
    main()
