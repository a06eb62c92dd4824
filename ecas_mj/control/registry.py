"""The trackers by name: available_trackers, load_tracker."""

from __future__ import annotations

from ecas_mj.control.base import Tracker
from ecas_mj.control.mpc import MPCConfig, MPCController
from ecas_mj.control.pure_pursuit import PurePursuit, PurePursuitConfig
from ecas_mj.control.stanley import Stanley, StanleyConfig
from ecas_mj.control.vehicle_model import load_schedule, load_vehicle_params


def available_trackers() -> list[str]:
    return ["mpc", "pure-pursuit", "stanley"]


def load_tracker(name: str, params=None, config=None, control_dt: float = 0.05, schedule=None) -> Tracker:
    """A tracker by name; ``config`` its own config.

    ``params`` the VehicleParams, ``schedule`` the MPC's OperatingSchedule; with ``params``
    None both are the identified ones (vehicle_params.json).
    """
    if params is None:
        params, schedule = load_vehicle_params(), load_schedule()
    if name == "mpc":
        return MPCController(params, config or MPCConfig(), control_dt=control_dt, schedule=schedule)
    if name == "pure-pursuit":
        return PurePursuit(params, config or PurePursuitConfig(), control_dt=control_dt)
    if name == "stanley":
        return Stanley(params, config or StanleyConfig(), control_dt=control_dt)
    raise ValueError(f"unknown controller {name!r}; choose from {available_trackers()}")
