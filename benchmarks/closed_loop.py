"""The closed-loop safety benchmark: replay windows of the five ETH/UCY test scenes plus the paper's
two scenarios, for several predictor / planner / controller configurations; one table.

    ECAS_MJ_DATA=../shared/datasets/eth_ucy python benchmarks/closed_loop.py [--per-scene 10] [--workers 2]
        [--configs straight+cv+mpc paper+cv+mpc ...] [--set section.field=value ...] [--json runs/closed_loop.json]

Windows are those in which the straight ride from start to goal passes within 1 m of a pedestrian
(``ecas_mj.scenarios.benchmark_windows``, seeded); every configuration rides the same ones.
Runs go through ``ecas_mj.evaluation.run_many``: a local process pool, or Ray (``--backend ray [--address
ADDR]``, on one machine or a cluster); ``--results FILE.jsonl`` streams every ride as it finishes and resumes.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from ecas_mj.config import RunConfig, parse_assignments, with_overrides
from ecas_mj.evaluation import config_key, format_pairing, pair_runs, plot_batch, run_many, summarise
from ecas_mj.scenarios import ScenarioSpec, benchmark_windows
from _table import environment, percent, progress  # noqa: E402  (benchmarks/_table.py; run as python benchmarks/NAME.py)

DEFAULT_CONFIGS = (
    "straight+cv+mpc+constant",  # no avoidance at all: what is avoided
    "straight+oracle+mpc",  # speed only: the timed speed plan on the straight line, true future
    "paper+cv+mpc+proximity",  # the paper's planner and predictor, slowing near pedestrians
    "paper+cv+mpc",  # the paper's method with the timed speed plan
    "paper+sr-lstm+mpc",
    "temporal+cv+mpc",
    "temporal+sr-lstm+mpc",  # the time-aware planner with its speed plan (the default until 2026-12-24)
    "temporal+oracle+mpc",
    "kinodynamic+sr-lstm+mpc",  # the default of `ecas-mj run`: the search over the scooter's own kinematics
    "kinodynamic+sr-lstm+pure-pursuit",  # the controller beside the MPC
    "kinodynamic+oracle+mpc",  # the true future: the bound on what prediction can give
)


def metres(value) -> str:
    """A distance for a table: two decimals, "-" where there is none (a ride that met nobody, no timed plan)."""
    return "-" if value is None or value != value else f"{value:.2f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--per-scene", type=int, default=10, help="replay windows per scene (5 scenes)")
    parser.add_argument("--configs", nargs="+", default=list(DEFAULT_CONFIGS),
                        help="planner+predictor+controller[+speed mode: timed (default), proximity, constant]")
    parser.add_argument("--verbose", action="store_true", help="print every run's outcome")
    parser.add_argument("--set", nargs="*", default=[], metavar="SECTION.FIELD=VALUE", dest="overrides",
                        help="set a field of every run's configuration (docs/config.md), e.g. "
                             "planning.reference.speed_plan.hard_clearance_m=0.8 control.mpc.w_speed=20 world.crowd=yielding")
    parser.add_argument("--scenes", nargs="+", default=None, metavar="SCENE",
                        help="ride only these scenes' windows (scene file names, e.g. students003; 'paper' = the two "
                             "embedded scenarios); default all")
    parser.add_argument("--workers", type=int, default=2, help="parallel rides (pool processes, or Ray CPUs locally)")
    parser.add_argument("--backend", choices=["pool", "ray"], default="pool",
                        help="a local process pool (default) or Ray tasks (pip install -e '.[ray]')")
    parser.add_argument("--address", default=None,
                        help="with --backend ray: the cluster (auto, ray://HEAD:10001; default: a local Ray)")
    parser.add_argument("--seed", type=int, default=0, help="seeds the runs and (without --window-seeds) the windows")
    parser.add_argument("--window-seeds", nargs="+", type=int, default=None, metavar="N",
                        help="draw the windows with each of these seeds and ride them all (e.g. 1 2: a set the "
                             "defaults were not tuned on)")
    parser.add_argument("--family", choices=["standard", "wide", "hard"], default="standard",
                        help="the windows' family (ecas_mj.scenarios.windows): 'standard' (the 52 rides at seed 0), "
                             "'wide' (the rides a user would pick), 'hard' (conflicts in the first 2 s)")
    parser.add_argument("--no-paper", action="store_true", help="ride the replay windows only (not the paper's two)")
    parser.add_argument("--bound", action="store_true",
                        help="class every failed ride against the clairvoyant bound of its window "
                             "(ecas_mj.scenarios.clairvoyant: a clean ride existed, or none found)")
    parser.add_argument("--data-dir", default=None)
    parser.add_argument("--json", type=Path, default=None, help="write the summary, every ride's metrics and the windows here")
    parser.add_argument("--results", type=Path, default=None, metavar="FILE.jsonl",
                        help="stream every ride's metrics to this JSON-lines file as it finishes; rerun with the same "
                             "file to ride only what is not in it yet (an interrupted batch resumes)")
    parser.add_argument("--plot", type=Path, default=None, metavar="FILE.png",
                        help="a picture of the batch: success per scene with intervals, closest approaches, failures listed")
    parser.add_argument("--table-from", type=Path, default=None, metavar="RUN.json",
                        help="print the tables of an earlier run's --json (the columns of this version) and stop")
    parser.add_argument("--against", type=Path, default=None, metavar="BASE.json",
                        help="an earlier run's --json: pair the rides and list what this run won and lost")
    args = parser.parse_args()

    if args.table_from is not None:
        from compare_runs import load_runs  # (benchmarks/compare_runs.py)

        runs = load_runs(args.table_from)
        keys = [config_key(m) if "error" not in m else "error" for m in runs]
        order = list(dict.fromkeys(k for k in keys if k != "error"))
        print(summary_table(runs, keys, order)[0] + "\n\n" + per_scene_table(runs, keys, order))
        if args.plot:
            _plot(runs, keys, args.plot)
        return
    if args.against is not None:  # read it now: a bad file should not wait for the whole benchmark
        from compare_runs import load_runs  # (benchmarks/compare_runs.py)

        against = load_runs(args.against)
    try:
        overrides = parse_assignments(args.overrides)
        with_overrides(RunConfig(), overrides)  # a bad one is refused now, not in every run
    except ValueError as err:
        parser.error(f"--set {err}")
    windows, seen = [], set()
    for window_seed in args.window_seeds or [args.seed]:  # several draws: a larger set (duplicates dropped)
        for w in benchmark_windows(per_scene=args.per_scene, seed=window_seed, data_dir=args.data_dir,
                                   family=args.family):
            if w.label() not in seen:
                seen.add(w.label())
                windows.append(w)
    scenarios = windows + ([] if args.no_paper else [ScenarioSpec(name="parallel"), ScenarioSpec(name="crossing")])
    if args.scenes:
        known = sorted({w.scene for w in windows}) + ["paper"]
        unknown = sorted(set(args.scenes) - set(known))
        if unknown:
            parser.error(f"--scenes: unknown {unknown}; known: {known}")
        scenarios = [s for s in scenarios if (s.scene or "paper") in args.scenes]
        windows = [w for w in windows if w.scene in args.scenes]
    configs, keys = [], []
    for combo in args.configs:
        parts = combo.split("+")
        if len(parts) not in (3, 4):
            parser.error(f"--configs {combo!r}: expected planner+predictor+controller[+speed mode]")
        planner, predictor, controller = parts[:3]
        speed_mode = parts[3] if len(parts) == 4 else "timed"
        for spec in scenarios:
            configs.append(with_overrides(RunConfig(scenario=spec, seed=args.seed), {
                "planning.planner": planner, "prediction.model": predictor, "control.tracker": controller,
                "planning.reference.speed_mode": speed_mode, "video.enabled": False, **overrides}))
            keys.append(combo)
    n_paper = len(scenarios) - len(windows)
    env = environment()  # the CPU and package versions: printed and written with the rides
    print(f"{len(scenarios)} scenarios ({len(windows)} replay windows + {n_paper} paper scenarios) x {len(args.configs)} "
          f"configurations = {len(configs)} runs on {args.workers} workers; date {time.strftime('%Y-%m-%d')}\n{env}", flush=True)
    t0 = time.perf_counter()
    done = [0]

    def report(i, m):
        done[0] += 1
        if args.verbose and "error" not in m:
            print(f"  {keys[i]:28s} {m['scenario']:22s} {m['outcome']:10s} contacts {m['n_collisions']} "
                  f"(moving {m['n_collisions_moving']})  min {metres(m['min_distance_m'])} m  "
                  f"t {m['sim_time_s']:.1f} s", flush=True)
        if done[0] % 20 == 0 or "error" in m:
            print(f"  {done[0]}/{len(configs)} runs, {time.perf_counter() - t0:.0f} s"
                  + (f"  ERROR {m['scenario']}: {m['error']}" if "error" in m else ""), flush=True)

    metrics = run_many(configs, workers=args.workers, on_result=report, results_path=args.results,
                       backend=args.backend, address=args.address)
    print(f"\nall runs: {time.perf_counter() - t0:.0f} s\n")
    text, table = summary_table(metrics, keys, list(args.configs))
    print(text)
    print()
    print(per_scene_table(metrics, keys, list(args.configs)))
    bounds = failures_against_bound(metrics, keys, scenarios) if args.bound else None
    if args.against is not None:
        print(f"\nRide by ride against {args.against}:\n")
        print(format_pairing(pair_runs(against, metrics), args.against.stem, "this run"))
    if args.plot:
        _plot(metrics, keys, args.plot)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"summary": table, "environment": env, "runs": metrics, "windows": [w.__dict__ for w in windows],
                                         "bounds": bounds}, indent=2, default=str) + "\n")


def failures_against_bound(metrics: list[dict], keys: list[str], scenarios: list) -> dict:
    """Every failed ride classed by its window's clairvoyant bound (one search per window); prints the table."""
    from ecas_mj.scenarios.clairvoyant import bound_class, clairvoyant_bound, default_lookup

    by_label = {spec.label(): spec for spec in scenarios if spec.scene}  # replay windows (the bound needs a replay)
    failed = [(k, m) for k, m in zip(keys, metrics) if "error" not in m and not m["success"] and m["scenario"] in by_label]
    windows = sorted({m["scenario"] for _, m in failed})
    lookup = default_lookup() if windows else None
    bounds = {}
    for label in progress(windows, "clairvoyant bounds"):
        r = clairvoyant_bound(by_label[label], lookup=lookup)
        bounds[label] = {"found": bool(r["found"]), "best_clearance_m": r.get("best_clearance_m"),
                         "time_to_goal_s": r.get("time_to_goal_s"), "class": bound_class(r)}
    print("\nFailed rides against the clairvoyant bound of their window:\n")
    print("| configuration | window | outcome | contacts (at fault) | closest [m] | bound |\n|---|---|---|---|---|---|")
    for k, m in failed:
        print(f"| {k} | {m['scenario']} | {m['outcome']} | {m['n_collisions']} ({m['n_at_fault']}) | "
              f"{metres(m['min_distance_m'])} | {bounds[m['scenario']]['class']} |")
    existed = sum(bounds[m["scenario"]]["found"] for _, m in failed)
    print(f"\n{existed} of {len(failed)} failed replay rides had a clean ride in their window.")
    return bounds


