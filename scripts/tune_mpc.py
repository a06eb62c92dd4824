"""Tune the MPC's cost weights (or a baseline's gains) with Optuna over a tracking suite; write the best config as JSON.

Objective (lower is better), averaged over the suite's runs:
    cross-track RMS [m] + 0.2 s * speed RMS [m/s]
    + effort_weight * (steering-rate RMS [rad/s] * 0.1 + jerk RMS [m/s^3] * 0.01)
    + 1.0 for every run that does not complete, + 0.01 per fallback step
so the search cannot buy tracking with a twitchy handlebar. The weights are searched on a log scale.

Small (minutes; the default):   python scripts/tune_mpc.py --trials 20 --minutes 5
Longer (e.g. an hour, all paths at 3 and 5 m/s):
    python scripts/tune_mpc.py --trials 400 --minutes 60 --suite full --storage sqlite:///tune.db
(``--storage`` keeps the study, so a later run with the same --study-name resumes it.)
The result goes to ``--out`` as ``{"control": {"mpc": {...}}, "tuning": {...}}``, readable by
``ecas-mj track --mpc-config FILE`` and ``ecas_mj.control.mpc.load_mpc_config``.
``--controller pure-pursuit|stanley`` tunes a baseline's gains the same way (so that the MPC is
compared with baselines given the same search), written as ``{"control": {"pure_pursuit": {...}}}``.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import optuna

from ecas_mj.control.registry import load_tracker
from ecas_mj.control.mpc import MPCConfig, mpc_config_to_dict
from ecas_mj.control.pure_pursuit import PurePursuitConfig
from ecas_mj.control.stanley import StanleyConfig
from ecas_mj.control.paths import PATHS, builtin_path
from ecas_mj.control.tracking import TrackingConfig, run_tracking
from ecas_mj.testbench.tracking import make_plant
from ecas_mj.control.vehicle_model import load_schedule, load_vehicle_params

SUITES = {
    "small": [("lane-change", 3.0), ("s-curve", 3.0)],
    "medium": [(p, v) for v in (3.0, 5.0) for p in ("lane-change", "s-curve", "circle")],
    "full": [(p, v) for p in PATHS for v in (3.0, 5.0)],
}
# name -> (low, high) of the log-uniform search range
BASELINE_SPACE = {
    "pure-pursuit": {"lookahead_time": (0.2, 3.0), "lookahead_min": (0.3, 4.0)},
    "stanley": {"gain": (0.02, 3.0), "heading_gain": (0.05, 1.0), "yaw_rate_gain": (0.001, 1.0), "feedforward": (0.3, 1.5)},
}
SPACE = {
    "w_lateral": (1.0, 500.0),
    "w_longitudinal": (0.05, 20.0),
    "w_heading": (0.1, 100.0),
    "w_speed": (2.0, 50.0),  # below ~2 a rider knocked off the path would rather stop than steer back
    "w_steer": (1e-5, 0.1),
    "w_steer_rate": (0.002, 2.0),
    "w_jerk": (0.001, 5.0),
    "terminal_factor": (0.1, 50.0),
    "bias_rate": (0.01, 3.0),
}


def objective_of(results, effort_weight: float) -> float:
    total = 0.0
    for r in results:
        total += r.cross_track_rms_m + 0.2 * r.speed_rms_mps
        total += effort_weight * (0.1 * r.effort.get("steer_rate_rms", 0.0) + 0.01 * r.effort.get("jerk_rms", 0.0))
        total += 0.0 if r.completed else 1.0
        total += 0.01 * r.fallback_steps
    return total / len(results)


def evaluate(controller: str, config, suite, plant_kind: str, params, schedule, effort_weight: float):
    results = []
    for path, speed in suite:
        plant = make_plant(plant_kind, params if plant_kind == "kinematic" else None)
        tracker = load_tracker(controller, params, config, control_dt=0.05, schedule=schedule)
        results.append(run_tracking(tracker, plant, builtin_path(path, speed), path, plant_kind, TrackingConfig()))
    return objective_of(results, effort_weight), results


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0], epilog="Run longer: --trials 400 --minutes 60 --suite full")
    ap.add_argument("--controller", default="mpc", choices=("mpc", "pure-pursuit", "stanley"))
    ap.add_argument("--trials", type=int, default=20, help="Optuna trials (default 20)")
    ap.add_argument("--minutes", type=float, default=5.0, help="stop after this many minutes of searching (default 5)")
    ap.add_argument("--suite", default="small", choices=sorted(SUITES), help="which paths and speeds score a trial")
    ap.add_argument("--plant", default="mujoco", choices=("mujoco", "kinematic"))
    ap.add_argument("--effort-weight", type=float, default=0.1, help="weight of the control-effort penalty")
    ap.add_argument("--seed", type=int, default=0, help="the sampler's seed")
    ap.add_argument("--storage", default=None, help="an Optuna storage URL (e.g. sqlite:///tune.db) to keep / resume the study")
    ap.add_argument("--study-name", default="mpc-weights")
    ap.add_argument("--params", type=Path, default=None, help="vehicle parameters JSON (default: the identified ones)")
    ap.add_argument("--out", type=Path, default=Path("mpc_tuned.json"), help="where the best config goes")
    args = ap.parse_args(argv)

    params = load_vehicle_params(args.params)
    schedule = load_schedule(args.params)
    base = {"mpc": MPCConfig(), "pure-pursuit": PurePursuitConfig(), "stanley": StanleyConfig()}[args.controller]
    space = SPACE if args.controller == "mpc" else BASELINE_SPACE[args.controller]
    suite = SUITES[args.suite]
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    sampler = optuna.samplers.TPESampler(seed=args.seed)
    study = optuna.create_study(direction="minimize", sampler=sampler, storage=args.storage,
                                study_name=args.study_name, load_if_exists=args.storage is not None)
    # the current defaults are the first trial, so the result is never worse than what ships
    study.enqueue_trial({k: min(max(getattr(base, k), lo), hi) for k, (lo, hi) in space.items()})

    # solve-time timeouts depend on the machine's load, not on the weights: off while searching
    search_base = replace(base, timeout=1.0) if args.controller == "mpc" else base

    def trial_fn(trial: optuna.Trial) -> float:
        values = {k: trial.suggest_float(k, lo, hi, log=True) for k, (lo, hi) in space.items()}
        score, results = evaluate(args.controller, replace(search_base, **values), suite, args.plant, params, schedule, args.effort_weight)
        trial.set_user_attr("cross_track_rms_m", [round(r.cross_track_rms_m, 5) for r in results])
        trial.set_user_attr("completed", [r.completed for r in results])
        print(f"trial {trial.number:3d}: objective {score:.5f}  rms {[round(r.cross_track_rms_m, 4) for r in results]}", flush=True)
        return score

    start = time.perf_counter()
    study.optimize(trial_fn, n_trials=args.trials, timeout=args.minutes * 60)
    best = study.best_trial
    config = replace(base, **best.params)
    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=False).stdout.strip()
    except OSError:
        commit = ""
    from dataclasses import asdict

    key = args.controller.replace("-", "_")
    record = {
        "control": {key: mpc_config_to_dict(config) if args.controller == "mpc" else asdict(config)},
        "tuning": {
            "command": "python scripts/tune_mpc.py " + " ".join(argv if argv is not None else sys.argv[1:]),
            "date": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
            "commit": commit,
            "plant": args.plant,
            "suite": [f"{p}@{v}" for p, v in suite],
            "trials": len(study.trials),
            "seconds": round(time.perf_counter() - start, 1),
            "best_trial": best.number,
            "best_objective": best.value,
            "best_cross_track_rms_m": best.user_attrs.get("cross_track_rms_m"),
            "default_objective": study.trials[0].value,
        },
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(record, indent=2) + "\n")
    print(f"best objective {best.value:.5f} (defaults {study.trials[0].value:.5f}) after {len(study.trials)} trials; wrote {args.out}")
    print("weights:", ", ".join(f"{k}={v:.4g}" for k, v in best.params.items()))
    print("run longer: python scripts/tune_mpc.py --trials 400 --minutes 60 --suite full --storage sqlite:///tune.db")
    return 0 if math.isfinite(best.value) and np.isfinite(best.value) else 1


if __name__ == "__main__":
    sys.exit(main())
