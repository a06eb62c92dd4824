"""`ecas-mj replay ...`: ride the scooter straight through a replayed ETH/UCY scene (video optional)."""

from __future__ import annotations

import argparse
import os


def register(subparsers: argparse._SubParsersAction) -> None:
    rp = subparsers.add_parser("replay", help="scooter riding straight through a replayed ETH/UCY scene")
    rp.add_argument("--scene", default="zara1",
                    help="scene file (biwi_eth, crowds_zara01, students003, ...) or split alias (eth, hotel, zara1, zara2, univ)")
    rp.add_argument("--t0", type=float, default=0.0, help="start, seconds of real time after the file's first frame")
    rp.add_argument("--duration", type=float, default=20.0, help="seconds to simulate")
    rp.add_argument("--video", default=None, help="write an MP4 here")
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
    os.environ.setdefault("MUJOCO_GL", "egl")
    from rich.console import Console
    from rich.table import Table

    from ecas_mj.sim.drive import DriveConfig, run_drive
    from ecas_mj.sim.render import RenderConfig

    if args.duration <= 0:
        raise ValueError(f"--duration must be positive, got {args.duration}")
    cfg = DriveConfig(scene=args.scene, t0=args.t0, duration=args.duration, speed=args.speed, lane_y=args.lane_y,
                      data_dir=args.data_dir, video=args.video,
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
