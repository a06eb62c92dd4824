"""`ecas-mj`: the command line. Each subcommand parses, builds a config, calls one library function and prints.

    ecas-mj run      one closed-loop ride (evaluation.run_to_dir)
    ecas-mj predict  eval | train a pedestrian predictor (prediction.evaluate / prediction.train)
    ecas-mj plan     one plan on an embedded scenario or a scenario file (planning.evaluate.plan_scenario)
    ecas-mj track    a tracker along a test path, no pedestrians (control.tracking.track)
    ecas-mj replay   the scooter riding straight through a replayed ETH/UCY scene (sim.drive.run_drive)

Every command that has a configuration takes ``--set section.field=value`` (RunConfig's sections,
docs/config.md). The stage modules are imported inside each command (nothing imports this module, so
this hides no cycle) so that ``ecas-mj --help`` answers at once.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import sys
import time
from pathlib import Path

from ecas_mj import __version__

SPEED_LIMIT = 20 / 3.6  # m/s (planning.base.SPEED_LIMIT; repeated here only for the help text)
_POINT_OPTIONS = ("--start", "--goal")


def _point(text: str) -> tuple[float, float]:
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected X,Y in metres (e.g. 2.0,5.5 or -3,5), got {text!r}") from None
    return (x, y)


def _add_set(p: argparse.ArgumentParser) -> None:
    p.add_argument("--set", nargs="*", default=[], metavar="SECTION.FIELD=VALUE", dest="overrides",
                   help="set any field of the run's configuration, e.g. planning.planner=paper "
                        "control.mpc.w_speed=20 world.crowd=yielding (docs/config.md lists them all)")


def _overridden(cfg, items: list[str]):
    from ecas_mj.config import parse_assignments, with_overrides

    try:
        return with_overrides(cfg, parse_assignments(items))
    except ValueError as err:
        raise ValueError(f"--set {err}") from None


def _writable(path: Path, what: str) -> None:
    """Fail now, not after the simulation, when ``path`` (a file or a directory to be) cannot be written."""
    target = path.parent  # (a run directory is written beside itself first, then moved into place)
    try:
        target.mkdir(parents=True, exist_ok=True)
        probe = target / f".ecas-mj-write-test-{os.getpid()}"
        probe.write_text("")
        probe.unlink()
    except OSError as err:
        raise ValueError(f"cannot write {what} {path}: {err.strerror or err}") from None


# --- run -----------------------------------------------------------------------------------------
def _register_run(sub) -> None:
    p = sub.add_parser("run", help="closed loop: predict, plan and track on the MuJoCo scooter among pedestrians")
    src = p.add_mutually_exclusive_group()
    src.add_argument("--config", type=Path, default=None, help="a run's config.json: rerun it exactly (--set on top)")
    src.add_argument("--scenario", choices=["parallel", "crossing"], default=None, help="an embedded scenario (default: crossing)")
    src.add_argument("--scenario-file", type=Path, default=None, help="a scenario JSON file (README: Scenario files)")
    src.add_argument("--scene", default=None, help="an ETH/UCY scene (biwi_eth, crowds_zara01, students003, ... or eth, hotel, zara1, zara2, univ)")
    p.add_argument("--t0", type=float, default=None, help="replay: seconds of real time after the scene file's first frame")
    p.add_argument("--start", type=_point, default=None, help="X,Y [m] in the scene's world frame")
    p.add_argument("--goal", type=_point, default=None, help="X,Y [m] in the scene's world frame")
    p.add_argument("--speed", type=float, default=None, help=f"reference speed [m/s], at most 20 km/h = {SPEED_LIMIT:.2f}")
    p.add_argument("--start-speed", type=float, default=None, help="speed [m/s] the scooter rides in at (default: the reference speed; 0 = from rest)")
    p.add_argument("--speed-mode", default=None, choices=["timed", "proximity", "constant"],
                   help="how the speed reacts to predicted pedestrians: a timed speed plan (yield, wait, go first; "
                        "default), slowing where near, or not at all")
    p.add_argument("--predictor", default=None, choices=["sr-lstm", "lstm", "cv", "cv-avg2", "oracle"], help="default sr-lstm")
    p.add_argument("--planner", default=None, choices=["kinodynamic", "temporal", "paper", "straight", "social-force"],
                   help="default kinodynamic (a search over the scooter's own kinematics); temporal: the time-aware APF "
                        "planner with its speed plan; social-force: the scooter as an agent of pysocialforce's model (a baseline)")
    p.add_argument("--controller", default=None, choices=["mpc", "pure-pursuit", "stanley"], help="default mpc")
    p.add_argument("--pedestrians", default=None, choices=["replay", "orca", "social-force", "yielding"],
                   help="replay: they walk their recorded tracks as if the scooter were not there (default); "
                        "orca: they follow their recording and go round the scooter (ORCA, pyrvo); social-force: "
                        "the same with pysocialforce's forces; yielding: they step aside or wait (a home-made rule)")
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("--noise", type=float, default=None, help="perception noise std [m]")
    p.add_argument("--miss", type=float, default=None, help="probability of a missed detection per pedestrian and step")
    p.add_argument("--track", action=argparse.BooleanOptionalAction, default=None,
                   help="filter the detections per pedestrian (Kalman) and coast missed ones (default: on with --noise or --miss)")
    p.add_argument("--out", type=Path, default=None, help="run directory (default: runs/<scenario>-<predictor>-<planner>-<controller>)")
    p.add_argument("--no-video", action="store_true", help="skip video.mp4 (the loop runs faster)")
    p.add_argument("--json", type=Path, default=None, help="also write the metrics here")
    p.add_argument("--data-dir", default=None, help="ETH/UCY directory for --scene (default: $ECAS_MJ_DATA)")
    _add_set(p)
    p.set_defaults(func=_run)


def run_config(args: argparse.Namespace):
    """The RunConfig a ``run`` command line asks for: the loaded --config or the defaults, the flags given,
    then --set."""
    import dataclasses

    from ecas_mj.config import RunConfig, load_config, with_overrides

    cfg = load_config(args.config) if args.config is not None else RunConfig()
    spec = cfg.scenario
    if args.scene is not None:
        spec = dataclasses.replace(spec, name=None, file=None, scene=args.scene)
    elif args.scenario_file is not None:
        spec = dataclasses.replace(spec, name=None, file=str(args.scenario_file), scene=None)
    elif args.scenario is not None:
        spec = dataclasses.replace(spec, name=args.scenario, file=None, scene=None)
    flags = {"t0": args.t0, "start": args.start, "goal": args.goal, "speed": args.speed,
             "start_speed": args.start_speed, "data_dir": args.data_dir}
    spec = dataclasses.replace(spec, **{k: v for k, v in flags.items() if v is not None})
    overrides = {"prediction.model": args.predictor, "planning.planner": args.planner,
                 "control.tracker": args.controller, "planning.reference.speed_mode": args.speed_mode,
                 "world.crowd": args.pedestrians, "seed": args.seed, "perception.noise_std": args.noise,
                 "perception.miss_prob": args.miss, "perception.tracks.enabled": args.track,
                 "video.enabled": False if args.no_video else None}
    cfg = with_overrides(dataclasses.replace(cfg, scenario=spec), {k: v for k, v in overrides.items() if v is not None})
    return _overridden(cfg, args.overrides)


def _run(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.table import Table

    from ecas_mj.evaluation import run_to_dir, write_json

    cfg = run_config(args)
    out = args.out or Path("runs") / cfg.label()
    _writable(out, "directory")
    if args.json:
        _writable(args.json, "file")
    console = Console(stderr=not sys.stdout.isatty())
    what = f"{cfg.prediction.model} + {cfg.planning.planner} + {cfg.control.tracker}"
    start = time.perf_counter()
    with _progress(console, unit="s simulated") as bar:
        task = bar.add_task(f"riding {cfg.scenario.label()} with {what}", total=None)

        def ridden(t, limit):
            bar.update(task, completed=round(t, 1), total=round(limit, 1))

        result = run_to_dir(cfg, out, progress=ridden)
    m = result.metrics
    table = Table(title=f"{cfg.scenario.label()}: {what}")
    table.add_column("metric")
    table.add_column("value", justify="right")

    def fmt(v):
        if isinstance(v, float):
            return f"{v:.3f}"
        if isinstance(v, dict):
            return " / ".join("-" if x is None else f"{x:.2f}" for x in v.values())
        return str(v)

    for key in ("outcome", "success", "n_collisions", "n_centre_overlaps", "min_distance_m", "intrusion_s",
                "time_to_goal_s", "path_length_ratio", "cross_track_rms_m", "plan_error_mean_m", "plan_error_max_m",
                "max_decel_mps2", "jerk_rms",
                "predict_ms", "plan_ms", "solve_ms", "realtime_factor", "pedestrians_stepped_aside",
                "pedestrians_waited", "pedestrian_delay_s", "pedestrian_deviation_mean_m", "pedestrian_deviation_max_m"):
        if m[key] is None and key.startswith("pedestrian"):
            continue  # a pure replay: nobody reacts
        table.add_row(key + (" (median / p95)" if key.endswith("_ms") else ""), fmt(m[key]))
    Console().print(table)
    Console().print(f"wrote {out}/ (metrics.json, config.json, trajectory.csv, summary.png"
                    f"{', video.mp4' if cfg.video.enabled else ''}) in {time.perf_counter() - start:.1f} s")
    if args.json:
        write_json(args.json, m)
    return 0


def _progress(console, unit: str = "done"):
    """A rich progress bar on ``console`` (what is done of how much, elapsed and left); quiet when not a terminal."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    return Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TextColumn(unit),
                    TimeElapsedColumn(), TimeRemainingColumn(), console=console, disable=not console.is_terminal)