def summary_table(metrics: list[dict], keys: list[str], configs: list[str]) -> tuple[str, dict]:
    """The benchmark's main table (markdown) and its summaries per configuration."""
    lines: list[str] = []
    lines.append("| configuration (planner+predictor+controller+speed) | runs | success [95% interval] | success, contacts while standing forgiven | collision [95%] | collisions moving/standing "
          "| at fault [95%] | success, no at-fault contact | TTC < 0.95 s | TTC p5 [s] | within 0.5 m mean [s] | uncomfortable mean [s] "
          "| falls (without a contact) | kerb touched | min distance mean [m] | min distance p5 [m] | time to goal mean [s] "
          "| plan-vs-ride error mean / p95 [m] | real-time factor median / min (wall) | median / min (CPU) | MPC solves > 40 ms CPU "
          "| time limit | pedestrians' lost time mean [s] |")
    lines.append("|" + " --- |" * 23)
    table = {}
    for combo in configs:
        s = summarise([m for m, k in zip(metrics, keys) if k == combo])
        table[combo] = s
        if "success_rate" not in s:
            lines.append(f"| {combo} | {s['runs']} | all {s['errors']} runs failed |" + " |" * 21)
            continue
        lines.append(f"| {combo} | {s['runs']}{' (' + str(s['errors']) + ' errors)' if s['errors'] else ''} | "
              f"{_rate(s['success_rate'], s['success_interval'])} | {100 * s['success_moving_rate']:.0f}% | "
              f"{_rate(s['collision_rate'], s['collision_interval'])} | "
              f"{s['collisions_moving']}/{s['collisions_standing']} | {_rate(s['at_fault_rate'], s['at_fault_interval'])} | "
              f"{100 * s['success_no_at_fault_rate']:.0f}% | {100 * s['ttc_violation_rate']:.0f}% | {s['min_ttc_p5_s']:.2f} | "
              f"{s.get('intrusion_mean_s', float('nan')):.2f} | "
              f"{s['uncomfortable_mean_s']:.1f} | {100 * s['fall_rate']:.0f}% ({s.get('falls_without_contact', '-')}) | "
              f"{100 * s['kerb_rate']:.0f}% | "
              f"{s['min_distance_mean_m']:.2f} | {s['min_distance_p5_m']:.2f} | {s['time_to_goal_mean_s']:.1f} | "
              f"{metres(s.get('plan_error_mean_m'))} / {metres(s.get('plan_error_p95_m'))} | "
              f"{s['realtime_factor_median']:.1f} / {s['realtime_factor_min']:.1f} | "
              f"{s['realtime_factor_cpu_median']:.1f} / {s['realtime_factor_cpu_min']:.1f} | "
              f"{s['solves_over_deadline_cpu']} of {s['solves']} | {100 * s['time_limit_rate']:.0f}% | "
              f"{'-' if s['pedestrian_delay_mean_s'] is None else format(s['pedestrian_delay_mean_s'], '.1f')} |")
    return "\n".join(lines), table


