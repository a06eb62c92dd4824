"""`ecas-mj run`: one closed-loop ride, written to a run directory."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path


def _point(text: str) -> tuple[float, float]:
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected X,Y in metres (e.g. 2.0,5.5), got {text!r}") from None
    return (x, y)


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("run", help="closed loop: predict, plan and track on the MuJoCo scooter among pedestrians")
    src = p.add_mutually_exclusive_group()
    src.add_argument("--scenario", choices=["parallel", "crossing"], default=None, help="an embedded scenario (default: crossing)")
    src.add_argument("--scenario-file", type=Path, default=None, help="a scenario JSON file (README: Scenario files)")
    src.add_argument("--scene", default=None, help="an ETH/UCY scene (biwi_eth, crowds_zara01, students003, ... or eth, hotel, zara1, zara2, univ)")
    p.add_argument("--t0", type=float, default=0.0, help="replay: seconds of real time after the scene file's first frame")
    p.add_argument("--start", type=_point, default=None, help="X,Y [m] in the scene's world frame")
    p.add_argument("--goal", type=_point, default=None, help="X,Y [m] in the scene's world frame")
    p.add_argument("--speed", type=float, default=None, help="reference speed [m/s] (at most 20 km/h = 5.56 m/s)")
    p.add_argument("--start-speed", type=float, default=None,
                   help="speed [m/s] the scooter rides in at (default: the reference speed; 0 = from rest)")
    p.add_argument("--speed-mode", default="timed", choices=["timed", "proximity", "constant"],
                   help="how the speed reacts to predicted pedestrians: a timed speed plan (yield, wait, go first; "
                        "default), slowing where near, or not at all")
    p.add_argument("--predictor", default="sr-lstm", choices=["sr-lstm", "lstm", "cv", "cv-avg2", "oracle"])
    p.add_argument("--planner", default="temporal", choices=["temporal", "paper", "straight"])
    p.add_argument("--controller", default="mpc", choices=["mpc", "pure-pursuit", "stanley"])
    p.add_argument("--pedestrians", default="replay", choices=["replay", "yielding"],
                   help="replay: they walk their recorded tracks as if the scooter were not there (default); "
                        "yielding: they step aside or wait rather than walk into it (RunConfig.yielding)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--noise", type=float, default=0.0, help="perception noise std [m]")
    p.add_argument("--miss", type=float, default=0.0, help="probability of a missed detection per pedestrian and step")
    p.add_argument("--track", action="store_true",
                   help="filter the detections per pedestrian (Kalman) and coast missed ones for up to 1.2 s")
    p.add_argument("--out", type=Path, default=None, help="run directory (default: runs/<scenario>-<predictor>-<planner>-<controller>)")
    p.add_argument("--no-video", action="store_true", help="skip video.mp4 (the loop runs faster)")
    p.add_argument("--json", type=Path, default=None, help="also write the metrics here")
    p.add_argument("--data-dir", default=None, help="ETH/UCY directory for --scene (default: $ECAS_MJ_DATA)")
    p.add_argument("--set", nargs="*", default=[], metavar="FIELD=VALUE", dest="run_set",
                   help="set a field of RunConfig (a Python literal), a dotted name for a section's field, e.g. "
                        "keep_clear_weight=0 rates.replan_dt=0.2 (README: Closed loop)")
    p.set_defaults(func=_run)


def _with_set(cfg, items: list[str]):
    """``cfg`` with the ``--set FIELD=VALUE`` items applied; a clear SystemExit on a bad one."""
    from ecas_mj.config import parse_assignments, with_overrides

    try:
        return with_overrides(cfg, dict(parse_assignments(items)))
    except (ValueError, TypeError) as err:
        raise SystemExit(f"ecas-mj run --set {err}") from None


def _run(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.table import Table

    from ecas_mj.config import PerceptionConfig, RunConfig, VideoConfig, YieldConfig
    from ecas_mj.scenarios import ScenarioSpec
    from ecas_mj.loop import run

    if args.scene is not None:
        spec = ScenarioSpec(name=None, scene=args.scene, t0=args.t0, start=args.start, goal=args.goal,
                            speed=args.speed, start_speed=args.start_speed, data_dir=args.data_dir)
    elif args.scenario_file is not None:
        spec = ScenarioSpec(name=None, file=str(args.scenario_file), start=args.start, goal=args.goal, speed=args.speed,
                            start_speed=args.start_speed)
    else:
        spec = ScenarioSpec(name=args.scenario or "crossing", start=args.start, goal=args.goal, speed=args.speed,
                            start_speed=args.start_speed)
    cfg = RunConfig(scenario=spec, predictor=args.predictor, planner=args.planner, controller=args.controller,
                    speed_mode=args.speed_mode,
                    seed=args.seed, perception=PerceptionConfig(noise_std=args.noise, miss_prob=args.miss, track=args.track),
                    video=VideoConfig(enabled=not args.no_video), yielding=YieldConfig(enabled=args.pedestrians == "yielding"))
    if args.run_set:
        cfg = _with_set(cfg, args.run_set)
    out = args.out or Path("runs") / f"{spec.label().replace('@', '-')}-{args.predictor}-{args.planner}-{args.controller}"
    console = Console()
    start = time.perf_counter()
    with console.status(f"riding {spec.label()} with {args.predictor} + {args.planner} + {args.controller} ..."):
        result = run(cfg, out_dir=out)
    m = result.metrics
    table = Table(title=f"{spec.label()}: {args.predictor} + {args.planner} + {args.controller}")
    table.add_column("metric")
    table.add_column("value", justify="right")

    def fmt(v):
        if isinstance(v, float):
            return f"{v:.3f}"
        if isinstance(v, dict):
            return " / ".join("-" if x is None else f"{x:.2f}" for x in v.values())
        return str(v)

    for key in ("outcome", "success", "n_collisions", "n_centre_overlaps", "min_distance_m", "intrusion_s",
                "time_to_goal_s", "path_length_ratio", "cross_track_rms_m", "max_decel_mps2", "jerk_rms",
                "predict_ms", "plan_ms", "solve_ms", "realtime_factor", "pedestrians_stepped_aside",
                "pedestrians_waited", "pedestrian_delay_s"):
        if m[key] is None and key.startswith("pedestrian"):
            continue  # a pure replay: nobody reacts
        label = key + (" (median / p95)" if key.endswith("_ms") else "")
        table.add_row(label, fmt(m[key]))
    console.print(table)
    console.print(f"wrote {out}/ (metrics.json, config.json, trajectory.csv, summary.png"
                  f"{', video.mp4' if cfg.video.enabled else ''}) in {time.perf_counter() - start:.1f} s")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(m, indent=2) + "\n")
    return 0
