"""Latency of the candidate preparation and the timed speed plan on the inputs of real re-plans, old code against new.

    ECAS_MJ_DATA=../shared/datasets/eth_ucy python benchmarks/speed_plan_latency.py [--window students003@70.4s ...]
        [--predictor oracle] [--repeats 5] [--old eefb9c6]

Rides each closed-loop benchmark window once (the code on the path), recording the inputs of every
re-plan's ``rideable_paths`` (the candidates as ridden) and ``choose_reference`` (each candidate's
reference and timed speed plan, ``plan_speed``, and the choice), then times both, ``--repeats`` passes, in
this process and interleaved, with the code on the path ("new") and with ``ecas_mj.planning.rideable``,
``reference`` and ``speed`` as they were at git revision ``--old`` ("old", loaded from ``git show``; the
rest of the package is today's). CPU time (``time.process_time``); median and p95 per re-plan, and per
``plan_speed`` call. Also the largest difference between the two versions' outputs: ridden paths, the
chosen candidate, its plan's t, s, v, a and cost, and its reference. Then ``plan_spacetime`` (the joint
space-time search, new code only) once per re-plan of the first window.
"""

from __future__ import annotations

import argparse
import importlib
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

import ecas_mj.planning.candidates as candidates
import ecas_mj.planning.reference as reference
import ecas_mj.planning.rideable as rideable
import ecas_mj.planning.speed as speed
from ecas_mj.config import RunConfig, with_overrides
from ecas_mj.loop import run
from ecas_mj.scenarios import benchmark_windows
from _table import progress  # noqa: E402  (benchmarks/_table.py; run as python benchmarks/NAME.py)

ROOT = Path(__file__).resolve().parents[1]


def old_modules(rev: str):
    """(rideable, reference, speed) as at git revision ``rev``: written to a cache folder as a package of
    their own (the numba cache there survives runs), importing each other, the rest from ecas_mj."""
    pkg = Path.home() / ".cache" / "ecas_mj_old" / f"old_{rev}"
    pkg.mkdir(parents=True, exist_ok=True)
    name = pkg.name
    for mod in ("speed", "reference", "rideable"):
        src = subprocess.run(["git", "-C", str(ROOT), "show", f"{rev}:ecas_mj/planning/{mod}.py"], check=True,
                             capture_output=True, text=True).stdout
        for other in ("speed", "reference", "rideable"):
            src = src.replace(f"from ecas_mj.planning.{other} import", f"from {name}.{other} import")
        path = pkg / f"{mod}.py"
        if not path.exists() or path.read_text() != src:
            path.write_text(src)
    (pkg / "__init__.py").touch()
    sys.path.insert(0, str(pkg.parent))
    return tuple(importlib.import_module(f"{name}.{m}") for m in ("rideable", "reference", "speed"))


def record(window: str, predictor: str, data_dir: str | None) -> tuple[list[tuple], object]:
    """(rideable_paths args, kwargs, choose_reference args, kwargs) of every re-plan of one ride, and the ride."""
    spec = next((w for per, seed in ((10, 0), (2, 0)) for w in benchmark_windows(per_scene=per, seed=seed,
                                                                                    data_dir=data_dir)
                 if w.label() == window), None)
    if spec is None:
        raise SystemExit(f"no window {window!r} among the benchmark's windows (seed 0, 10 or 2 a scene)")
    calls, ride = [], []
    orig_ride, orig_choose = candidates.rideable_paths, candidates.choose_reference

    def ride_rec(*a, **kw):
        ride.append((a, kw))
        return orig_ride(*a, **kw)

    def choose_rec(*a, **kw):
        calls.append((*ride[-1], a, kw))
        return orig_choose(*a, **kw)

    candidates.rideable_paths, candidates.choose_reference = ride_rec, choose_rec
    try:
        result = run(with_overrides(RunConfig(scenario=spec), {"prediction.model": predictor, "video.enabled": False}))
    finally:
        candidates.rideable_paths, candidates.choose_reference = orig_ride, orig_choose
    return calls, result


