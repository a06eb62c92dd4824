"""Tracking benchmark: MPC vs pure pursuit vs Stanley on every built-in path at 3 and 5 m/s, and MPC solvers.

    python benchmarks/tracking.py                      # the MuJoCo scooter (what BENCHMARKS.md records)
    python benchmarks/tracking.py --plant kinematic    # the kinematic bicycle (fast sanity check)
    python benchmarks/tracking.py --json out.json      # also keep every run's metrics

Prints two markdown tables (ready for BENCHMARKS.md): the tracking errors of every controller on
every path and speed, then the MPC at its default horizon (20 stages of 0.1 s) with each solver
CasADi ships that suits it, on the same plant and paths, with solve-time statistics and failures.
Every run is closed loop from the path's start at the reference speed (physics 2 ms, control 20 Hz).
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from ecas_mj.control.registry import load_tracker
from ecas_mj.control.mpc import SOLVERS, MPCConfig, load_mpc_config
from ecas_mj.control.paths import PATHS, builtin_path
from ecas_mj.control.tracking import TrackingConfig, run_tracking
from ecas_mj.testbench.tracking import make_plant
from ecas_mj.control.vehicle_model import load_schedule, load_vehicle_params
from _table import progress  # noqa: E402  (benchmarks/_table.py; run as python benchmarks/NAME.py)

CONTROLLERS = ("mpc", "pure-pursuit", "stanley")
SPEEDS = (3.0, 5.0)
SOLVER_RUNS = [("lane-change", 3.0), ("s-curve", 3.0), ("figure8", 5.0)]


def run_one(controller: str, path: str, speed: float, plant_kind: str, params, mpc_config: MPCConfig, schedule=None):
    plant = make_plant(plant_kind, params if plant_kind == "kinematic" else None)
    build = time.perf_counter()
    tracker = load_tracker(controller, params, mpc_config if controller == "mpc" else None, control_dt=0.05, schedule=schedule)
    start = time.perf_counter()
    result = run_tracking(tracker, plant, builtin_path(path, speed), path, plant_kind, TrackingConfig())
    result.build_s = start - build  # s, building the tracker (the NLP and its solver; compiling with jit)
    return result, time.perf_counter() - start


def _ms(result) -> str:
    s = result.solve_ms
    if not s:
        return " | "
    return f"{s['median']:.2f} / {s['p95']:.2f} / {s['max']:.1f} | {s['cpu_median']:.2f} / {s['cpu_p95']:.2f} / {s['cpu_max']:.1f}"


def _load() -> str:
    try:
        return " ".join(Path("/proc/loadavg").read_text().split()[:3])
    except OSError:
        return "?"


def plot(traces: dict, paths, out: Path) -> None:
    """Top row: each path at 3 m/s with the three controllers' tracks; bottom: their cross-track error over time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colours = {"mpc": "tab:red", "pure-pursuit": "tab:blue", "stanley": "tab:green"}
    fig, axes = plt.subplots(2, len(paths), figsize=(4.2 * len(paths), 7.5), squeeze=False)
    for j, path in enumerate(paths):
        ref = builtin_path(path, 3.0)
        ax = axes[0, j]
        ax.plot(ref.xy[:, 0], ref.xy[:, 1], color="0.6", lw=3, label="reference")
        for c in CONTROLLERS:
            tr = traces.get((path, 3.0, c))
            if tr:
                ax.plot(tr["x"], tr["y"], color=colours[c], lw=1, label=c)
                axes[1, j].plot(tr["t"], np.array(tr["lateral"]) * 100, color=colours[c], lw=1, label=c)
        if path in ("circle", "figure8"):
            ax.set_aspect("equal")
            ax.set_title(f"{path}, 3 m/s")
        else:
            ax.set_title(f"{path}, 3 m/s (y stretched)")
        ax.set_xlabel("x [m]")
        axes[1, j].set_xlabel("t [s]")
        axes[1, j].axhline(0, color="0.6", lw=0.5)
    axes[0, 0].set_ylabel("y [m]")
    axes[1, 0].set_ylabel("cross-track error [cm] (left +)")
    axes[0, -1].legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=80)
    plt.close(fig)


