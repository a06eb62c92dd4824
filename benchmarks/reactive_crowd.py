"""Reacting crowds without the scooter: how far each library's pedestrians stray from their recording.

    ECAS_MJ_DATA=../shared/datasets/eth_ucy python benchmarks/reactive_crowd.py [--per-scene 10] [--models orca social-force]

On the closed-loop benchmark's windows (``benchmark_windows(per_scene, seed=0)``), each crowd model
(``ecas_mj.sim.reactive.ReactiveCrowd``) steps the window's pedestrians over the ride's time limit with
nobody else there; per model: the deviation from the recording over every pedestrian at every step
(mean, p95, max), the pairs closer than two body radii (centre to centre) per step among those
there a step before (one who appears does so where the recording has them), against the recording's
own (all pairs), the closest such pair, and the wall time of one crowd step.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from _table import fmt, progress  # noqa: E402  (benchmarks/_table.py; run as python benchmarks/NAME.py)
from ecas_mj.scenarios import benchmark_windows, build_setup, default_time_limit
from ecas_mj.sim.reactive import MODELS, ReactiveConfig, ReactiveCrowd


def _pairs(xy: np.ndarray) -> np.ndarray:
    """(n (n-1) / 2,) m: centre distances of every pair."""
    if len(xy) < 2:
        return np.zeros(0)
    i, j = np.triu_indices(len(xy), 1)
    return np.hypot(*(xy[i] - xy[j]).T)


def ride_window(spec, model: str, config: ReactiveConfig, horizon_s: float | None) -> dict:
    setup = build_setup(spec)
    crowd = ReactiveCrowd(setup.crowd, config, model)
    duration = horizon_s or default_time_limit(setup.start, setup.goal, setup.speed)
    touch = 2 * config.pedestrian_radius_m
    overlaps = recorded_overlaps = steps = 0
    closest = np.inf
    before: set = set()
    for t in np.arange(0.0, duration + 1e-9, config.step_s):
        crowd.advance(float(t))
        ids, xy = crowd.positions()
        stayed = np.isin(ids, list(before))  # (one who appears does so where the recording has them: maybe on someone)
        before = set(ids.tolist())
        d = _pairs(xy[stayed])
        overlaps += int(np.sum(d < touch - 1e-3))
        closest = min(closest, float(d.min()) if d.size else np.inf)
        recorded_overlaps += int(np.sum(_pairs(setup.crowd.observe(float(t))[1]) < touch - 1e-3))
        steps += 1
    return {"deviation": crowd.deviations(), "overlaps": overlaps, "recorded_overlaps": recorded_overlaps,
            "steps": steps, "closest": closest, "step_ms": np.asarray(crowd.step_ms)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--per-scene", type=int, default=10, help="benchmark windows per scene (5 scenes)")
    parser.add_argument("--seed", type=int, default=0, help="the windows' seed")
    parser.add_argument("--models", nargs="+", default=list(MODELS), choices=MODELS)
    parser.add_argument("--horizon", type=float, default=None, help="s per window (default: the ride's time limit)")
    parser.add_argument("--data-dir", default=None)
    parser.add_argument("--set", nargs="*", default=[], metavar="FIELD=VALUE", dest="overrides",
                        help="fields of the crowd's config (world.reactive, docs/config.md), e.g. orca_time_horizon_s=1")
    args = parser.parse_args()
    specs = benchmark_windows(per_scene=args.per_scene, seed=args.seed, data_dir=args.data_dir)
    config = dataclasses.replace(ReactiveConfig(), **{k: float(v) if "." in v else int(v) for k, v in
                                                    (item.split("=", 1) for item in args.overrides)})
    rows = []
    for model in args.models:
        wall = time.perf_counter()
        results = [ride_window(spec, model, config, args.horizon)
                   for spec in progress(specs, f"{model}: windows", total=len(specs))]
        dev = np.concatenate([r["deviation"] for r in results])
        step_ms = np.concatenate([r["step_ms"] for r in results])
        steps = sum(r["steps"] for r in results)
        rows.append([model, len(specs), f"{dev.size}", fmt(float(dev.mean())), fmt(float(np.percentile(dev, 95))),
                     fmt(float(dev.max())), fmt(sum(r["overlaps"] for r in results) / steps, 3),
                     fmt(sum(r["recorded_overlaps"] for r in results) / steps, 3),
                     fmt(min(r["closest"] for r in results)), fmt(float(step_ms.mean())),
                     fmt(float(np.percentile(step_ms, 95))), fmt(time.perf_counter() - wall, 0)])
    header = ["model", "windows", "samples", "dev mean m", "dev p95 m", "dev max m", "overlaps/step",
              "recorded overlaps/step", "closest pair m", "step ms", "step p95 ms", "wall s"]
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    for row in rows:
        print("| " + " | ".join(str(v) for v in row) + " |")


if __name__ == "__main__":
    main()
