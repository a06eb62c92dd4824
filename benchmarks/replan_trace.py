"""One closed-loop ride, re-plan by re-plan: does the scooter ride the plan it was given?

    ECAS_MJ_DATA=../shared/datasets/eth_ucy python benchmarks/replan_trace.py crowds_zara02@274.7s
        [--window-seeds 0 1 2 3] [--predictor oracle] [--from 2.0] [--to 5.2] [--set rates.replan_dt=0.2 ...]

The window is named as in the closed-loop benchmark's tables (scene@t0), drawn with the same window
seeds. At every re-plan between ``--from`` and ``--to`` seconds it prints the pedestrians perceived
(and those new since the last re-plan), the measured speed, what the previous plan said the speed and
the distance ridden would be by now against what was ridden, and the new plan:
whether every candidate is forbidden, its closest predicted clearance and its speeds 0, 0.5, ... 2 s
ahead. Then the first contact. A plan that waits while the scooter rolls on, or a clear plan that
turns forbidden from one re-plan to the next, shows here.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from ecas_mj.config import RunConfig, parse_assignments, with_overrides
from ecas_mj.loop import run
from ecas_mj.scenarios import benchmark_windows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("window", help="scene@t0 as in the closed-loop tables, e.g. crowds_zara02@274.7s")
    parser.add_argument("--window-seeds", nargs="+", type=int, default=[0, 1, 2, 3])
    parser.add_argument("--per-scene", type=int, default=10)
    parser.add_argument("--predictor", default="sr-lstm")
    parser.add_argument("--from", dest="t_from", type=float, default=0.0, help="s, first re-plan printed")
    parser.add_argument("--to", dest="t_to", type=float, default=None, help="s, last re-plan printed (default: the end)")
    parser.add_argument("--set", nargs="*", default=[], metavar="SECTION.FIELD=VALUE", dest="overrides",
                        help="set a field of the run's configuration (docs/config.md), e.g. rates.replan_dt=0.2")
    parser.add_argument("--data-dir", default=None)
    args = parser.parse_args()

    spec = None
    for seed in args.window_seeds:
        for w in benchmark_windows(per_scene=args.per_scene, seed=seed, data_dir=args.data_dir):
            if w.label() == args.window:
                spec = w
                break
        if spec is not None:
            break
    if spec is None:
        parser.error(f"no window {args.window!r} among the windows of seeds {args.window_seeds} "
                     f"({args.per_scene} per scene); names look like crowds_zara02@274.7s")
    try:
        cfg = with_overrides(RunConfig(scenario=spec), {"prediction.model": args.predictor, "video.enabled": False,
                                                        **parse_assignments(args.overrides)})
    except ValueError as err:
        parser.error(f"--set: {err}")
    from rich.progress import Progress  # a progress bar of the ride (simulated seconds), on a terminal

    with Progress(disable=not sys.stderr.isatty(), transient=True) as bar:
        task = bar.add_task(f"riding {args.window}", total=None)
        result = run(cfg, progress=lambda t, limit: bar.update(task, completed=t, total=limit))
    rec, m = result.records, result.metrics
    print(f"{args.window} {args.predictor}: {m['outcome']}, success {m['success']}, "
          f"{m['n_collisions']} contact(s), closest {m['min_distance_m']:.2f} m\n")
    print("| t [s] | perceived (new) | speed [m/s] | previous plan now: speed [m/s] / distance [m] | ridden [m] "
          "| forbidden | clearance [m] | plan speeds 0, 0.5 .. 2 s [m/s] |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    seen: set = set()
    previous = None
    t_to = np.inf if args.t_to is None else args.t_to
    for entry in result.perception:
        t, ids, plan = entry["t"], set(entry["ids"]), entry.get("speed_plan")
        j = int(np.argmin(np.abs(rec["t"] - t)))
        if args.t_from - 1e-9 <= t <= t_to + 1e-9 and plan is not None:
            said = "-"
            ridden = "-"
            if previous is not None:
                t0, plan0, j0 = previous
                v_said = float(np.interp(t - t0, plan0.t, plan0.v))
                s_said = float(np.interp(t - t0, plan0.t, plan0.s))
                s_rode = float(np.hypot(rec["x"][j] - rec["x"][j0], rec["y"][j] - rec["y"][j0]))
                said, ridden = f"{v_said:.2f} / {s_said:.2f}", f"{s_rode:.2f}"
            ahead = np.round(np.interp(np.arange(0.0, 2.01, 0.5), plan.t, plan.v), 2)
            new = sorted(ids - seen) if seen else []
            print(f"| {t:.1f} | {len(ids)} ({', '.join(map(str, new)) or '-'}) | {rec['speed'][j]:.2f} | {said} | {ridden} "
                  f"| {'yes' if plan.forbidden else 'no'} | {plan.min_clearance_m:.2f} "
                  f"| {', '.join(f'{v:g}' for v in ahead)} |")
        if plan is not None:
            previous = (t, plan, j)
        seen = ids
    first = result.contacts[0] if result.contacts else None
    print("\nfirst contact: " + ("none" if first is None else
                                 f"t = {first['t']:.2f} s at {first['speed_mps']:.2f} m/s "
                                 f"({'moving' if first['moving'] else 'standing'})"))


if __name__ == "__main__":
    main()
