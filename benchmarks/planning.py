"""Planning benchmark: the straight baseline, the paper's APF planner, the time-aware planner and the
kinodynamic search (the loop's default) on seeded random sidewalks, plus plan time on the reference case
and the vectorised vs loop field.

    python benchmarks/planning.py [--scenarios 200] [--first-seed 0] [--json results.json]

Scenarios: ``ecas_mj.scenarios.random_sidewalk`` (30 m x 6 m, 5-15 pedestrians walking 0.5-1.8
m/s with mixed headings, gently turning, placed on the scooter's way; reference speed 3-5 m/s),
seeds first-seed .. first-seed + scenarios - 1. Each planner gets the ground-truth future as its
prediction (12 steps of 0.4 s from t = 0) and the same seed for its random perturbations.

Measures per planner:
  goal %           plans that reached the goal (within the walk's 2 m tolerance)
  clear %          plans whose timed clearance stays above 0.8 m: the path timed at the reference
                   speed from t = 0 against every pedestrian's true position at that time, over the
                   whole ride (past the 4.8 s the planner was told about, the truth keeps turning)
  clear 4.8 s %    the same over the prediction horizon only (what the planner was told)
  goal+clear %     reached the goal and clear over the whole ride
  length ratio     path length / straight start-goal distance (median)
  time median/p95  plan() wall-clock time in ms, input checks included (the reference case also
                   gives the process's CPU time, less sensitive to other jobs on a shared machine)
The kinodynamic search plans a timed ride of its 6 s horizon from the start (heading along start -> goal, at
the reference speed), not a path to the goal: it has no "goal %" (a 30 m sidewalk is not crossed in 6 s), its
clearances are those of the ride at its own times (the rear axle; "whole ride" = its 6 s, against the
truth), and it has no length ratio or escapes. Its planner is built per scenario (the cost to go's field of
the area, once per run in the loop) outside the timing.
Reference case: 30 m x 6 m at 0.1 m, 10 pedestrians x 12 predicted steps; the plan times of the
planners (median, p95 over 50 scenarios) and the paper's grid field built vectorised vs with
plain Python loops over cells and points (same numbers, checked).
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from ecas_mj.planning import make_planner, potential  # noqa: E402
from ecas_mj.planning.kinodynamic import KinodynamicConfig, KinodynamicPlanner  # noqa: E402
from ecas_mj.planning.base import check_inputs, timed_clearance  # noqa: E402
from ecas_mj.planning.descent import APFConfig, make_grid, paper_field  # noqa: E402
from ecas_mj.planning.evaluate import CLEARANCE_TARGET, path_length  # noqa: E402
from ecas_mj.data import DT, PRED_LEN  # noqa: E402
from ecas_mj.scenarios import random_sidewalk  # noqa: E402
from _table import progress  # noqa: E402  (benchmarks/_table.py; run as python benchmarks/NAME.py)

PLANNERS = ("straight", "paper", "temporal")
HORIZON = DT * PRED_LEN  # s, 4.8
SEARCH = "kinodynamic"


def search_ride(sc, pred: np.ndarray):
    """The kinodynamic search's ride from the scenario's start (module docstring): the ride, its info, CPU ms."""
    axis = (sc.goal - sc.start) / float(np.hypot(*(sc.goal - sc.start)))
    planner = KinodynamicPlanner(KinodynamicConfig(), sc.goal, axis, sc.bounds)
    c0 = time.process_time()
    ride, info = planner.plan(sc.start, math.atan2(axis[1], axis[0]), sc.speed, 0.0, pred, sc.speed)
    return ride, info, (time.process_time() - c0) * 1e3


def ride_clearance(ride, positions_at, until: float = np.inf) -> float:
    """The smallest distance (m) between the ride's rear axle at its own times (every 0.02 s) and any pedestrian
    then, up to ``until`` s; inf when nobody is present."""
    t = np.arange(0.0, min(float(ride.t[-1]), until) + 1e-9, 0.02)
    xy = np.column_stack([np.interp(t, ride.t, ride.x), np.interp(t, ride.t, ride.y)])
    peds = positions_at(t)
    if peds.size == 0:
        return float("inf")
    d = np.hypot(peds[..., 0] - xy[:, None, 0], peds[..., 1] - xy[:, None, 1])
    return float(np.nanmin(d)) if np.isfinite(d).any() else float("inf")


def run_random(n: int, first_seed: int) -> dict[str, dict[str, float]]:
    rows: dict[str, list[tuple[float, ...]]] = {p: [] for p in PLANNERS + (SEARCH,)}
    planners = {p: make_planner(p) for p in PLANNERS}
    for seed in progress(range(first_seed, first_seed + n), "random sidewalks"):
        sc = random_sidewalk(np.random.default_rng(seed))
        pred = sc.prediction(0.0, PRED_LEN, DT)
        straight = float(np.hypot(*(sc.goal - sc.start)))

        def within_horizon(t: np.ndarray) -> np.ndarray:
            pos = sc.positions_at(t)
            pos[t > HORIZON] = np.nan
            return pos

        for name, plan in planners.items():
            r = plan(sc.start, sc.goal, pred, sc.bounds, rng=np.random.default_rng(seed), speed=sc.speed)
            full = timed_clearance(r.path, sc.speed, sc.positions_at)
            horizon = timed_clearance(r.path, sc.speed, within_horizon)
            rows[name].append((r.reached_goal, full, horizon, path_length(r.path) / straight, r.plan_time_ms, r.escapes))
        ride, info, _ = search_ride(sc, pred)
        rows[SEARCH].append((np.nan, ride_clearance(ride, sc.positions_at), ride_clearance(ride, sc.positions_at, HORIZON),
                             np.nan, info["plan_time_ms"], np.nan))
    out = {}
    for name, data in rows.items():
        a = np.array(data, dtype=float)
        reached, full, horizon = a[:, 0] > 0, a[:, 1], a[:, 2]
        has_goal = bool(np.isfinite(a[:, 0]).all())
        out[name] = {
            "goal_pct": 100 * reached.mean() if has_goal else None,
            "clear_pct": 100 * np.mean(full > CLEARANCE_TARGET),
            "clear_horizon_pct": 100 * np.mean(horizon > CLEARANCE_TARGET),
            "goal_and_clear_pct": 100 * np.mean(reached & (full > CLEARANCE_TARGET)) if has_goal else None,
            "median_clearance_m": float(np.median(full)),
            "length_ratio_median": float(np.median(a[:, 3])) if np.isfinite(a[:, 3]).all() else None,
            "time_ms_median": float(np.median(a[:, 4])),
            "time_ms_p95": float(np.percentile(a[:, 4], 95)),
            "escapes_mean": float(a[:, 5].mean()) if np.isfinite(a[:, 5]).all() else None,
        }
    return out


def field_loop(inp, cfg: APFConfig, grid: potential.Grid) -> np.ndarray:
    """The paper's total field (eqs. 1-4) cell by cell in plain Python: the straightforward version."""
    points = np.vstack([inp.prediction.reshape(-1, 2), inp.static_obstacles]).tolist()
    edges = [(float(n[0]), float(n[1]), float(c)) for n, c in zip(inp.normals, inp.offsets)]
    gx, gy = float(inp.goal[0]), float(inp.goal[1])
    alpha, qb, kb = cfg.boundary_alpha_m, cfg.boundary_influence_m, cfg.boundary_gain
    aq = alpha + qb
    out = np.zeros(grid.shape)
    xs, ys = grid.xs.tolist(), grid.ys.tolist()
    for j, y in enumerate(ys):
        for i, x in enumerate(xs):
            u = cfg.attractive_gain * math.hypot(x - gx, y - gy)
            for nx, ny, c in edges:
                d = c - nx * x - ny * y
                if d < 0:
                    u += kb * (1 / alpha - 1 / aq - qb / aq**2 + (-1 / alpha**2 + 1 / aq**2) * d)
                elif d <= qb:
                    u += kb * (1 / (alpha + d) - 1 / aq + (d - qb) / aq**2)
            best = math.inf
            for px, py in points:
                dd = math.hypot(x - px, y - py)
                if dd < best:
                    best = dd
            best = max(best, cfg.min_distance_m)
            if best <= cfg.influence_radius_m:
                u += 0.5 * cfg.obstacle_gain * (1 / best - 1 / cfg.influence_radius_m) ** 2
            out[j, i] = u
    return out


