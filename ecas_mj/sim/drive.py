"""The replay drive: the scooter riding straight at a constant speed through a replayed ETH/UCY scene.

What ``ecas-mj replay`` runs. The drivable area is the window's pedestrian extent (plus a margin),
lengthened along x so the ride fits: the scooter starts upstream, crosses the scene at mid-time,
and rides on. A lane keeper (pure pursuit on the straight line ``y = lane_y``) gives the curvature
demand at the control rate; the low-level controller balances and holds the speed. Nothing avoids
the pedestrians: contacts are counted, not prevented.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ecas_mj.sim.constants import WHEELBASE
from ecas_mj.sim.crowd import ReplayCrowd
from ecas_mj.sim.plant import ScooterPlant
from ecas_mj.sim.render import Overlay, RenderConfig, VideoRecorder
from ecas_mj.sim.replay import load_replay
from ecas_mj.sim.rider import LowLevelConfig
from ecas_mj.sim.world import WorldConfig
from ecas_mj.types import Command


@dataclass(frozen=True)
class DriveConfig:
    """One replay drive."""

    scene: str = "zara1"  # scene file name or split alias
    t0: float = 0.0  # s of real time after the file's first frame
    duration: float = 20.0  # s
    speed: float = 3.0  # m/s, cruise speed (held by the speed loop)
    lane_y: float | None = None  # m, the straight line ridden; None: choose_lane (1 m clear, near the middle)
    data_dir: str | None = None  # ETH/UCY directory (None: $ECAS_MJ_DATA)
    video: str | None = None  # MP4 path, or None for no video
    control_dt: float = 0.05  # s, lane-keeper update period (20 Hz)
    pedestrian_dt: float = 0.01  # s, how often the mocap pedestrians are moved
    area_margin: float = 1.0  # m of sidewalk around the pedestrians' extent
    lookahead_time: float = 2.0  # s, pure-pursuit look-ahead (at least 2 m): slower than the roll loop
    world: WorldConfig = field(default_factory=WorldConfig)
    controller: LowLevelConfig = field(default_factory=LowLevelConfig)
    render: RenderConfig = field(default_factory=lambda: RenderConfig(camera="chase+top"))


@dataclass(frozen=True)
class DriveResult:
    """What happened in a drive."""

    scene: str
    lane_y: float  # m, the line ridden
    sim_time: float  # s simulated
    wall_time: float  # s of computer time (physics + rendering + video)
    frames: int  # video frames written
    n_slots: int  # mocap pedestrians in the world
    pedestrians_seen: int  # distinct pedestrians present during the drive
    contacts: int  # distinct pedestrians that touched the scooter or rider
    min_distance: float  # m, closest pedestrian centre to the deck centre
    mean_speed: float  # m/s
    max_abs_roll: float  # rad
    fallen: bool
    video: str | None


def pure_pursuit_curvature(x: float, y: float, yaw: float, target_x: float, target_y: float) -> float:
    """Curvature [1/m] of the arc from the pose (x, y, yaw) through a target point (pure pursuit)."""
    dx, dy = target_x - x, target_y - y
    ld2 = dx * dx + dy * dy
    if ld2 < 1e-9:
        return 0.0
    lateral = -math.sin(yaw) * dx + math.cos(yaw) * dy
    return 2.0 * lateral / ld2


def choose_lane(replay, x_start: float, speed: float, duration: float, y_lo: float, y_hi: float,
                min_clearance: float = 1.0, n_lanes: int = 41, sample_dt: float = 0.1) -> tuple[float, float]:
    """The straight line y in [y_lo, y_hi] to ride: nearest the middle among those whose constant-speed
    ride keeps ``min_clearance`` [m] between the deck centre and every pedestrian centre, else the clearest.

    Returns (y [m], that ride's clearance [m]). Computed from the replay alone, before the ride.
    """
    lanes = np.linspace(y_lo, y_hi, n_lanes)
    clearance = np.full(n_lanes, np.inf)
    for t in np.arange(0.0, duration, sample_dt):
        xy, _, visible = replay.poses(float(t))
        if not visible.any():
            continue
        px = x_start + speed * t + 0.43
        dx2 = (xy[visible, 0] - px) ** 2  # (V,)
        d = np.sqrt(dx2[None, :] + (xy[visible, 1][None, :] - lanes[:, None]) ** 2).min(axis=1)
        clearance = np.minimum(clearance, d)
    off_middle = np.abs(lanes - (y_lo + y_hi) / 2)
    ok = clearance >= min_clearance
    best = int(np.argmin(np.where(ok, off_middle, np.inf))) if ok.any() else int(np.argmax(clearance))
    return float(lanes[best]), float(clearance[best])


def run_drive(cfg: DriveConfig, progress=None) -> DriveResult:
    """Ride the scooter through the replayed scene; optionally write the video."""
    replay = load_replay(cfg.scene, cfg.t0, cfg.duration, cfg.data_dir)
    lo, hi = replay.extent()
    cx = float((lo[0] + hi[0]) / 2)
    ride = cfg.speed * cfg.duration
    x_start = cx - ride / 2
    if cfg.lane_y is None:
        lane_y, _ = choose_lane(replay, x_start, cfg.speed, cfg.duration, float(lo[1]) + 0.5, float(hi[1]) - 0.5)
    else:
        lane_y = float(cfg.lane_y)
    stop_room = 4.0  # m past the end of the ride
    area = (min(lo[0] - cfg.area_margin, x_start - 2.0), min(lo[1] - cfg.area_margin, lane_y - 2.0),
            max(hi[0] + cfg.area_margin, x_start + ride + stop_room), max(hi[1] + cfg.area_margin, lane_y + 2.0))
    m = cfg.area_margin
    crowd = ReplayCrowd(replay)
    plant = ScooterPlant(area, crowd, cfg.world.physics_dt, cfg.world, cfg.controller,
                         top_view=(lo[0] - m, lo[1] - m, hi[0] + m, hi[1] + m))
    plant.reset(x_start, lane_y, 0.0, cfg.speed)
    dt = plant.physics_dt
    n_steps = int(round(cfg.duration / dt))
    ctrl_every = max(1, int(round(cfg.control_dt / dt)))
    ped_every = max(1, int(round(cfg.pedestrian_dt / dt)))
    frame_dt = 1.0 / cfg.render.fps
    video = VideoRecorder(plant.model, cfg.render, cfg.video) if cfg.video else None
    seen: set[int] = set()
    touched: set[int] = set()
    min_dist = math.inf
    speeds, max_roll, fallen = [], 0.0, False
    next_frame = 0.0
    start = time.perf_counter()
    try:
        for i in range(n_steps):
            t = i * dt
            if i % ped_every == 0:
                plant.pose_pedestrians(t)
            if i % ctrl_every == 0:
                ego = plant.ego_state()
                look = max(2.0, cfg.lookahead_time * max(ego.speed, 0.0))
                kappa = pure_pursuit_curvature(ego.x, ego.y, ego.yaw, ego.x + look, lane_y)
                plant.apply(Command(accel=0.0, steer=math.atan(WHEELBASE * kappa), speed=cfg.speed))
                speeds.append(ego.speed)
                max_roll = max(max_roll, abs(ego.roll))
                ids = replay.ped_ids(t)
                seen.update(int(p) for p in ids[ids >= 0])
                visible = plant.visible
                if visible.any():
                    xy = replay.poses(t)[0]
                    mid = np.array([ego.x + 0.43 * math.cos(ego.yaw), ego.y + 0.43 * math.sin(ego.yaw)])
                    min_dist = min(min_dist, float(np.min(np.linalg.norm(xy[visible] - mid, axis=1))))
                fallen = fallen or plant.fallen()
                if progress is not None:
                    progress(t, cfg.duration)
            plant.step()
            if plant.data.ncon > 2 and i % ped_every == 0:  # more than the two tyres on the floor
                hits = plant.world.pedestrian_contacts()
                if hits.size:
                    ids = replay.ped_ids(t)
                    touched.update(int(ids[s]) for s in hits if ids[s] >= 0)
            if video is not None and t + dt >= next_frame:
                video.frame(plant.data, overlay=Overlay(), ego=plant.ego_state())
                next_frame += frame_dt
    finally:
        if video is not None:
            video.close()
    return DriveResult(
        scene=cfg.scene, lane_y=lane_y, sim_time=n_steps * dt, wall_time=time.perf_counter() - start,
        frames=video.frames if video is not None else 0, n_slots=replay.n_slots,
        pedestrians_seen=len(seen), contacts=len(touched), min_distance=min_dist,
        mean_speed=float(np.mean(speeds)) if speeds else 0.0, max_abs_roll=max_roll, fallen=fallen,
        video=str(Path(cfg.video)) if cfg.video else None,
    )