def _plot(metrics: list[dict], keys: list[str], path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    failures = plot_batch(metrics, keys, path)
    print(f"\nwrote {path}; {len(failures)} failed rides (rerun one with ecas-mj run --scene S --t0 T --start X,Y "
          f"--goal X,Y to see its video):")
    for line in failures:
        print(f"  {line}")


def _rate(rate: float, interval) -> str:
    """A rate with its 95% Wilson interval, in percent."""
    return percent(rate, interval)


def per_scene_table(metrics: list[dict], keys: list[str], configs: list[str]) -> str:
    """Markdown: successes per scene (replay scene files, then the paper's scenarios) for each configuration."""
    def scene(m):
        return m.get("scenario", "?").split("@")[0]
    scenes = sorted({scene(m) for m in metrics}, key=lambda s: (s in ("parallel", "crossing"), s))
    lines = ["Successes per scene:", "", "| configuration | " + " | ".join(scenes) + " |",
             "| --- |" + " --- |" * len(scenes)]
    for combo in configs:
        rows = [m for m, k in zip(metrics, keys) if k == combo]
        cells = []
        for sc in scenes:
            mine = [m for m in rows if scene(m) == sc]
            cells.append(f"{sum(bool(m.get('success')) for m in mine)}/{len(mine)}")
        lines.append(f"| {combo} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


if __name__ == "__main__":
    main()
