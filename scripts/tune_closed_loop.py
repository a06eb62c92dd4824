"""Tune the closed loop (speed plan, rideable limits, MPC) with Optuna on tuning-seed windows, then check the best
trial against the defaults on held-out windows.

    ECAS_MJ_DATA=../shared/datasets/eth_ucy python scripts/tune_closed_loop.py [--minutes 60] [--trials 200]
        [--tune-seeds 1 2] [--per-scene 4] [--held-out-seeds 8 9] [--storage sqlite:///runs/tune_closed_loop.db]
        [--study closed-loop] [--workers 2] [--backend pool|ray] [--address ADDR] [--out runs/tune_closed_loop.json]

Every trial rides the same tuning windows (benchmark windows of ``--tune-seeds``, never the held-out seeds nor
the 52-ride benchmark's seed 0) with the default configuration and the trial's values (``SPACE``: dotted fields
of RunConfig) through ``evaluation.run_many``, so a trial's rides run on the pool or on a Ray cluster
(``--backend ray --address auto``). The objective is safety first, then success, then time and comfort:

    1000 x rides with an at-fault contact + 100 x rides that fail + mean time to goal [s] + mean s uncomfortable / 10

(per ride of the set). The study lives in its Optuna storage, so a rerun with the same ``--storage`` and
``--study`` resumes it and the result is reproducible from it; the shipped defaults are its first trial. At the
end the best trial and the defaults ride the held-out windows, paired ride by ride; everything goes to ``--out``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import optuna

from ecas_mj.config import RunConfig, with_overrides
from ecas_mj.evaluation import format_pairing, pair_runs, run_many, summarise
from ecas_mj.scenarios import benchmark_windows

# dotted field -> (low, high, log scale); the defaults are inside every range
SPACE = {
    "planning.reference.speed_plan.hard_clearance_m": (0.7, 1.2, False),
    "planning.reference.speed_plan.soft_clearance_m": (1.2, 2.6, False),
    "planning.reference.speed_plan.w_clear": (5.0, 80.0, True),
    "planning.reference.speed_plan.w_crawl": (0.5, 10.0, True),
    "planning.reference.speed_plan.forbidden_decay_s": (1.0, 4.0, False),
    "planning.rideable_limits.lookahead_m": (1.8, 3.5, False),
    "control.mpc.w_underspeed": (50.0, 1000.0, True),
    "control.mpc.w_speed": (1.0, 20.0, True),
}


def objective(metrics: list[dict]) -> float:
    """The study's score of one set of rides (module docstring); an error counts as an at-fault failure."""
    score = 0.0
    for m in metrics:
        if "error" in m:
            score += 1100.0 + 30.0
            continue
        score += 1000.0 * m["at_fault"] + 100.0 * (not m["success"])
        score += (m["time_to_goal_s"] if m["time_to_goal_s"] is not None else m["sim_time_s"])
        score += m["comfort"]["uncomfortable_s"] / 10.0
    return score / max(len(metrics), 1)


def configs_for(values: dict, windows, seed: int = 0) -> list[RunConfig]:
    base = {"video.enabled": False, "seed": seed, **values}
    return [with_overrides(RunConfig(scenario=w), base) for w in windows]