# --- predict ---------------------------------------------------------------------------------------
def _register_predict(sub) -> None:
    from ecas_mj.data import SPLITS

    models = ["cv", "cv-avg2", "cv-avg3", "lstm", "sr-lstm"]
    predict = sub.add_parser("predict", help="pedestrian trajectory prediction")
    psub = predict.add_subparsers(dest="predict_command", required=True)
    ev = psub.add_parser("eval", help="ADE/FDE on the ETH/UCY leave-one-out test scenes")
    ev.add_argument("--model", default="cv", choices=models)
    ev.add_argument("--split", default="all", choices=[*SPLITS, "all"])
    ev.add_argument("--part", default="test", choices=["test", "val"], help="score on the test files (default) or the val files")
    ev.add_argument("--min-agents", type=int, default=2, help="keep windows with at least this many agents (2: Social-GAN, 1: Schöller et al.)")
    ev.add_argument("--data-dir", default=None, help="ETH/UCY directory (default: $ECAS_MJ_DATA)")
    ev.add_argument("--json", type=Path, default=None, help="also write the results to this JSON file")
    ev.set_defaults(func=_predict_eval)
    tr = psub.add_parser("train", help="train SR-LSTM or the vanilla LSTM on a split (checkpoints every epoch, resumes)")
    tr.add_argument("--model", default="sr-lstm", choices=["sr-lstm", "lstm"])
    tr.add_argument("--split", required=True, choices=list(SPLITS))
    tr.add_argument("--epochs", type=int, default=None, help="epochs (default: the TrainConfig default)")
    tr.add_argument("--out", type=Path, default=None, help="weights file (default: the shipped ecas_mj/prediction/weights/MODEL_SPLIT.pt)")
    tr.add_argument("--checkpoint", type=Path, default=None, help="resume file (default: OUT with suffix .ckpt)")
    tr.add_argument("--seed", type=int, default=0)
    tr.add_argument("--threads", type=int, default=1, help="torch threads (1 is fastest for this small model on 2 cores)")
    tr.add_argument("--data-dir", default=None, help="ETH/UCY directory (default: $ECAS_MJ_DATA)")
    tr.add_argument("--no-test", action="store_true", help="skip the final test-set scoring")
    tr.set_defaults(func=_predict_train)


