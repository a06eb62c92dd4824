"""The MuJoCo plant: the sidewalk world with the scooter, its rider's low-level control and the crowd's
mocap pedestrians; contact events and body-to-body distances. The one MuJoCo stepping path of the
closed loop (``ecas_mj.loop``), the tracking runs (``control.tracking.run_tracking``, no crowd) and the
replay drive (``sim.drive``).

One call per rate:

    every control step       ``apply(command)`` (held), ``ego_state()`` -> EgoState, ``nearest()``
    every physics step       ``step()``: the rider's balance / speed / foot control on the held command, mj_step
    every pedestrian step    ``pose_pedestrians(t)`` before the step, ``detect_contacts(t)`` after it
"""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np

from ecas_mj.sim import constants as C
from ecas_mj.sim.crowd import Crowd
from ecas_mj.sim.rider import LowLevelConfig, LowLevelController
from ecas_mj.sim.world import World, WorldConfig, box_area, build_world
from ecas_mj.types import Command, EgoState


# m, (xmin, ymin, xmax, ymax) of the open area the tracking runs ride in (every built-in path fits)
TRACKING_AREA = (-30.0, -30.0, 90.0, 30.0)


class BodyDistance:
    """Closest distance between the scooter-plus-rider's geoms and each pedestrian's (mj_geomDistance).

    The pairs are tried in a fixed order (each pedestrian within ``candidate_radius``, their geoms, the
    scooter's), each with the best distance so far as ``distmax``; a pair whose bounding spheres
    (``geom_rbound`` about ``geom_xpos``) are already farther apart than that best is skipped: it could
    only have returned the best again, so the answer is the one of trying every pair."""

    # m, slack on the bounding-sphere bound: a pair is skipped only when its spheres are this much farther
    # apart than the best so far (far beyond mj_geomDistance's rounding), so no skipped pair could have won
    SKIP_SLACK_M = 1e-6

    def __init__(self, world: World, candidate_radius: float = 3.0):
        m = world.model
        self.model, self.data = m, world.data
        self.scooter_geoms = world.scooter_collision_geom_ids
        self.ped_geoms = [world.pedestrian_geom_ids(i) for i in range(world.n_pedestrians)]
        self.ped_body = np.array([int(m.body(f"ped_{i}").id) for i in range(world.n_pedestrians)], dtype=int)
        self.candidate_radius = candidate_radius
        self._fromto = np.zeros(6)
        self._scooter_list = [int(g) for g in self.scooter_geoms]
        self._scooter_rbound = m.geom_rbound[self.scooter_geoms]  # (G,) m

    def nearest(self, centre: np.ndarray, visible: np.ndarray) -> tuple[float, float]:
        """(body-to-body distance, centre distance) [m] to the nearest visible pedestrian (inf if none)."""
        if not visible.any():
            return math.inf, math.inf
        ped_xy = self.data.xpos[self.ped_body, :2]
        centre_d = np.where(visible, np.hypot(*(ped_xy - centre).T), np.inf)
        nearest_centre = float(centre_d.min())
        best = math.inf
        candidates = np.nonzero(centre_d < self.candidate_radius)[0]
        if len(candidates):
            m, d, fromto, distance = self.model, self.data, self._fromto, mujoco.mj_geomDistance
            xpos = d.geom_xpos
            theirs = np.concatenate([self.ped_geoms[i] for i in candidates])  # (P,): pedestrian by pedestrian
            # (P, G): the bounding spheres' gap of every pair of their geoms and the scooter's, at once
            gap = (np.linalg.norm(xpos[theirs][:, None, :] - xpos[self.scooter_geoms][None], axis=2)
                   - m.geom_rbound[theirs][:, None] - self._scooter_rbound[None]).tolist()
            for g2, gaps in zip(theirs.tolist(), gap):
                for g1, lower in zip(self._scooter_list, gaps):
                    if lower - self.SKIP_SLACK_M >= best:
                        continue
                    dist = distance(m, d, g1, g2, best if best < 10 else 10.0, fromto)
                    if dist < best:
                        best = dist
        if best == math.inf:  # nobody within the candidate radius: a lower bound from the centres
            best = nearest_centre - 1.0
        return best, nearest_centre


