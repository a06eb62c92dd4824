"""Latency of the timed speed plan (and of the joint space-time search) on the inputs of real re-plans.

    ECAS_MJ_DATA=../shared/datasets/eth_ucy python benchmarks/speed_plan_latency.py [--window students003@70.4s]
        [--window-seeds 0] [--predictor oracle] [--repeats 5]

Rides one closed-loop benchmark window once, recording every call of ``plan_speed`` the loop makes
(each candidate path of each re-plan, with its pedestrians and speeds), then times ``plan_speed``
on those recorded inputs again, ``--repeats`` passes, and ``plan_spacetime`` once per re-plan (when
the package has it). Prints the median and p95 per call and per re-plan. Run it at two commits on the
same machine in the same hour to compare implementations (the inputs are the same: runs are deterministic).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import ecas_mj.planning.reference as reference
from ecas_mj.config import RunConfig, with_overrides
from ecas_mj.loop import run
from ecas_mj.scenarios import benchmark_windows
from _table import progress  # noqa: E402  (benchmarks/_table.py; run as python benchmarks/NAME.py)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--window", default="students003@70.4s", help="scene@t0 as in the closed-loop tables")
    parser.add_argument("--window-seeds", nargs="+", type=int, default=[0])
    parser.add_argument("--predictor", default="oracle")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--data-dir", default=None)
    args = parser.parse_args()
    spec = next((w for seed in args.window_seeds for w in benchmark_windows(per_scene=10, seed=seed, data_dir=args.data_dir)
                 if w.label() == args.window), None)
    if spec is None:
        parser.error(f"no window {args.window!r} among the windows of seeds {args.window_seeds}")

    calls: list[tuple] = []
    original = reference.plan_speed

    def recording(*a, **kw):
        calls.append((a, kw))
        return original(*a, **kw)

    reference.plan_speed = recording
    try:
        result = run(with_overrides(RunConfig(scenario=spec), {"prediction.model": args.predictor, "video.enabled": False}))
    finally:
        reference.plan_speed = original
    replans = [e for e in result.perception if e.get("speed_plan") is not None]
    print(f"{args.window} ({args.predictor}): {len(calls)} speed plans in {len(replans)} re-plans, "
          f"{np.mean([len(e['ids']) for e in replans]):.0f} pedestrians perceived on average")

    original(*calls[0][0], **calls[0][1])  # compiled / warmed up before timing
    per_call = []
    for _ in progress(range(args.repeats), "timing rounds"):
        for a, kw in calls:
            t0 = time.perf_counter()
            original(*a, **kw)
            per_call.append((time.perf_counter() - t0) * 1e3)
    per_call = np.array(per_call)
    per_replan = per_call.sum() / args.repeats / max(len(replans), 1)
    print(f"plan_speed: median {np.median(per_call):.2f} ms, p95 {np.percentile(per_call, 95):.2f} ms a call; "
          f"{per_replan:.1f} ms a re-plan ({len(calls) / max(len(replans), 1):.1f} candidates)")

    try:
        from ecas_mj.planning.spacetime import plan_spacetime
    except ImportError:
        return
    rows = result.records
    goal = np.asarray(result.setup.goal, float)
    start = np.asarray(result.setup.start, float)
    axis = (goal - start) / np.hypot(*(goal - start))
    inputs = []
    for e in replans:
        j = int(np.argmin(np.abs(rows["t"] - e["t"])))
        inputs.append((np.array([rows["x"][j], rows["y"][j]]), e["prediction"], max(float(rows["speed"][j]), 0.0)))
    plan_spacetime(inputs[0][0], (goal, axis), inputs[0][1], inputs[0][2], result.setup.speed, result.setup.bounds)
    joint = []
    for q, pred, v in inputs:
        t0 = time.perf_counter()
        plan_spacetime(q, (goal, axis), pred, v, result.setup.speed, result.setup.bounds)
        joint.append((time.perf_counter() - t0) * 1e3)
    print(f"plan_spacetime: median {np.median(joint):.2f} ms, p95 {np.percentile(joint, 95):.2f} ms a re-plan")


if __name__ == "__main__":
    main()