def _predict_eval(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.table import Table

    from ecas_mj.data import SPLITS
    from ecas_mj.prediction.evaluate import evaluate

    if args.json:
        _writable(args.json, "file")
    splits = list(SPLITS) if args.split == "all" else [args.split]
    console = Console()
    with _progress(console) as bar:
        task = bar.add_task(f"{args.model} on {', '.join(splits)}", total=len(splits))

        def done(split, score):
            bar.console.print(f"  {split}: ADE/FDE {score['ade']:.3f} / {score['fde']:.3f} m ({score['n']} agents)")
            bar.advance(task)

        result = evaluate(args.model, splits, min_agents=args.min_agents, data_dir=args.data_dir, part=args.part,
                          on_split=done)
    table = Table(title=f"{args.model}: ADE/FDE \\[m], {args.part} windows with >= {args.min_agents} agents")
    for col in ("split", "ADE", "FDE", "n", "time [s]"):
        table.add_column(col, justify="left" if col == "split" else "right")
    for name, r in result["splits"].items():
        table.add_row(name, f"{r['ade']:.3f}", f"{r['fde']:.3f}", str(r["n"]), f"{r['seconds']:.2f}")
    table.add_row("avg", f"{result['avg']['ade']:.3f}", f"{result['avg']['fde']:.3f}", "", f"{result['seconds']:.2f}", style="bold")
    console.print(table)
    if args.json:
        args.json.write_text(json.dumps(result, indent=2) + "\n")
        console.print(f"wrote {args.json}")
    return 0


def _predict_train(args: argparse.Namespace) -> int:
    import dataclasses

    import torch

    from ecas_mj.prediction.train import TrainConfig, train

    torch.set_num_threads(args.threads)
    cfg = TrainConfig(model=args.model, split=args.split, seed=args.seed)
    if args.epochs is not None:
        cfg = dataclasses.replace(cfg, epochs=args.epochs)
    record = train(cfg, out=args.out, data_dir=args.data_dir, checkpoint=args.checkpoint, evaluate_test=not args.no_test)
    val = record["val"]
    print(f"{args.model} {args.split}: chosen epoch {record['chosen_epoch']}/{record['epochs']}, "
          f"val ADE/FDE {val['ade']:.3f}/{val['fde']:.3f} m, train time {record['train_seconds']:.0f} s")
    for key in ("test_min_agents_2", "test_min_agents_1"):
        if key in record:
            print(f"  {key}: ADE/FDE {record[key]['ade']:.3f}/{record[key]['fde']:.3f} m (n={record[key]['n']})")
    return 0


# --- plan ------------------------------------------------------------------------------------------
def _register_plan(sub) -> None:
    plan = sub.add_parser("plan", help="plan a path on the artificial potential field")
    which = plan.add_mutually_exclusive_group(required=True)
    which.add_argument("--scenario", choices=["parallel", "crossing"], help="one of the paper's embedded scenarios")
    which.add_argument("--scenario-file", type=Path, help="a JSON scenario file (README: Scenario files)")
    plan.add_argument("--planner", default="paper", choices=["paper", "temporal", "straight", "social-force"],
                      help="paper: the eCAS walk on the grid field; temporal: the time-aware planner; straight: the baseline; "
                           "social-force: the scooter as an agent of pysocialforce's model")
    plan.add_argument("--seed", type=int, default=0, help="seed of the random perturbations (escapes)")
    plan.add_argument("--plot", type=Path, default=None, help="write the figure (energy surfaces and scene) to this PNG")
    plan.add_argument("--json", type=Path, default=None, help="write the plan and its measures to this JSON file")
    plan.add_argument("--set", nargs="*", default=[], metavar="planning.SECTION.FIELD=VALUE", dest="overrides",
                      help="set a field of the planner's section, e.g. planning.paper.max_step_m=0.2")
    plan.set_defaults(func=_plan)


def _plan(args: argparse.Namespace) -> int:
    import dataclasses

    from rich.console import Console
    from rich.table import Table

    from ecas_mj.config import RunConfig
    from ecas_mj.planning.registry import default_config
    from ecas_mj.planning.evaluate import plan_scenario
    from ecas_mj.scenarios import get_scenario, load_scenario_file

    for path in (args.json, args.plot):
        if path:
            _writable(path, "file")
    scenario = get_scenario(args.scenario) if args.scenario else load_scenario_file(args.scenario_file)
    if _distance(scenario.start, scenario.goal) < 1e-6:
        raise ValueError(f"{scenario.name}: start and goal are the same point; nothing to plan")
    config = None
    if args.overrides:  # the planner's own section of a run's configuration (its default is the planner's)
        base = RunConfig()
        base = dataclasses.replace(base, planning=dataclasses.replace(
            base.planning, planner=args.planner, paper=default_config("paper"), temporal=default_config("temporal")))
        config = _overridden(base, args.overrides).planning.planner_config()
    result, summary = plan_scenario(scenario, args.planner, args.seed, config=config)
    console = Console()
    table = Table(title=f"{scenario.name}: {args.planner} planner, seed {args.seed}")
    table.add_column("measure")
    table.add_column("value", justify="right")
    clearance = summary["min_clearance_m"]
    rows = [
        ("reached goal", str(summary["reached_goal"])),
        ("iterations", str(summary["iterations"])),
        ("escapes (indirect points)", str(summary["escapes"])),
        ("path length \\[m]", f"{summary['path_length_m']:.2f} (straight {summary['straight_distance_m']:.2f})"),
        (f"min timed clearance at {scenario.speed:g} m/s \\[m]", "none" if clearance is None else f"{clearance:.2f}"),
        ("plan time \\[ms]", f"{summary['plan_time_ms']:.1f}"),
    ]
    for name, value in rows:
        table.add_row(name, value)
    console.print(table)
    if args.json:
        args.json.write_text(json.dumps(summary, indent=1) + "\n")
        console.print(f"wrote {args.json}")
    if args.plot:
        from ecas_mj.data import DT, PRED_LEN
        from ecas_mj.planning.plot import plot_plan

        plot_plan(scenario, result, args.planner, config or default_config(args.planner), scenario.prediction(0.0, PRED_LEN, DT),
                  args.plot, seed=args.seed)
        console.print(f"wrote {args.plot}")
    return 0


def _distance(a, b) -> float:
    return float(((float(a[0]) - float(b[0])) ** 2 + (float(a[1]) - float(b[1])) ** 2) ** 0.5)


# --- track -----------------------------------------------------------------------------------------
def _register_track(sub) -> None:
    from ecas_mj.control.paths import PATHS

    track = sub.add_parser("track", help="follow a test path with the MPC, pure pursuit or Stanley")
    src = track.add_mutually_exclusive_group(required=True)
    src.add_argument("--path", choices=PATHS, help="a built-in test path")
    src.add_argument("--path-file", type=Path, help="a CSV of x,y rows in metres (optional third column speed [m/s])")
    track.add_argument("--controller", default="mpc", choices=["mpc", "pure-pursuit", "stanley"])
    track.add_argument("--speed", type=float, default=3.0, help="reference speed [m/s] (rows of a CSV may set their own)")
    track.add_argument("--plant", default="mujoco", choices=["mujoco", "kinematic"], help="the MuJoCo scooter (default) or the kinematic bicycle")
    track.add_argument("--mpc-config", type=Path, default=None, help="MPC settings JSON (e.g. from scripts/tune_mpc.py)")
    track.add_argument("--video", type=Path, default=None, help="write an MP4 of the run (MuJoCo plant)")
    track.add_argument("--json", type=Path, default=None, help="write the metrics to this JSON file")
    track.add_argument("--set", nargs="*", default=[], metavar="control.TRACKER.FIELD=VALUE", dest="overrides",
                       help="set a field of the tracker's section, e.g. control.mpc.solver=ipopt control.mpc.w_speed=20")
    track.set_defaults(func=_track)


def _track(args: argparse.Namespace) -> int:
    import dataclasses

    from rich.console import Console
    from rich.table import Table

    from ecas_mj.config import ControlConfig, RunConfig
    from ecas_mj.control.mpc import load_mpc_config
    from ecas_mj.testbench.tracking import track

    if not 0 < args.speed <= SPEED_LIMIT + 1e-9:
        raise ValueError(f"--speed must be in (0, {SPEED_LIMIT:.2f}] m/s (20 km/h), got {args.speed}")
    if args.video and args.plant != "mujoco":
        raise ValueError("--video needs the MuJoCo plant (--plant mujoco)")
    for path in (args.json, args.video):
        if path:
            _writable(path, "file")
    control = ControlConfig(tracker=args.controller)
    if args.mpc_config:
        control = dataclasses.replace(control, mpc=load_mpc_config(args.mpc_config))
    control = _overridden(dataclasses.replace(RunConfig(), control=control), args.overrides).control
    config = control.tracker_config()
    console = Console()
    path = args.path or args.path_file
    with console.status(f"tracking {path} with {args.controller} at {args.speed} m/s on the {args.plant} plant ..."):
        if args.video:
            from ecas_mj.testbench.video import track_with_video

            result = track_with_video(path, args.controller, args.speed, config, args.video)
        else:
            result = track(path, args.controller, args.speed, plant=args.plant, controller_config=config)
    table = Table(title=f"{args.controller} on {result.path} at {args.speed} m/s ({args.plant})")
    for col in ("metric", "value"):
        table.add_column(col, justify="left" if col == "metric" else "right")
    table.add_row("cross-track RMS \\[m]", f"{result.cross_track_rms_m:.4f}")
    table.add_row("cross-track max \\[m]", f"{result.cross_track_max_m:.4f}")
    table.add_row("heading RMS \\[rad]", f"{result.heading_rms_rad:.4f}")
    table.add_row("speed RMS \\[m/s]", f"{result.speed_rms_mps:.4f}")
    table.add_row("completed", f"{result.completed} ({result.reason})")
    if result.solve_ms:
        s = result.solve_ms
        table.add_row(f"solve \\[ms] ({config.solver})", f"median {s['median']:.2f}, p95 {s['p95']:.2f}, max {s['max']:.2f}")
        table.add_row("fallback steps", str(result.fallback_steps))
    console.print(table)
    if args.json:
        result.write_json(args.json)
        console.print(f"wrote {args.json}")
    if args.video:
        console.print(f"wrote {args.video}")
    return 0 if result.completed else 1


# --- replay ----------------------------------------------------------------------------------------
def _register_replay(sub) -> None:
    rp = sub.add_parser("replay", help="scooter riding straight through a replayed ETH/UCY scene")
    rp.add_argument("--scene", default="zara1",
                    help="scene file (biwi_eth, crowds_zara01, students003, ...) or split alias (eth, hotel, zara1, zara2, univ)")
    rp.add_argument("--t0", type=float, default=0.0, help="start, seconds of real time after the file's first frame")
    rp.add_argument("--duration", type=float, default=20.0, help="seconds to simulate")
    rp.add_argument("--video", type=Path, default=None, help="write an MP4 here")
    rp.add_argument("--speed", type=float, default=3.0, help="cruise speed [m/s] (capped at 20 km/h)")
    rp.add_argument("--lane-y", type=float, default=None, help="y [m] of the straight line ridden (default: nearest the middle with 1 m clearance from every pedestrian)")
    rp.add_argument("--camera", default="chase+top", choices=["chase+top", "chase", "top", "follow", "follow+top"],
                    help="video camera(s); two joined by + are side by side")
    rp.add_argument("--width", type=int, default=640)
    rp.add_argument("--height", type=int, default=480)
    rp.add_argument("--fps", type=float, default=30.0)
    rp.add_argument("--data-dir", default=None, help="ETH/UCY directory (default: $ECAS_MJ_DATA)")
    rp.set_defaults(func=_replay)


def _replay(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.table import Table

    from ecas_mj.sim.drive import DriveConfig, run_drive
    from ecas_mj.sim.render import RenderConfig

    if not args.duration > 0:
        raise ValueError(f"--duration must be positive, got {args.duration}")
    if not 0 < args.speed <= SPEED_LIMIT + 1e-9:
        raise ValueError(f"--speed must be in (0, {SPEED_LIMIT:.2f}] m/s (20 km/h), got {args.speed}")
    if not args.t0 >= 0:
        raise ValueError(f"--t0 must be >= 0 s, got {args.t0}")
    if args.video:
        _writable(args.video, "file")
    cfg = DriveConfig(scene=args.scene, t0=args.t0, duration=args.duration, speed=args.speed, lane_y=args.lane_y,
                      data_dir=args.data_dir, video=str(args.video) if args.video else None,
                      render=RenderConfig(width=args.width, height=args.height, fps=args.fps, camera=args.camera))
    console = Console()
    with console.status(f"replaying {args.scene} from t0 = {args.t0:g} s for {args.duration:g} s ..."):
        r = run_drive(cfg)
    table = Table(title=f"replay {r.scene}: t0 {args.t0:g} s, {r.sim_time:g} s at {args.speed:g} m/s")
    table.add_column("quantity")
    table.add_column("value", justify="right")
    rows = [
        ("lane y \\[m]", f"{r.lane_y:.2f}"),
        ("pedestrians seen / mocap slots", f"{r.pedestrians_seen} / {r.n_slots}"),
        ("pedestrians touched", str(r.contacts)),
        ("closest pedestrian centre \\[m]", f"{r.min_distance:.2f}"),
        ("mean speed \\[m/s]", f"{r.mean_speed:.2f}"),
        ("max |roll| \\[deg]", f"{abs(r.max_abs_roll) * 57.2958:.1f}"),
        ("fallen", str(r.fallen)),
        ("wall time \\[s] (x real time)", f"{r.wall_time:.1f} ({r.sim_time / r.wall_time:.1f}x)"),
        ("video", f"{r.video} ({r.frames} frames)" if r.video else "-"),
    ]
    for k, v in rows:
        table.add_row(k, v)
    console.print(table)
    return 0


# --- the parser --------------------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ecas-mj",
        description="Active collision avoidance for e-scooters among pedestrians (MuJoCo, SR-LSTM, APF, MPC).",
    )
    parser.add_argument("--version", action="version", version=f"ecas-mj {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    for register in (_register_run, _register_predict, _register_plan, _register_track, _register_replay):
        register(sub)
    return parser


def _joined_points(argv: list[str]) -> list[str]:
    """``--start -3,5`` as ``--start=-3,5``: argparse takes a value that starts with '-' for an option."""
    out, i = [], 0
    while i < len(argv):
        if argv[i] in _POINT_OPTIONS and i + 1 < len(argv) and re.match(r"^-\d", argv[i + 1]):
            out.append(f"{argv[i]}={argv[i + 1]}")
            i += 2
            continue
        out.append(argv[i])
        i += 1
    return out


def _terminated(signum, frame) -> None:
    raise KeyboardInterrupt(f"signal {signal.Signals(signum).name}")


def main(argv: list[str] | None = None) -> int:
    os.environ.setdefault("MUJOCO_GL", "egl")
    args = build_parser().parse_args(_joined_points(list(sys.argv[1:] if argv is None else argv)))
    previous = signal.signal(signal.SIGTERM, _terminated)  # SIGTERM ends a run as Ctrl-C does (marked, not half-written)
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt as err:
        print(f"ecas-mj: interrupted ({err or 'Ctrl-C'}); nothing was replaced, the partial output is marked INTERRUPTED",
              file=sys.stderr)
        return 130
    except (ValueError, FileNotFoundError, KeyError) as err:
        # errors of input (bad file, bad option, missing data): one clear line, no traceback
        message = str(err).strip("'\"") if isinstance(err, KeyError) else str(err)
        print(f"ecas-mj: error: {message}", file=sys.stderr)
        return 2
    finally:
        signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":
    sys.exit(main())
