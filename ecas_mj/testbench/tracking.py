"""Tracking runs by name: a path, a tracker and a plant (the MuJoCo scooter with its rider, or the kinematic bicycle)."""

from __future__ import annotations

from pathlib import Path

from ecas_mj.control.registry import load_tracker
from ecas_mj.control.kinematic_sim import KinematicSim
from ecas_mj.control.paths import PATHS, builtin_path, read_path_csv
from ecas_mj.control.tracking import Plant, TrackingConfig, TrackingResult, run_tracking
from ecas_mj.control.vehicle_model import load_vehicle_params
from ecas_mj.sim.plant import TRACKING_AREA, ScooterPlant


PLANTS = ("mujoco", "kinematic")


def make_plant(kind: str, params=None, physics_dt: float = 0.002) -> Plant:
    """A plant by name: "mujoco" (the scooter with rider and its low-level layer) or "kinematic"."""
    if kind == "kinematic":
        return KinematicSim(params if params is not None else load_vehicle_params(), physics_dt=physics_dt)
    if kind == "mujoco":
        return ScooterPlant(TRACKING_AREA, physics_dt=physics_dt)
    raise ValueError(f"unknown plant {kind!r}; choose from {PLANTS}")


def track(path: str | Path, controller: str = "mpc", speed: float = 3.0, plant: str = "mujoco",
          controller_config=None, params=None, config: TrackingConfig = TrackingConfig(),
          on_control_step=None) -> TrackingResult:
    """One tracking run by names: ``path`` a built-in path name or a CSV file, ``controller`` a tracker name."""
    if str(path) in PATHS:
        reference, name = builtin_path(str(path), speed), str(path)
    else:
        reference, name = read_path_csv(path, speed), Path(path).name
    tracker = load_tracker(controller, params, controller_config, control_dt=config.control_dt)
    params = params if params is not None else load_vehicle_params()
    the_plant = make_plant(plant, params if plant == "kinematic" else None)
    return run_tracking(tracker, the_plant, reference, name, plant, config, on_control_step)