class ScooterPlant:
    """The scooter with rider on the drivable ``area`` (a polygon, or a box (xmin, ymin, xmax, ymax)) among
    ``crowd`` (None: nobody), stepped at ``physics_dt``; the module docstring lists its calls."""

    def __init__(self, area, crowd: Crowd | None = None, physics_dt: float = 0.002, world: WorldConfig = WorldConfig(),
                 rider: LowLevelConfig = LowLevelConfig(), moving_speed: float = 0.3, top_view=None):
        area = box_area(*area) if len(area) == 4 and np.ndim(area) == 1 else area
        self.crowd = crowd
        n_slots = crowd.n_slots if crowd is not None else 0
        self.world = build_world(area, n_slots, dataclasses.replace(world, physics_dt=physics_dt), top_view=top_view)
        self.physics_dt = float(self.world.model.opt.timestep)  # s
        self.rider = LowLevelController(rider)
        self.distance = BodyDistance(self.world)
        self.moving_speed = moving_speed
        self.colours = False  # keep every pedestrian's colour where the crowd reassigns slots (for a video)
        self.visible = np.zeros(n_slots, bool)
        self.contacts: list[dict] = []  # per contact event with a pedestrian: {"t", "slot", "pedestrian", "speed_mps",
        # "moving", "point" (x, y) m where they touch, "scooter" {x, y, yaw, speed, yaw_rate} then}
        self.kerb_contacts: list[dict] = []  # per contact event with a kerb: {"t", "speed_mps"}
        self._touching: set = set()
        self._on_kerb = False
        self._command = Command(accel=0.0, steer=0.0)

    @property
    def model(self) -> mujoco.MjModel:
        return self.world.model

    @property
    def data(self) -> mujoco.MjData:
        return self.world.data

    def reset(self, x: float, y: float, yaw: float, speed: float) -> None:
        """The scooter at (x, y) [m] heading ``yaw`` [rad] at ``speed`` [m/s] (a foot down near rest)."""
        self.world.reset_scooter(float(x), float(y), float(yaw), speed=speed)
        self.rider.reset()
        self._command = Command(accel=0.0, steer=0.0)

    def ego_state(self) -> EgoState:
        return self.world.ego_state()

    def apply(self, command: Command) -> None:
        """Hold ``command`` for the physics steps until the next one."""
        self._command = command

    def step(self) -> None:
        """One physics step: the rider's low-level control turns the held command into actuation, then mj_step."""
        self.rider.apply(self.world, self._command)
        mujoco.mj_step(self.world.model, self.world.data)

    def react(self, t: float, ego: EgoState) -> None:
        """The pedestrians look where the scooter is (a crowd that does not react ignores it)."""
        if self.crowd is not None:
            self.crowd.react(t, ego.x, ego.y, ego.yaw)

    def pose_pedestrians(self, t: float, first: bool = False) -> None:
        """The mocap bodies where the crowd is at t; ``first``: their geoms posed now (the first distance
        sample comes before the first physics step)."""
        if self.crowd is None:
            return
        xy, yaw, self.visible = self.crowd.poses(t)
        self.world.set_pedestrians(xy, yaw, self.visible)
        if self.colours:
            colours = self.crowd.slot_colours()
            if colours is not None:
                self.world.set_pedestrian_colours(colours)
        if first:
            mujoco.mj_kinematics(self.world.model, self.world.data)

    def detect_contacts(self, t: float) -> None:
        """Record the contact events with pedestrians and kerbs that start now."""
        if not self._touching and not self._on_kerb and not self.world.pedestrian_or_kerb_contact():
            return  # nothing touched before, nothing touches now (most steps): no event starts or ends
        now = set(self.world.pedestrian_contacts().tolist())
        new = sorted(now - self._touching)
        if new:
            ego = self.world.ego_state()
            ids = self.crowd.slot_ids(t)
            for i in new:
                self.contacts.append({"t": t, "slot": int(i), "pedestrian": int(ids[i]), "speed_mps": float(ego.speed),
                                      "moving": bool(abs(ego.speed) > self.moving_speed),
                                      "point": self._contact_point(int(i)),
                                      "scooter": {"x": ego.x, "y": ego.y, "yaw": ego.yaw, "speed": ego.speed,
                                                  "yaw_rate": ego.yaw_rate}})
        self._touching = now
        hit = self.world.kerb_contact()
        if hit and not self._on_kerb:
            self.kerb_contacts.append({"t": t, "speed_mps": float(self.world.ego_state().speed)})
        self._on_kerb = hit

    def _contact_point(self, slot: int) -> list[float]:
        """(x, y) m of a MuJoCo contact between the scooter or rider and pedestrian ``slot`` (the deepest)."""
        d, world = self.world.data, self.world
        geoms = d.contact.geom[:d.ncon]
        ped, ours = world.geom_pedestrian, world.scooter_geom_mask
        pair = ((ped[geoms[:, 0]] == slot) & ours[geoms[:, 1]]) | ((ped[geoms[:, 1]] == slot) & ours[geoms[:, 0]])
        k = np.nonzero(pair)[0]
        k = k[np.argmin(d.contact.dist[k])]
        return [float(d.contact.pos[k, 0]), float(d.contact.pos[k, 1])]

    def nearest(self, ego: EgoState) -> tuple[float, float]:
        """(body-to-body, centre) distance [m] from the scooter to the nearest visible pedestrian."""
        return self.distance.nearest(centre_of(ego), self.visible)

    def fallen(self) -> bool:
        return self.world.fallen()

    @property
    def time(self) -> float:
        return float(self.world.data.time)


def centre_of(ego: EgoState) -> np.ndarray:
    """Midpoint of the wheelbase (the rider stands over it)."""
    half = 0.5 * C.WHEELBASE
    return np.array([ego.x + half * math.cos(ego.yaw), ego.y + half * math.sin(ego.yaw)])
