"""A tracking run on the MuJoCo scooter rendered to MP4: the path, the MPC's predicted horizon, the scooter."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ecas_mj.control.registry import load_tracker
from ecas_mj.control.paths import PATHS, builtin_path, read_path_csv
from ecas_mj.control.tracking import TrackingConfig, TrackingResult, run_tracking
from ecas_mj.sim.plant import TRACKING_AREA, ScooterPlant
from ecas_mj.sim.render import Overlay, RenderConfig, VideoRecorder


def track_with_video(path, controller: str, speed: float, controller_config, video: str | Path,
                     camera: str = "follow", fps: float = 20.0, width: int = 640, height: int = 480) -> TrackingResult:
    """Like ``ecas_mj.testbench.tracking.track`` on the MuJoCo plant, writing one frame per control step (20 fps at 20 Hz).

    Drawn on the scene: the reference path (blue) and, for the MPC, its predicted positions over
    the horizon (orange dots) at that step.
    """
    if str(path) in PATHS:
        reference, name = builtin_path(str(path), speed), str(path)
    else:
        reference, name = read_path_csv(path, speed), Path(path).name
    config = TrackingConfig()
    tracker = load_tracker(controller, None, controller_config, control_dt=config.control_dt)
    plant = ScooterPlant(TRACKING_AREA)
    every = max(int(round(1.0 / (fps * config.control_dt))), 1)
    render = RenderConfig(width=width, height=height, fps=fps, camera=camera, follow_elevation=-40.0, follow_distance=5.5)
    path_xy = np.asarray(reference.xy)[::4]
    with VideoRecorder(plant.model, render, video) as out:
        count = [0]

        def on_step(t, ego, command, trk):
            if count[0] % every == 0:
                overlay = Overlay().add_path(path_xy)
                plan = getattr(trk, "plan", None)  # the MPC's predicted horizon (the other trackers have none)
                if plan is not None:
                    overlay.add_points(plan.z[:, :2], rgba=(1.0, 0.45, 0.0, 0.95), radius=0.07)
                out.frame(plant.data, overlay=overlay, ego=plant.ego_state())
            count[0] += 1

        return run_tracking(tracker, plant, reference, name, "mujoco", config, on_control_step=on_step)