def run_reference_case(n: int = 50) -> dict[str, object]:
    """30 m x 6 m at 0.1 m, 10 pedestrians x 12 steps."""
    scenarios = [random_sidewalk(np.random.default_rng(10_000 + k), n_pedestrians=(10, 10)) for k in range(n)]
    times: dict[str, list[float]] = {p: [] for p in PLANNERS + (SEARCH,)}
    cpu: dict[str, list[float]] = {p: [] for p in PLANNERS + (SEARCH,)}
    for name in PLANNERS:
        plan = make_planner(name)
        for k, sc in enumerate(scenarios):
            pred = sc.prediction(0.0, PRED_LEN, DT)
            c0 = time.process_time()
            r = plan(sc.start, sc.goal, pred, sc.bounds, rng=np.random.default_rng(k), speed=sc.speed)
            cpu[name].append((time.process_time() - c0) * 1e3)
            times[name].append(r.plan_time_ms)
    for sc in scenarios:
        _, info, cpu_ms = search_ride(sc, sc.prediction(0.0, PRED_LEN, DT))
        times[SEARCH].append(info["plan_time_ms"])
        cpu[SEARCH].append(cpu_ms)
    cfg = APFConfig()
    sc = scenarios[0]
    inp = check_inputs(sc.start, sc.goal, sc.prediction(0.0, PRED_LEN, DT), sc.bounds)
    grid = make_grid(inp, cfg)
    vec_ms = []
    for _ in range(30):
        t0 = time.perf_counter()
        field = paper_field(inp, cfg, grid)
        vec_ms.append((time.perf_counter() - t0) * 1e3)
    loop_ms = []
    for _ in range(3):
        t0 = time.perf_counter()
        loop = field_loop(inp, cfg, grid)
        loop_ms.append((time.perf_counter() - t0) * 1e3)
    return {
        "grid": f"{grid.shape[1]} x {grid.shape[0]} cells at {cfg.resolution_m} m",
        "plan_ms": {p: {"median": float(np.median(v)), "p95": float(np.percentile(v, 95)),
                        "cpu_median": float(np.median(cpu[p])), "cpu_p95": float(np.percentile(cpu[p], 95))}
                    for p, v in times.items()},
        "field_vectorised_ms_median": float(np.median(vec_ms)),
        "field_loop_ms_median": float(np.median(loop_ms)),
        "field_max_abs_difference": float(np.abs(field.total - loop).max()),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--scenarios", type=int, default=200)
    parser.add_argument("--first-seed", type=int, default=0)
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    t0 = time.perf_counter()
    random_result = run_random(args.scenarios, args.first_seed)
    ref = run_reference_case()
    result = {
        "date": time.strftime("%Y-%m-%d %H:%M %Z"),
        "machine": f"{platform.machine()}, {platform.python_implementation()} {platform.python_version()}, numpy {np.__version__}",
        "scenarios": args.scenarios,
        "first_seed": args.first_seed,
        "random_sidewalks": random_result,
        "reference_case": ref,
        "runtime_s": time.perf_counter() - t0,
    }
    print(f"## Planning (APF): {args.scenarios} random 30 m x 6 m sidewalks, seeds {args.first_seed}-{args.first_seed + args.scenarios - 1}\n")
    print("| planner | goal % | clear % (whole ride) | clear % (4.8 s horizon) | goal + clear % | median clearance [m] "
          "| length / straight | plan ms median | plan ms p95 | escapes / plan |")
    print("| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for name, r in random_result.items():
        def cell(key, fmt):
            return "-" if r[key] is None else format(r[key], fmt)

        print(f"| {name} | {cell('goal_pct', '.1f')} | {r['clear_pct']:.1f} | {r['clear_horizon_pct']:.1f} | "
              f"{cell('goal_and_clear_pct', '.1f')} | {r['median_clearance_m']:.2f} | {cell('length_ratio_median', '.2f')} | "
              f"{r['time_ms_median']:.1f} | {r['time_ms_p95']:.1f} | {cell('escapes_mean', '.2f')} |")
    print(f"\nReference case ({ref['grid']}, 10 pedestrians x 12 steps, 50 scenarios):\n")
    print("| planner | plan ms median (wall) | p95 (wall) | median (CPU time) | p95 (CPU time) |")
    print("| --- | ---: | ---: | ---: | ---: |")
    for name, r in ref["plan_ms"].items():
        print(f"| {name} | {r['median']:.1f} | {r['p95']:.1f} | {r['cpu_median']:.1f} | {r['cpu_p95']:.1f} |")
    print(f"\nPaper field (eqs. 1-4) on that grid: vectorised {ref['field_vectorised_ms_median']:.2f} ms, "
          f"plain Python loops {ref['field_loop_ms_median']:.0f} ms "
          f"({ref['field_loop_ms_median'] / ref['field_vectorised_ms_median']:.0f}x), "
          f"max |difference| {ref['field_max_abs_difference']:.1e}")
    print(f"\nbenchmark runtime {result['runtime_s']:.0f} s")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
