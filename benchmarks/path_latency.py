"""Latency of the loop's path planner on the inputs of real re-plans, the code on the path against an older revision.

    ECAS_MJ_DATA=../shared/datasets/eth_ucy python benchmarks/path_latency.py [--windows students003@70.4s ...]
        [--old a8898ba~1] [--repeats 3]

Rides each window (``scene@t0`` of ``benchmark_windows(per_scene=10, seed=0)``) once with the default
configuration and the time-aware planner (``planning.planner=temporal``), recording the arguments of every call of the planner the
loop's planning stage makes (``planning.registry.make_planner``); then times ``plan_temporal`` on them, in
this process and interleaved, as the code on the path has it ("new") and as
``ecas_mj/planning/temporal.py`` was at git revision ``--old`` ("old", loaded from ``git show``; the rest
of the package is today's), each call with the same seeded generator. CPU time (``time.process_time``);
median and p95 per call, and the largest difference between the two versions' paths and candidates.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import ecas_mj.planning.candidates as candidates
from ecas_mj.config import RunConfig, with_overrides
from ecas_mj.loop import run
from ecas_mj.planning import temporal
from ecas_mj.scenarios import benchmark_windows
from _table import module_at, progress  # noqa: E402  (benchmarks/_table.py; run as python benchmarks/NAME.py)

WINDOWS = ("students003@70.4s", "students003@24.7s", "crowds_zara02@8.3s", "biwi_eth@93.6s", "crowds_zara01@201.3s",
           "biwi_hotel@138.2s", "students003@162.7s", "crowds_zara02@276.7s")


def ride_windows(windows: list[str], planner: str) -> None:
    """Ride each window (``scene@t0`` of ``benchmark_windows(per_scene=10, seed=0)``) once with the default
    configuration and ``planner``, no video (the planner's calls are recorded by whoever wraps them)."""
    specs = {w.label(): w for w in benchmark_windows(per_scene=10, seed=0)}
    missing = [w for w in windows if w not in specs]
    if missing:
        raise SystemExit(f"no window {missing} among the closed-loop benchmark's (seed 0, 10 a scene)")
    for w in progress(windows, "recording rides"):
        run(with_overrides(RunConfig(scenario=specs[w]), {"video.enabled": False, "planning.planner": planner}))


def record(windows: list[str]) -> list[tuple]:
    """(start, goal, prediction, bounds, config, speed) of every planner call of the loop in each window."""
    calls, original = [], candidates.make_planner

    def recording(name, config=None):
        planner = original(name, config)

        def plan(start, goal, prediction, bounds, static=None, cfg=None, rng=None, *, speed=None):
            calls.append((np.array(start), np.array(goal), np.array(prediction), np.array(bounds),
                          cfg if cfg is not None else planner.config, speed))
            return planner(start, goal, prediction, bounds, static, cfg, rng, speed=speed)

        plan.name, plan.config = planner.name, planner.config
        return plan

    candidates.make_planner = recording
    try:
        ride_windows(windows, "temporal")
    finally:
        candidates.make_planner = original
    return calls


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--windows", nargs="+", default=list(WINDOWS))
    parser.add_argument("--old", default="a8898ba~1", help="git revision of the old temporal.py")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    calls = record(args.windows)
    old = module_at(args.old, "ecas_mj/planning/temporal.py", "temporal_old")
    versions = {"old": old.plan_temporal, "new": temporal.plan_temporal}

    def plan(fn, call, i):
        start, goal, prediction, bounds, cfg, speed = call
        return fn(start, goal, prediction, bounds, None, cfg, np.random.default_rng(i), speed=speed)

    worst = 0.0
    for i, call in enumerate(calls):  # compiled / warmed up, and the outputs compared
        a, b = (plan(fn, call, i) for fn in versions.values())
        for x, y in zip([a.path] + a.info["candidates"], [b.path] + b.info["candidates"]):
            worst = max(worst, np.inf if x.shape != y.shape else float(np.abs(x - y).max(initial=0.0)))
    times = {name: [] for name in versions}
    for _ in progress(range(args.repeats), "timing rounds"):
        for i, call in enumerate(calls):
            for name, fn in versions.items():
                t0 = time.process_time()
                plan(fn, call, i)
                times[name].append((time.process_time() - t0) * 1e3)
    peds = np.mean([c[2].shape[0] for c in calls])
    print(f"{len(args.windows)} windows, {len(calls)} re-plans, {peds:.0f} pedestrians perceived on average; "
          f"old = {args.old}\n")
    print("| planner call | old median / p95 [ms CPU] | new median / p95 [ms CPU] | median speed-up |")
    print("| --- | --- | --- | --- |")
    o, n = np.array(times["old"]), np.array(times["new"])
    print(f"| `plan_temporal` | {np.median(o):.2f} / {np.percentile(o, 95):.2f} | **{np.median(n):.2f}** / "
          f"{np.percentile(n, 95):.2f} | {np.median(o) / np.median(n):.2f}x |")
    print(f"\nlargest difference old - new (paths and candidates): {worst:.3g} m")


if __name__ == "__main__":
    main()