def model_check(params, schedule, segments: int = 40, seed: int = 1) -> int:
    """The identified model's 2 s open-loop position error against the MuJoCo scooter (as scripts/identify_vehicle.py checks it)."""
    from ecas_mj.testbench.identification import open_loop_check
    from ecas_mj.control.vehicle_model import VehicleParams

    models = {"identified, scheduled by speed (the MPC's)": schedule, "identified, one set for all speeds": params,
              "kinematic bicycle (no lag, geometric wheelbase)": VehicleParams(wheelbase=params.wheelbase)}
    check = open_loop_check({k: m for k, m in models.items() if m is not None}, np.random.default_rng(seed), segments=segments)
    print(f"<!-- python benchmarks/tracking.py --model-check | {time.strftime('%Y-%m-%d %H:%M %Z')} -->")
    print(f"{segments} random 2 s segments of steering steps (+-0.1 rad) and acceleration steps (-1.5..1 m/s^2) "
          "from settled turns at 2-5 m/s; position error of the open-loop prediction:\n")
    print("| model | mean [m] | median | p95 | max | heading error mean [rad] |")
    print("| --- | --- | --- | --- | --- | --- |")
    for name, c in check.items():
        print(f"| {name} | {c['final_mean_m']:.3f} | {c['final_median_m']:.3f} | {c['final_p95_m']:.3f} | "
              f"{c['final_max_m']:.3f} | {c['heading_final_mean_rad']:.4f} |")
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plant", default="mujoco", choices=("mujoco", "kinematic"))
    ap.add_argument("--mpc-config", type=Path, default=None, help="MPC settings JSON (default: MPCConfig())")
    ap.add_argument("--paths", nargs="*", default=list(PATHS), choices=PATHS)
    ap.add_argument("--skip-solvers", action="store_true", help="only the controller table")
    ap.add_argument("--only-solvers", action="store_true", help="only the solver table")
    ap.add_argument("--jit", action="store_true", help="also fatrop with its functions compiled by gcc (minutes of build time)")
    ap.add_argument("--model-check", action="store_true", help="only the 2 s open-loop check of the identified model against MuJoCo")
    ap.add_argument("--unscheduled", action="store_true", help="the MPC with the one all-speed parameter set instead of the speed schedule")
    ap.add_argument("--json", type=Path, default=None, help="write every run's metrics here")
    ap.add_argument("--plot", type=Path, default=None, help="write a figure of the 3 m/s runs (cross-track error along each path)")
    args = ap.parse_args(argv)

    params, schedule = load_vehicle_params(), load_schedule()  # the MPC uses the per-speed schedule
    if args.model_check:
        return model_check(params, schedule)
    if args.unscheduled:
        schedule = None
    mpc_config = load_mpc_config(args.mpc_config) if args.mpc_config else MPCConfig()
    records = []
    cmd = "python benchmarks/tracking.py " + " ".join(argv if argv is not None else sys.argv[1:])
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=False).stdout.strip()
    print(f"<!-- {cmd.strip()} | {time.strftime('%Y-%m-%d %H:%M %Z')} | commit {commit} | {platform.processor() or platform.machine()} "
          f"| load average at start {_load()} -->")
    print(f"Plant: {args.plant}; MPC model: ecas_mj/control/vehicle_params.json ("
          f"{f'scheduled by speed, {len(schedule.speeds)} points' if schedule else 'one all-speed set, unscheduled'}); MPC solver {mpc_config.solver}, horizon {mpc_config.horizon} x {mpc_config.dt} s.\n")
    print("| path | speed [m/s] | controller | cross-track RMS [m] | cross-track max [m] | heading RMS [rad] | speed RMS [m/s] | completed | solve wall ms median / p95 / max | solve CPU ms median / p95 / max |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    best_ok = []
    traces = {}
    for path in progress([] if args.only_solvers else args.paths, "paths"):
        for speed in SPEEDS:
            row = {}
            for controller in CONTROLLERS:
                r, wall = run_one(controller, path, speed, args.plant, params, mpc_config, schedule)
                row[controller] = r
                traces[(path, speed, controller)] = r.trajectory
                records.append({**r.summary(), "wall_s": wall})
                bold = "**" if controller == "mpc" else ""
                print(f"| {path} | {speed:.0f} | {controller} | {bold}{r.cross_track_rms_m:.4f}{bold} | {r.cross_track_max_m:.3f} | "
                      f"{r.heading_rms_rad:.4f} | {r.speed_rms_mps:.3f} | {'yes' if r.completed else 'NO: ' + r.reason} | {_ms(r)} |", flush=True)
            m = row["mpc"].cross_track_rms_m
            best_ok.append((path, speed, m < row["pure-pursuit"].cross_track_rms_m and m < row["stanley"].cross_track_rms_m))
    lower = [f"{p}@{v:.0f}" for p, v, ok in best_ok if not ok]
    if not best_ok:
        lower = []
    print(f"\nMPC lower cross-track RMS than both baselines: {sum(ok for *_, ok in best_ok)}/{len(best_ok)} path-speed pairs"
          + (f" (not on {', '.join(lower)})" if lower else ""))
    mpc_rows = [r for r in records if r["controller"] == "mpc"]
    all_ms = [r["solve_ms"] for r in mpc_rows if r["solve_ms"]]
    if all_ms:
        print(f"MPC ({mpc_config.solver}) over all runs: worst median {max(s['median'] for s in all_ms):.2f} ms wall "
              f"({max(s['cpu_median'] for s in all_ms):.2f} ms CPU), worst p95 {max(s['p95'] for s in all_ms):.2f} ms wall "
              f"({max(s['cpu_p95'] for s in all_ms):.2f} ms CPU), fallback steps {sum(r['fallback_steps'] for r in mpc_rows)} "
              f"of {sum(r['steps'] for r in mpc_rows)}; load average now {_load()}")

    if not args.skip_solvers:
        print(f"\nSolvers: the MPC at its default horizon ({mpc_config.horizon} x {mpc_config.dt} s) on the {args.plant} plant, "
              "same problem, warm-started; solve time is the wall time of the solver call.\n")
        print("| solver | path | speed [m/s] | wall ms median / p95 / max | CPU ms median / p95 / max | iterations mean / max | failed / over 50 ms wall / solves | cross-track RMS [m] | build [s] |")
        print("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
        # a generous timeout here, so that slow solves are measured rather than cut off
        variants = [(s, replace(mpc_config, solver=s, timeout=1.0)) for s in SOLVERS]
        # fatrop from its own initial barrier (0.1) beside the MPC's (MPCConfig.barrier_init)
        variants.insert(1, ("fatrop, initial barrier 0.1", replace(mpc_config, solver="fatrop", barrier_init=0.1, timeout=1.0)))
        if args.jit:
            variants.insert(1, ("fatrop (jit)", replace(mpc_config, solver="fatrop", jit=True, timeout=1.0)))
        for solver, cfg in variants:
            for path, speed in SOLVER_RUNS:
                r, wall = run_one("mpc", path, speed, args.plant, params, cfg, schedule)
                records.append({**r.summary(), "solver": solver, "wall_s": wall})
                s = r.solve_ms
                over = int(np.sum(np.array(r.trajectory["solve_ms"]) > 50.0))  # missed the 20 Hz period
                print(f"| {solver} | {path} | {speed:.0f} | {_ms(r)} | {s['iterations_mean']:.2f} / {s['iterations_max']} | "
                      f"{r.fallback_steps} / {over} / {s['n']} | "
                      f"{r.cross_track_rms_m:.4f}{'' if r.completed else ' (NOT completed: ' + r.reason + ')'} | {r.build_s:.1f} |", flush=True)
        print(f"\nload average at the end {_load()}")
    if args.plot:
        plot(traces, args.paths, args.plot)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(records, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
