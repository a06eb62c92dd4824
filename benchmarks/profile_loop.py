"""Where the closed loop's CPU time goes: per stage, per call and as a share, and the real-time factor.

    ECAS_MJ_DATA=../shared/datasets/eth_ucy python benchmarks/profile_loop.py [--per-scene 10] [--dense 3]
        [--set section.field=value ...] [--json runs/profile.json]

Rides: the closed-loop benchmark's (``benchmark_windows(per_scene, seed)`` + the paper's two scenarios;
``--per-scene 10`` is the 52-ride set), one after another in this process (one worker, no video), with
the default configuration (kinodynamic + sr-lstm + mpc) unless ``--set``; and, as a second set, the
``--dense`` students003 windows (of the 10 the benchmark draws there) with the most pedestrians
perceivable along the straight ride. A short warm-up ride first loads the compiled code (not counted).

CPU time is ``time.process_time`` as the loop records it (``ecas_mj.loop.CPU_TIMINGS``): perception,
prediction, the path (planner) and the speed plan (candidates, their speed plans, the choice) per re-plan;
control (tracker + emergency brake; the MPC solve inside it) and recording per control step. "physics and
the rest" is the loop's CPU time minus those: MuJoCo steps, the pedestrians' poses and contacts, the loop
itself; its "per call" is the mean per 2 ms physics step. The real-time factor is simulated seconds per CPU
second of the loop (> 1: faster than real time).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from ecas_mj.config import RunConfig, parse_assignments, with_overrides
from ecas_mj.loop import run
from ecas_mj.scenarios import ScenarioSpec, benchmark_windows, build_setup
from _table import environment, progress  # noqa: E402  (benchmarks/_table.py; run as python benchmarks/NAME.py)

# (label, timings key, what one call is)
STAGES = (
    ("perception", "perception_cpu_ms", "re-plan"),
    ("prediction", "predict_cpu_ms", "re-plan"),
    ("planning: path", "path_cpu_ms", "re-plan"),
    ("planning: speed plan", "speed_cpu_ms", "re-plan"),
    ("control (tracker + brake)", "control_cpu_ms", "control step"),
    ("recording", "record_cpu_ms", "control step"),
)


def crowd_density(spec: ScenarioSpec, range_m: float = 20.0, dt: float = 1.0) -> float:
    """Mean number of pedestrians within ``range_m`` of a scooter riding the straight line at the reference
    speed (what perception would see), every ``dt`` s until the goal: ranks windows without riding them."""
    setup = build_setup(spec)
    length = float(np.hypot(*(setup.goal - setup.start)))
    axis = (setup.goal - setup.start) / max(length, 1e-9)
    counts = []
    for t in np.arange(0.0, length / setup.speed, dt):
        _, xy = setup.crowd.observe(float(t))
        here = setup.start + axis * setup.speed * t
        counts.append(int(np.sum(np.hypot(*(np.asarray(xy).reshape(-1, 2) - here).T) <= range_m)))
    return float(np.mean(counts)) if counts else 0.0


def ride(cfg: RunConfig) -> dict:
    """One run without video: its CPU timings per stage, CPU and simulated time."""
    result = run(cfg)
    seen = [len(entry["ids"]) for entry in result.perception]
    return {
        "scenario": result.setup.label, "outcome": result.outcome, "sim_time_s": result.sim_time,
        "cpu_time_s": result.cpu_time, "metrics_cpu_s": result.metrics_cpu_s,
        "physics_steps": int(round(result.sim_time / cfg.rates.physics_dt)),
        "perceived_mean": float(np.mean(seen)) if seen else 0.0, "perceived_max": int(max(seen, default=0)),
        "timings": {key: list(map(float, result.timings[key])) for _, key, _ in STAGES + (("", "solve_cpu_ms", ""),)},
        "solve_iterations": list(map(int, result.timings["solve_iterations"])),
    }


def stage_table(rides: list[dict]) -> str:
    """Per stage: calls, median and p95 per call [ms], total [s] and share of all CPU time (loop + metrics)."""
    loop_total = sum(r["cpu_time_s"] for r in rides)
    total = loop_total + sum(r["metrics_cpu_s"] for r in rides)
    rows = ["| stage | one call | calls | median [ms] | p95 [ms] | total [s] | share |", "| --- | --- | --- | --- | --- | --- | --- |"]
    timed = 0.0
    for label, key, unit in STAGES:
        ms = np.concatenate([r["timings"][key] for r in rides]) if rides else np.zeros(0)
        timed += ms.sum() / 1e3
        rows.append(f"| {label} | {unit} | {ms.size} | {np.median(ms):.2f} | {np.percentile(ms, 95):.2f} | "
                    f"{ms.sum() / 1e3:.1f} | {100 * ms.sum() / 1e3 / total:.1f}% |")
        if key == "control_cpu_ms":
            solve = np.concatenate([r["timings"]["solve_cpu_ms"] for r in rides])
            rows.append(f"| (of which the MPC solve) | solve | {solve.size} | {np.median(solve):.2f} | "
                        f"{np.percentile(solve, 95):.2f} | {solve.sum() / 1e3:.1f} | {100 * solve.sum() / 1e3 / total:.1f}% |")
    rest = loop_total - timed
    steps = sum(r["physics_steps"] for r in rides)
    rows.append(f"| physics and the rest | physics step (mean) | {steps} | {1e3 * rest / max(steps, 1):.3f} | | "
                f"{rest:.1f} | {100 * rest / total:.1f}% |")
    metrics = [r["metrics_cpu_s"] * 1e3 for r in rides]
    rows.append(f"| metrics | ride | {len(rides)} | {np.median(metrics):.1f} | {np.percentile(metrics, 95):.1f} | "
                f"{sum(metrics) / 1e3:.1f} | {100 * sum(metrics) / 1e3 / total:.1f}% |")
    rows.append(f"| **all** | | | | | **{total:.1f}** | 100% |")
    iterations = np.concatenate([r["solve_iterations"] for r in rides]) if rides else np.zeros(0)
    if iterations.size:
        rows.append(f"\nMPC iterations a solve: mean {iterations.mean():.2f}, median {np.median(iterations):.0f}, "
                    f"p95 {np.percentile(iterations, 95):.0f}, max {iterations.max():.0f}")
    return "\n".join(rows)


def realtime_line(name: str, rides: list[dict]) -> str:
    rtf = np.array([r["sim_time_s"] / r["cpu_time_s"] for r in rides])
    sim, cpu = sum(r["sim_time_s"] for r in rides), sum(r["cpu_time_s"] for r in rides)
    return (f"| {name} | {len(rides)} | {sim:.0f} | {cpu:.0f} | {np.median(rtf):.2f} | {rtf.min():.2f} | "
            f"{np.mean([r['perceived_mean'] for r in rides]):.1f} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--per-scene", type=int, default=10, help="replay windows per scene (5 scenes; 10 = the 52 rides)")
    parser.add_argument("--no-paper", action="store_true", help="leave out the paper's two scenarios")
    parser.add_argument("--dense", type=int, default=3, help="densest students003 windows ridden as a second set (0: none)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--set", nargs="*", default=[], metavar="SECTION.FIELD=VALUE", dest="overrides",
                        help="set a field of every run's configuration (docs/config.md)")
    parser.add_argument("--json", type=Path, default=None, help="write every ride's timings here")
    args = parser.parse_args()
    try:
        overrides = {**parse_assignments(args.overrides), "video.enabled": False}
        with_overrides(RunConfig(), overrides)
    except ValueError as err:
        parser.error(f"--set {err}")

    def config(spec: ScenarioSpec, **extra) -> RunConfig:
        return with_overrides(RunConfig(scenario=spec, seed=args.seed), {**overrides, **extra})

    specs = benchmark_windows(per_scene=args.per_scene, seed=args.seed) if args.per_scene > 0 else []
    if not args.no_paper:
        specs += [ScenarioSpec(name="parallel"), ScenarioSpec(name="crossing")]
    dense = []
    if args.dense > 0:
        students = [w for w in benchmark_windows(per_scene=10, seed=args.seed) if w.scene == "students003"]
        dense = sorted(students, key=crowd_density, reverse=True)[: args.dense]
    cfg0 = config(ScenarioSpec(name="crossing"))
    print(f"{len(specs)} rides + {len(dense)} dense students003 windows, one after another, no video; "
          f"planner {cfg0.planning.planner}, predictor {cfg0.prediction.model}, tracker {cfg0.control.tracker}; "
          f"date {time.strftime('%Y-%m-%d %H:%M')} UTC\n{environment()}", flush=True)
    run(config(ScenarioSpec(name="crossing"), **{"episode.time_limit": 2.0}))  # warm-up: compiled code loaded
    rides = {"rides": [], "dense": []}
    done = {}
    for name, group in (("rides", specs), ("dense", dense)):
        for spec in progress(group, name):
            key = (spec.label(), spec.start, spec.goal)
            if key not in done:
                done[key] = ride(config(spec))
            rides[name].append(done[key])

    for name, label in (("rides", f"{len(specs)} rides"), ("dense", f"the {len(dense)} densest students003 windows")):
        if rides[name]:
            print(f"\nCPU time per stage, {label}:\n")
            print(stage_table(rides[name]))
    print("\n| set | rides | simulated [s] | loop CPU [s] | real-time factor median | minimum | pedestrians perceived (mean) |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for name, label in (("rides", "rides"), ("dense", "densest students003")):
        if rides[name]:
            print(realtime_line(label, rides[name]))
    if rides["dense"]:
        print("\n| dense window | perceived mean / max | simulated [s] | real-time factor | prediction share | outcome |")
        print("| --- | --- | --- | --- | --- | --- |")
        for r in rides["dense"]:
            share = sum(r["timings"]["predict_cpu_ms"]) / 1e3 / r["cpu_time_s"]
            print(f"| {r['scenario']} | {r['perceived_mean']:.1f} / {r['perceived_max']} | {r['sim_time_s']:.1f} | "
                  f"{r['sim_time_s'] / r['cpu_time_s']:.2f} | {100 * share:.0f}% | {r['outcome']} |")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"args": vars(args) | {"json": str(args.json)}, **rides}, indent=1, default=str))


if __name__ == "__main__":
    main()