def difference(a, b) -> float:
    """Largest absolute difference between two (ref, plan, index) results (inf: different choice or shapes)."""
    (ra, pa, ia), (rb, pb, ib) = a, b
    if ia != ib or pa.forbidden != pb.forbidden:
        return np.inf
    worst = abs(pa.cost - pb.cost)
    for x, y in ((pa.t, pb.t), (pa.s, pb.s), (pa.v, pb.v), (pa.a, pb.a), (ra.xy, rb.xy), (ra.speed, rb.speed),
                 (ra.t, rb.t)):
        if x.shape != y.shape:
            return np.inf
        worst = max(worst, float(np.abs(x - y).max(initial=0.0)))
    return worst


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--window", nargs="+", default=["students003@70.4s"], help="scene@t0 as in the closed-loop tables")
    parser.add_argument("--predictor", default="oracle")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--old", default="eefb9c6", help="git revision of the old code")
    parser.add_argument("--data-dir", default=None)
    args = parser.parse_args()
    old_ride, old_ref, old_speed = old_modules(args.old)
    rides = [record(w, args.predictor, args.data_dir) for w in args.window]
    calls = [c for ride_calls, _ in rides for c in ride_calls]
    n_plans = sum(len(c[2][0]) for c in calls)
    print(f"{', '.join(args.window)} ({args.predictor}): {len(calls)} re-plans, {n_plans / len(calls):.1f} candidates "
          f"each, {np.mean([len(c[2][2]) for c in calls]):.0f} pedestrians perceived on average")

    versions = {"old": (old_ride.rideable_paths, old_ref.choose_reference, old_ref),
                "new": (rideable.rideable_paths, reference.choose_reference, reference)}
    ride_diff, plan_diff = 0.0, 0.0
    for ra, rkw, ca, ckw in calls:  # compiled / warmed up, and the outputs compared
        out = {}
        for name, (ride, choose, _) in versions.items():
            ridden = ride(*ra, **rkw)
            out[name] = (ridden, choose(ridden, *ca[1:], **ckw), choose(*ca, **ckw))
        for x, y in zip(out["old"][0], out["new"][0]):
            ride_diff = max(ride_diff, np.inf if x.shape != y.shape else float(np.abs(x - y).max(initial=0.0)))
        plan_diff = max(plan_diff, difference(out["old"][1], out["new"][1]), difference(out["old"][2], out["new"][2]))

    times = {(v, part): [] for v in versions for part in ("ride", "choose", "plan_speed")}
    for _ in progress(range(args.repeats), "timing rounds"):
        for ra, rkw, ca, ckw in calls:
            for name, (ride, choose, mod) in versions.items():
                t0 = time.process_time()
                ride(*ra, **rkw)
                t1 = time.process_time()
                choose(*ca, **ckw)
                t2 = time.process_time()
                times[name, "ride"].append((t1 - t0) * 1e3)
                times[name, "choose"].append((t2 - t1) * 1e3)
    # plan_speed alone, per call, on the inputs choose_reference gives it
    speed_calls = []
    original = reference.plan_speed

    def grab(*a, **kw):
        speed_calls.append((a, kw))
        return original(*a, **kw)

    reference.plan_speed = grab
    try:
        for _, _, ca, ckw in calls:
            reference.choose_reference(*ca, **ckw)
    finally:
        reference.plan_speed = original
    for _ in range(args.repeats):
        for a, kw in speed_calls:
            for name, fn in (("old", old_speed.plan_speed), ("new", speed.plan_speed)):
                t0 = time.process_time()
                fn(*a, **kw)
                times[name, "plan_speed"].append((time.process_time() - t0) * 1e3)

    print("\n| part | one call | old median / p95 [ms CPU] | new median / p95 [ms CPU] | median speed-up |")
    print("| --- | --- | --- | --- | --- |")
    for part, what in (("ride", "re-plan: `rideable_paths`"), ("choose", "re-plan: `choose_reference` (all candidates)"),
                       ("plan_speed", "candidate: `plan_speed`")):
        o, n = np.array(times["old", part]), np.array(times["new", part])
        print(f"| {what} | {len(o) // args.repeats} calls | {np.median(o):.2f} / {np.percentile(o, 95):.2f} | "
              f"**{np.median(n):.2f}** / {np.percentile(n, 95):.2f} | {np.median(o) / np.median(n):.1f}x |")
    both_o = np.array(times["old", "ride"]) + np.array(times["old", "choose"])
    both_n = np.array(times["new", "ride"]) + np.array(times["new", "choose"])
    print(f"| re-plan: both | {len(both_o) // args.repeats} calls | {np.median(both_o):.2f} / "
          f"{np.percentile(both_o, 95):.2f} | **{np.median(both_n):.2f}** / {np.percentile(both_n, 95):.2f} | "
          f"{np.median(both_o) / np.median(both_n):.1f}x |")
    print(f"\nlargest difference old - new: ridden paths {ride_diff:.3g} m; chosen plan and reference "
          f"(index, t, s, v, a, cost, xy, speed, t) {plan_diff:.3g}")

    spacetime(rides[0][1])


def spacetime(result) -> None:
    """The joint space-time search (``plan_spacetime``, new code only) once per re-plan of the first ride."""
    try:
        from ecas_mj.planning.spacetime import plan_spacetime
    except ImportError:
        return
    rows = result.records
    goal, start = np.asarray(result.setup.goal, float), np.asarray(result.setup.start, float)
    axis = (goal - start) / np.hypot(*(goal - start))
    inputs = []
    for e in (e for e in result.perception if e.get("speed_plan") is not None):
        j = int(np.argmin(np.abs(rows["t"] - e["t"])))
        inputs.append((np.array([rows["x"][j], rows["y"][j]]), e["prediction"], max(float(rows["speed"][j]), 0.0)))
    plan_spacetime(inputs[0][0], (goal, axis), inputs[0][1], inputs[0][2], result.setup.speed, result.setup.bounds)
    joint = []
    for q, pred, v in inputs:
        t0 = time.process_time()
        plan_spacetime(q, (goal, axis), pred, v, result.setup.speed, result.setup.bounds)
        joint.append((time.process_time() - t0) * 1e3)
    print(f"plan_spacetime: median {np.median(joint):.2f} ms, p95 {np.percentile(joint, 95):.2f} ms CPU a re-plan")


if __name__ == "__main__":
    main()
