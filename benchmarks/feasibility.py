"""Could any plan have ridden a window without touching anyone? A search with the whole true future.

    ECAS_MJ_DATA=../shared/datasets/eth_ucy python benchmarks/feasibility.py [--window-seeds 0 1 2 3]
        [--json runs/closed_loop.json] [--contact-m 0.6] [--out runs/feasibility.json]

For every closed-loop benchmark window this runs the joint (s, l, v) search of
``ecas_mj.planning.spacetime`` once over the whole ride (the time limit as its horizon), from the
ride's start at its start speed, against where every pedestrian of the replay really is at every
0.4 s (walk-ins included; nobody yields), with a forbidden distance of ``--contact-m`` (footprint
point to pedestrian centre: about the 0.27 m body radius plus the scooter's half-width; ``--foot-m``
more below walking pace, a foot down, 0 by default where the speed plan has 0.3 m) and nothing else in the way of the cost but
progress. A window is *feasible* when the search finds a ride to the finish line in time that never
comes that close. The lattice's scooter turns up to 30 deg off the axis from one 0.4 s stage to the
next, and its contacts are only checked at the stages: it is more agile than the MuJoCo scooter,
so an infeasible window is (up to the lattice's resolution) one no planner could ride cleanly,
and a feasible one is not a promise. With ``--json`` (a closed-loop benchmark's output), the
failures of each configuration are split into feasible and infeasible windows.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from ecas_mj.planning.spacetime import SpaceTimeConfig, plan_spacetime
from ecas_mj.planning.speed import SpeedPlanConfig
from ecas_mj.scenarios import build_setup, benchmark_windows
from _table import progress  # noqa: E402  (benchmarks/_table.py; run as python benchmarks/NAME.py)

DT = 0.4  # s, the data's rate


def true_future(setup, horizon_s: float) -> np.ndarray:
    """(slots, K, 2) m: every pedestrian slot at (k + 1) DT, k < K; far away while not in the scene."""
    steps = int(np.ceil(horizon_s / DT))
    rows = []
    for k in range(steps):
        xy, _, visible = setup.crowd.poses((k + 1) * DT)
        rows.append(np.where(visible[:, None], xy, 1e4))
    return np.stack(rows, axis=1)


def feasibility(spec, contact_m: float, foot_m: float = 0.0, headings_deg=(-30.0, -15.0, 0.0, 15.0, 30.0),
                max_curvature: float = 0.0) -> dict:
    setup = build_setup(spec)
    start, goal = np.asarray(setup.start, float), np.asarray(setup.goal, float)
    length = float(np.hypot(*(goal - start)))
    axis = (goal - start) / length
    time_limit = 2.5 * length / setup.speed + 10.0  # the loop's default
    across = np.array([-axis[1], axis[0]])
    corners = np.asarray(setup.bounds, float) - start
    reach = float(min(max(np.abs(corners @ across).max(), 1.0), 8.0))
    sp = SpeedPlanConfig(hard_clearance_m=contact_m, clearance_growth_mps=0.0, foot_clearance_m=foot_m, soft_clearance_m=contact_m + 0.01,
                         w_clear=0.0, w_crawl=0.0, forbidden_decay_s=1e9, forbidden_depth_weight=0.0, prediction_dt_s=DT)
    cfg = SpaceTimeConfig(horizon_s=time_limit, dl_m=0.2, lateral_reach_m=reach, w_heading=0.0, headings_deg=tuple(headings_deg),
                          max_curvature=max_curvature)
    t0 = time.perf_counter()
    plan = plan_spacetime(start, (goal, axis), true_future(setup, time_limit), setup.speed, setup.speed, setup.bounds, sp, cfg)
    reached = bool(plan.s[-1] >= length - 1e-6)
    return {"scenario": spec.label(), "feasible": bool(reached and not plan.forbidden), "reached": reached,
            "forbidden": plan.forbidden, "search_s": time.perf_counter() - t0,
            "time_to_line_s": float(plan.t[np.argmax(plan.s >= length - 1e-6)]) if reached else None}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--window-seeds", nargs="+", type=int, default=[0])
    parser.add_argument("--per-scene", type=int, default=10)
    parser.add_argument("--contact-m", type=float, default=0.5,
                        help="m, forbidden footprint point - pedestrian centre distance (0.27 m body radius + "
                             "the rider's and handlebar's half-width)")
    parser.add_argument("--headings", nargs="+", type=float, default=[-30.0, -15.0, 0.0, 15.0, 30.0],
                        help="deg, the lattice's headings off the axis (fewer, smaller: a less agile scooter)")
    parser.add_argument("--max-curvature", type=float, default=0.0,
                        help="1/m; > 0: the heading is a state that turns at most this per metre (the scooter's "
                             "0.38 = a 2.6 m radius), one heading step a stage; --headings then evenly spaced")
    parser.add_argument("--foot-m", type=float, default=0.0, help="m added below walking pace (a foot down)")
    parser.add_argument("--json", type=Path, default=None, help="a closed-loop benchmark's --json output")
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument("--data-dir", default=None)
    args = parser.parse_args()
    windows, seen = [], set()
    for seed in args.window_seeds:
        for w in benchmark_windows(per_scene=args.per_scene, seed=seed, data_dir=args.data_dir):
            if w.label() not in seen:
                seen.add(w.label())
                windows.append(w)
    t0 = time.perf_counter()
    rows = []
    for i, w in enumerate(progress(windows, "windows")):
        rows.append(feasibility(w, args.contact_m, args.foot_m, args.headings, args.max_curvature))
        if (i + 1) % 20 == 0:
            print(f"  {i + 1}/{len(windows)} windows, {time.perf_counter() - t0:.0f} s", flush=True)
    feasible = {r["scenario"] for r in rows if r["feasible"]}
    print(f"\n{len(feasible)} of {len(rows)} windows feasible (contact distance {args.contact_m} m; "
          f"{time.perf_counter() - t0:.0f} s)\n")
    by_scene: dict[str, list[bool]] = {}
    for r in rows:
        by_scene.setdefault(r["scenario"].split("@")[0], []).append(r["feasible"])
    print("| scene | feasible |\n| --- | --- |")
    for scene, f in by_scene.items():
        print(f"| {scene} | {sum(f)}/{len(f)} |")
    print("\ninfeasible:", ", ".join(r["scenario"] for r in rows if not r["feasible"]) or "none")
    # the search prefers any clean ride (a forbidden stage costs far more than progress): forbidden means
    # that no ride on the lattice, arriving or not, standing included, keeps the distance from everyone and
    # the kerbs. The lattice's rounding makes this pessimistic (a closed loop may ride such a window cleanly)
    print("no clean ride on the lattice at all (arriving or not, standing included):",
          ", ".join(r["scenario"] for r in rows if r["forbidden"]) or "none")
    if args.json:
        runs = json.loads(args.json.read_text())["runs"]
        labels = {r["scenario"] for r in rows}
        print("\n| configuration | rides | failed | of them in infeasible windows | success on the feasible windows |")
        print("| --- | --- | --- | --- | --- |")
        for key in sorted({(m["planner"], m["predictor"], m["controller"]) for m in runs}):
            ms = [m for m in runs if (m["planner"], m["predictor"], m["controller"]) == key and m["scenario"] in labels]
            failed = [m for m in ms if not m["success"]]
            ok_feasible = [m for m in ms if m["scenario"] in feasible]
            print(f"| {'+'.join(key)} | {len(ms)} | {len(failed)} | {sum(m['scenario'] not in feasible for m in failed)} | "
                  f"{sum(m['success'] for m in ok_feasible)}/{len(ok_feasible)} |")
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(rows, indent=2) + "\n")


if __name__ == "__main__":
    main()
