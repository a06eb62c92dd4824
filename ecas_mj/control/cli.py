"""`ecas-mj track ...`: run a tracking controller along a test path and report its tracking errors."""

from __future__ import annotations

import argparse
from pathlib import Path

from ecas_mj.control.registry import available_trackers
from ecas_mj.control.paths import PATHS
from ecas_mj.testbench.tracking import PLANTS


def register(subparsers: argparse._SubParsersAction) -> None:
    track = subparsers.add_parser("track", help="follow a test path with the MPC, pure pursuit or Stanley")
    src = track.add_mutually_exclusive_group(required=True)
    src.add_argument("--path", choices=PATHS, help="a built-in test path")
    src.add_argument("--path-file", type=Path, help="a CSV of x,y rows in metres (optional third column speed [m/s])")
    track.add_argument("--controller", default="mpc", choices=available_trackers())
    track.add_argument("--speed", type=float, default=3.0, help="reference speed [m/s] (rows of a CSV may set their own)")
    track.add_argument("--plant", default="mujoco", choices=PLANTS, help="the MuJoCo scooter (default) or the kinematic bicycle")
    track.add_argument("--mpc-config", type=Path, default=None, help="MPC settings JSON (e.g. from scripts/tune_mpc.py)")
    track.add_argument("--solver", default=None, help="override the MPC's solver (fatrop, ipopt, sqp-qrqp, sqp-osqp, sqp-hpipm)")
    track.add_argument("--video", type=Path, default=None, help="write an MP4 of the run (MuJoCo plant)")
    track.add_argument("--json", type=Path, default=None, help="write the metrics to this JSON file")
    track.set_defaults(func=_track)


def _track(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from rich.console import Console
    from rich.table import Table

    from ecas_mj.control.mpc import MPCConfig, load_mpc_config
    from ecas_mj.testbench.tracking import track

    if not 0 < args.speed <= 20 / 3.6 + 1e-9:
        raise ValueError(f"--speed must be in (0, {20 / 3.6:.2f}] m/s (20 km/h), got {args.speed}")
    config = None
    if args.controller == "mpc":
        config = load_mpc_config(args.mpc_config) if args.mpc_config else MPCConfig()
        if args.solver:
            config = replace(config, solver=args.solver)
    if args.video and args.plant != "mujoco":
        raise ValueError("--video needs the MuJoCo plant (--plant mujoco)")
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