def windows_of(seeds, per_scene: int, data_dir):
    out, seen = [], set()
    for seed in seeds:
        for w in benchmark_windows(per_scene=per_scene, seed=seed, data_dir=data_dir):
            if w.label() not in seen:
                seen.add(w.label())
                out.append(w)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--minutes", type=float, default=60.0, help="stop starting trials after this long (default 60)")
    ap.add_argument("--trials", type=int, default=200, help="at most this many trials in this call")
    ap.add_argument("--tune-seeds", nargs="+", type=int, default=[1, 2])
    ap.add_argument("--per-scene", type=int, default=4, help="tuning windows per scene and seed")
    ap.add_argument("--held-out-seeds", nargs="+", type=int, default=[8, 9])
    ap.add_argument("--held-out-per-scene", type=int, default=10)
    ap.add_argument("--storage", default="sqlite:///runs/tune_closed_loop.db", help="Optuna storage URL (resumes)")
    ap.add_argument("--study", default="closed-loop")
    ap.add_argument("--seed", type=int, default=0, help="the sampler's seed")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--backend", choices=["pool", "ray"], default="pool")
    ap.add_argument("--address", default=None, help="with --backend ray: the cluster (default: a local Ray)")
    ap.add_argument("--data-dir", default=None)
    ap.add_argument("--out", type=Path, default=Path("runs/tune_closed_loop.json"))
    args = ap.parse_args(argv)
    if set(args.tune_seeds) & set(args.held_out_seeds) or 0 in args.tune_seeds:
        ap.error("--tune-seeds must differ from --held-out-seeds and from the benchmark's seed 0")
    if args.storage.startswith("sqlite:///"):
        Path(args.storage[len("sqlite:///"):]).parent.mkdir(parents=True, exist_ok=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)

    tune = windows_of(args.tune_seeds, args.per_scene, args.data_dir)
    print(f"{len(tune)} tuning windows (seeds {args.tune_seeds}); study {args.study!r} in {args.storage}", flush=True)
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(direction="minimize", sampler=optuna.samplers.TPESampler(seed=args.seed),
                                storage=args.storage, study_name=args.study, load_if_exists=True)
    defaults = RunConfig()
    if not study.trials:  # the shipped defaults first: the best is never worse than what ships, on this set
        study.enqueue_trial({k: _get(defaults, k) for k in SPACE})
    t_end = time.monotonic() + 60.0 * args.minutes

    def trial_fn(trial: optuna.Trial) -> float:
        values = {k: trial.suggest_float(k, lo, hi, log=log) for k, (lo, hi, log) in SPACE.items()}
        metrics = run_many(configs_for(values, tune), workers=args.workers, backend=args.backend,
                           address=args.address, progress=False)
        s = summarise(metrics)
        trial.set_user_attr("success_rate", s.get("success_rate"))
        trial.set_user_attr("at_fault_rate", s.get("at_fault_rate"))
        score = objective(metrics)
        print(f"trial {trial.number}: score {score:.2f}, success {100 * s.get('success_rate', 0):.0f}%, "
              f"at fault {100 * s.get('at_fault_rate', 0):.0f}%", flush=True)
        return score

    n = 0
    while n < args.trials and time.monotonic() < t_end:
        study.optimize(trial_fn, n_trials=1)
        n += 1
    best = study.best_trial
    print(f"\nbest of {len(study.trials)} trials: #{best.number}, score {best.value:.2f}: {best.params}", flush=True)

    held = windows_of(args.held_out_seeds, args.held_out_per_scene, args.data_dir)
    print(f"held-out check on {len(held)} windows (seeds {args.held_out_seeds}) ...", flush=True)
    base_runs = run_many(configs_for({}, held), workers=args.workers, backend=args.backend, address=args.address)
    best_runs = run_many(configs_for(best.params, held), workers=args.workers, backend=args.backend,
                         address=args.address)
    pairs = pair_runs(base_runs, best_runs)  # the same rides (configuration name, window, seed), default vs tuned
    report = {"study": args.study, "storage": args.storage, "trials": len(study.trials), "best_trial": best.number,
              "best_params": best.params, "best_score": best.value,
              "default_score": study.trials[0].value, "tune_seeds": args.tune_seeds,
              "tuning_windows": len(tune), "held_out_seeds": args.held_out_seeds, "held_out_windows": len(held),
              "held_out": {"default": summarise(base_runs), "best": summarise(best_runs)},
              "held_out_score": {"default": objective(base_runs), "best": objective(best_runs)},
              "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}
    args.out.write_text(json.dumps(report, indent=2, default=str) + "\n")
    d, b = report["held_out"]["default"], report["held_out"]["best"]
    print(f"held out: default success {100 * d['success_rate']:.0f}%, at fault {100 * d['at_fault_rate']:.0f}%, "
          f"score {report['held_out_score']['default']:.2f}; best success {100 * b['success_rate']:.0f}%, "
          f"at fault {100 * b['at_fault_rate']:.0f}%, score {report['held_out_score']['best']:.2f}")
    print(format_pairing(pairs, "default", "tuned"))
    print(f"wrote {args.out}")
    return 0


def _get(cfg, dotted: str):
    for part in dotted.split("."):
        cfg = getattr(cfg, part)
    return cfg


if __name__ == "__main__":
    raise SystemExit(main())
