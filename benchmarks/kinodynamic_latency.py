"""Latency of the kinodynamic planner's search on the inputs of real re-plans, the code on the path against an
older revision.

    ECAS_MJ_DATA=../shared/datasets/eth_ucy python benchmarks/kinodynamic_latency.py [--windows students003@70.4s ...]
        [--old REV] [--repeats 3]

Rides each window of `path_latency.py` (``scene@t0`` of ``benchmark_windows(per_scene=10, seed=0)``) once with the default
configuration (``planning.planner=kinodynamic``), recording the arguments of every ``KinodynamicPlanner.plan``
call of the loop and the warm start it began from; then times ``plan`` on them, in this process and
interleaved, as the code on the path has it ("new") and as ``ecas_mj/planning/kinodynamic.py`` was at git
revision ``--old`` ("old", loaded from ``git show``; the rest of the package is today's), each call from
the recorded warm start. CPU time (``time.process_time``); median and p95 per call, by how many pedestrians
were perceived; and how the two versions' plans compare: equal to the bit, the same first re-plan period (what
gets ridden before the next plan), the same cost. The old module gets the recorded configuration with its own
defaults wherever the recording has today's (a field a run overrode is passed on).

How good the search is: each plan's cost against the cheapest of the plans found (old, new, and today's search
with a beam of ``--reference-beam`` nodes, default 2000): the geometric mean of (cost + 1) / (cheapest + 1) and
the share of re-plans whose plan costs 1.2x and 2x the cheapest (a beam that lost the ride the cheapest found).
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from ecas_mj.planning import kinodynamic
from _table import module_at, progress  # noqa: E402  (benchmarks/_table.py; run as python benchmarks/NAME.py)
from path_latency import WINDOWS, ride_windows  # noqa: E402  (the same windows, ridden the same way)


def record(windows: list[str]) -> list[dict]:
    """Every plan call of the loop in each window: the planner's construction, its warm start and arguments."""
    calls = []
    cls = kinodynamic.KinodynamicPlanner
    init, plan = cls.__init__, cls.plan

    def recording_init(self, config, goal, axis, bounds):
        init(self, config, goal, axis, bounds)
        self._built = (config, np.array(goal), np.array(axis), np.array(bounds))

    def recording_plan(self, *args):
        calls.append({"built": self._built, "warm": self._warm, "args": [np.array(a) if isinstance(a, np.ndarray) else a
                                                                          for a in args]})
        return plan(self, *args)

    cls.__init__, cls.plan = recording_init, recording_plan
    try:
        ride_windows(windows, "kinodynamic")
    finally:
        cls.__init__, cls.plan = init, plan
    return calls


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--windows", nargs="+", default=list(WINDOWS))
    parser.add_argument("--old", default="HEAD", help="git revision of the old kinodynamic.py")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--reference-beam", type=int, default=2000, help="the beam of the search that prices the others")
    args = parser.parse_args()
    calls = record(args.windows)
    old = module_at(args.old, "ecas_mj/planning/kinodynamic.py", "kinodynamic_old")

    new_defaults = kinodynamic.KinodynamicConfig()

    def configured(module, config, **changes):
        """The recorded configuration for ``module``: its own defaults where the recording has today's."""
        fields = {f.name for f in dataclasses.fields(module.KinodynamicConfig)}
        kept = {name: getattr(config, name) for name in fields
                if hasattr(config, name) and getattr(config, name) != getattr(new_defaults, name, None)}
        return module.KinodynamicConfig(**{**kept, **changes})

    def planners(module, **changes):
        cache = {}
        for call in calls:
            key = id(call["built"])
            if key not in cache:
                config, goal, axis, bounds = call["built"]
                cache[key] = module.KinodynamicPlanner(configured(module, config, **changes), goal, axis, bounds)
        return cache

    modules = {"old": old, "new": kinodynamic}
    built = {name: planners(module) for name, module in modules.items()}
    built["reference"] = planners(kinodynamic, beam=args.reference_beam)

    def plan(name, call):
        planner = built[name][id(call["built"])]
        planner._warm = call["warm"]
        return planner.plan(*call["args"])

    unequal = first_unequal = cost_unequal = 0
    cost_diff = 0.0
    costs = {name: [] for name in built}
    for call in progress(calls, "plans compared"):  # compiled / warmed up, and the outputs compared
        (a, info_a), (b, info_b) = plan("old", call), plan("new", call)
        costs["old"].append(info_a["cost"])
        costs["new"].append(info_b["cost"])
        costs["reference"].append(plan("reference", call)[1]["cost"])
        fields = ("t", "x", "y", "yaw", "v", "kappa")
        unequal += not all(np.array_equal(getattr(a, f), getattr(b, f)) for f in fields + ("a", "controls"))
        # what gets ridden: the first re-plan period (its substeps), the pose and speed the tracker follows
        n = a.t.size // max(a.controls.size, 1) + 1
        first_unequal += not all(np.allclose(getattr(a, f)[:n], getattr(b, f)[:n], rtol=0, atol=1e-9)
                                 for f in ("x", "y", "yaw", "v"))
        diff = abs(info_a["cost"] - info_b["cost"]) / max(abs(info_a["cost"]), 1e-9)
        cost_unequal += diff > 1e-9
        cost_diff = max(cost_diff, diff)
    times = {name: [] for name in modules}
    for _ in progress(range(args.repeats), "timing rounds"):
        for call in calls:
            for name in modules:
                t0 = time.process_time()
                plan(name, call)
                times[name].append((time.process_time() - t0) * 1e3)
    peds = np.array([len(c["args"][4]) for c in calls] * args.repeats)
    print(f"{len(args.windows)} windows, {len(calls)} re-plans, {peds.mean():.0f} pedestrians perceived on average "
          f"(max {peds.max()}); old = {args.old}\n")
    print("| re-plans | pedestrians perceived | old median / p95 [ms CPU] | new median / p95 [ms CPU] | median speed-up |")
    print("| --- | --- | --- | --- | --- |")
    o, n = np.array(times["old"]), np.array(times["new"])
    for label, sel in (("all", peds >= 0), ("< 30", peds < 30), ("30-59", (peds >= 30) & (peds < 60)), (">= 60", peds >= 60)):
        if sel.any():
            print(f"| {label} ({sel.sum() // args.repeats}) | {peds[sel].mean():.0f} | {np.median(o[sel]):.2f} / "
                  f"{np.percentile(o[sel], 95):.2f} | **{np.median(n[sel]):.2f}** / {np.percentile(n[sel], 95):.2f} | "
                  f"{np.median(o[sel]) / np.median(n[sel]):.2f}x |")
    print(f"\nof {len(calls)} re-plans, old against new: rides different to the bit {unequal}; first re-plan period "
          f"(pose and speed) different by more than 1e-9 {first_unequal}; cost different by more than 1e-9 (relative) "
          f"{cost_unequal}, at most {cost_diff:.1e}")
    cost = {name: np.array(values) for name, values in costs.items()}
    cheapest = np.minimum.reduce(list(cost.values()))
    print("\n| search | cost against the cheapest: geometric mean | 1.2x or more | 2x or more |\n| --- | --- | --- | --- |")
    for name, label in (("old", "old"), ("new", "new"), ("reference", f"new, beam {args.reference_beam}")):
        ratio = (cost[name] + 1.0) / (cheapest + 1.0)
        print(f"| {label} | {np.exp(np.mean(np.log(ratio))):.3f} | {np.mean(ratio >= 1.2):.1%} | {np.mean(ratio >= 2):.1%} |")


if __name__ == "__main__":
    main()
