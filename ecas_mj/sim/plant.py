"""The MuJoCo scooter with rider and its low-level layer, behind the tracking loop's Plant interface."""

from __future__ import annotations

from ecas_mj.sim.rider import LowLevelConfig, LowLevelController
from ecas_mj.sim.world import WorldConfig, box_area, build_world
from ecas_mj.types import Command, EgoState

# m, (xmin, ymin, xmax, ymax) of the open area the tracking runs ride in (every built-in path fits)
TRACKING_AREA = (-30.0, -30.0, 90.0, 30.0)


class MujocoPlant:
    """``World`` + ``LowLevelController``: each ``step()`` applies the held Command, then one mj_step."""

    def __init__(self, physics_dt: float = 0.002, area=TRACKING_AREA, low_level: LowLevelConfig = LowLevelConfig()):
        self.world = build_world(box_area(*area) if len(area) == 4 else area, 0, WorldConfig(physics_dt=physics_dt))
        self.physics_dt = float(self.world.model.opt.timestep)  # s
        self.low_level = LowLevelController(low_level)
        self._command = Command(accel=0.0, steer=0.0)

    def reset(self, x: float, y: float, yaw: float, speed: float) -> None:
        self.world.reset_scooter(x, y, yaw, speed)
        self.low_level.reset()
        self._command = Command(accel=0.0, steer=0.0)

    def apply(self, command: Command) -> None:
        self._command = command

    def step(self) -> None:
        self.low_level.apply(self.world, self._command)
        self.world.step()

    def ego_state(self) -> EgoState:
        return self.world.ego_state()

    def fallen(self) -> bool:
        return self.world.fallen()
