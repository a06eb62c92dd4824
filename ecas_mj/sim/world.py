"""The MuJoCo world: ground, kerbs around the drivable area, the scooter with rider, mocap pedestrians.

Composed with ``dm_control.mjcf`` from ``assets/scooter/scooter.xml`` and compiled once into a raw
``mujoco.MjModel`` / ``mujoco.MjData`` pair; stepping is raw ``mujoco.mj_step`` for speed.

Pedestrians are mocap bodies (a capsule body of ``radius`` and a head): their contacts with the
scooter and rider are real MuJoCo contacts (a mocap body has infinite mass, so a pedestrian that
walks into the scooter pushes it). A pedestrian that is not present is parked ``hidden_depth``
below the floor, where nothing can touch it and no camera sees it (its geoms never collide with the
ground: contact bits, see constants.py). Pedestrian geoms touch only the scooter's and the rider's
(contype ``BIT_PEDESTRIAN``, conaffinity 0: never the ground, the kerbs or each other) and carry no
mass (density 0): a mocap body moves as told whatever its mass, and a massive one would cost MuJoCo's
air-drag model (``option.density``) and its velocity derivatives every step for nothing.

Ids for contact bookkeeping: ``World.scooter_geom_ids``, ``World.scooter_collision_geom_ids``,
``World.geom_pedestrian`` (geom id -> pedestrian slot, -1 otherwise), ``World.pedestrian_of_geom``,
``World.pedestrian_geom_ids``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import mujoco
import numpy as np
from dm_control import mjcf

from ecas_mj.sim import constants as C
from ecas_mj.types import PEDESTRIAN_RADIUS, EgoState


LARGE_CROWD = 300  # mocap pedestrians above which the model's arena is sized for the crowd (MuJoCo's default: 15 MiB)


@dataclass(frozen=True)
class PedestrianConfig:
    """Shape of one mocap pedestrian (a standing adult)."""

    radius: float = PEDESTRIAN_RADIUS  # m, body capsule radius (shoulder half-width, 0.25-0.3 m)
    height: float = 1.72  # m, top of the head above the ground
    head_radius: float = 0.11  # m
    hidden_depth: float = 20.0  # m below the floor where an absent pedestrian is parked


@dataclass(frozen=True)
class WorldConfig:
    """Everything the world is built from except the drivable area and the pedestrian count."""

    physics_dt: float = 0.002  # s, MuJoCo timestep
    integrator: str = "implicitfast"  # MuJoCo integrator (implicit in the actuator and joint damping)
    air_density: float = 1.225  # kg/m^3, for MuJoCo's inertia-box drag on the rider and scooter
    kerb_height: float = 0.12  # m, a sidewalk kerb
    kerb_width: float = 0.25  # m, thickness of the kerb outside each edge of the area
    ground_margin: float = 10.0  # m of floor beyond the drivable area's bounding box
    pedestrian: PedestrianConfig = field(default_factory=PedestrianConfig)
    offscreen_size: tuple[int, int] = (1280, 720)  # px, largest frame a Renderer may ask for
    foot_down_below: float = 1.0  # m/s, reset_scooter puts the (right) foot on the ground below this speed
    foot_lean: float = 0.0  # rad, rider lean on the deck with the foot down at reset (negative = right)
    foot_roll: float = -0.04  # rad, deck lean onto the right foot at reset (LowLevelConfig.stand_lean, negative = right)
    foot_preload: float = 0.0  # m, extension of the support leg past first ground contact


def box_area(xmin: float, ymin: float, xmax: float, ymax: float) -> np.ndarray:
    """An axis-aligned box as a counter-clockwise polygon (4, 2) [m]."""
    if not (xmax > xmin and ymax > ymin):
        raise ValueError(f"box area needs xmax > xmin and ymax > ymin, got ({xmin}, {ymin}, {xmax}, {ymax})")
    return np.array([[xmin, ymin], [xmax, ymin], [xmax, ymax], [xmin, ymax]], dtype=float)


def as_polygon(area) -> np.ndarray:
    """A drivable area as a counter-clockwise convex polygon (K, 2) [m].

    ``area`` is a (K, 2) array of vertices (either orientation) or a 4-tuple (xmin, ymin, xmax, ymax).
    """
    arr = np.asarray(area, dtype=float)
    if arr.shape == (4,):
        return box_area(*arr)
    if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] < 3:
        raise ValueError(f"drivable area must be (K>=3, 2) vertices or (xmin, ymin, xmax, ymax), got shape {arr.shape}")
    edges = np.roll(arr, -1, axis=0) - arr
    cross = edges[:, 0] * np.roll(edges, -1, axis=0)[:, 1] - edges[:, 1] * np.roll(edges, -1, axis=0)[:, 0]
    if np.all(cross < 0):
        arr, cross = arr[::-1].copy(), -cross[::-1]
    if not np.all(cross > 0):
        raise ValueError("drivable area polygon is not strictly convex (or has repeated vertices)")
    return arr


def _yaw_quat(yaw: float) -> list[float]:
    return [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]


PEDESTRIAN_PALETTE = np.array([(0.80, 0.33, 0.10), (0.20, 0.55, 0.30), (0.55, 0.25, 0.60), (0.85, 0.70, 0.15),
                               (0.25, 0.45, 0.75), (0.65, 0.15, 0.20), (0.35, 0.35, 0.35), (0.10, 0.60, 0.65)])


def _pedestrian_rgba(i: int) -> list[float]:
    r, g, b = PEDESTRIAN_PALETTE[i % len(PEDESTRIAN_PALETTE)]
    return [float(r), float(g), float(b), 1.0]


def build_mjcf(area, n_pedestrians: int, config: WorldConfig = WorldConfig(), top_view=None) -> mjcf.RootElement:
    """The world's MJCF (not compiled): arena, kerbs, attached scooter, mocap pedestrians, cameras.

    ``top_view`` (xmin, ymin, xmax, ymax) [m] is what the "top" camera frames (default: the area).
    """
    poly = as_polygon(area)
    cfg = config
    arena = mjcf.RootElement(model="ecas_world")
    arena.compiler.angle = "radian"
    arena.compiler.autolimits = True
    arena.option.timestep = cfg.physics_dt
    arena.option.integrator = cfg.integrator
    arena.option.density = cfg.air_density
    arena.visual.headlight.diffuse = [0.6, 0.6, 0.6]
    arena.visual.headlight.ambient = [0.35, 0.35, 0.35]
    arena.visual.headlight.specular = [0.0, 0.0, 0.0]
    getattr(arena.visual, "global").offwidth = int(cfg.offscreen_size[0])
    getattr(arena.visual, "global").offheight = int(cfg.offscreen_size[1])
    arena.visual.quality.offsamples = 0  # no multisampling: about 10x faster on a CPU renderer
    # the primitives' tessellation (MuJoCo's default 28 x 16): 16 x 8 looks the same at video sizes and renders
    # a crowd with its predicted dots about 1.5x faster on a CPU (benchmarks/video.py)
    arena.visual.quality.numslices = 16
    arena.visual.quality.numstacks = 8
    if n_pedestrians > LARGE_CROWD:  # the collision broad phase needs room that grows with the geom count squared
        arena.size.memory = f"{16 + (16 * n_pedestrians ** 2) // 2 ** 20}M"
    arena.visual.map.znear = 0.01
    arena.visual.map.zfar = 200.0

    arena.asset.add("texture", name="skybox", type="skybox", builtin="gradient",
                    rgb1=[0.6, 0.75, 0.9], rgb2=[0.95, 0.95, 1.0], width=256, height=1536)
    arena.asset.add("texture", name="paving", type="2d", builtin="checker", mark="edge",
                    rgb1=[0.62, 0.62, 0.60], rgb2=[0.57, 0.57, 0.55], markrgb=[0.45, 0.45, 0.44],
                    width=256, height=256)
    arena.asset.add("material", name="paving", texture="paving", texuniform=True, texrepeat=[1, 1])
    arena.asset.add("material", name="kerb", rgba=[0.78, 0.76, 0.72, 1.0])
    arena.asset.add("material", name="outside", rgba=[0.36, 0.38, 0.36, 1.0])

    lo, hi = poly.min(axis=0), poly.max(axis=0)
    centre = (lo + hi) / 2
    half = (hi - lo) / 2 + cfg.ground_margin
    world_bits = dict(contype=C.BIT_GROUND, conaffinity=C.BIT_GROUND)
    arena.worldbody.add("light", name="sun", pos=[centre[0], centre[1], 20.0], dir=[0.2, 0.3, -1.0], directional=True)
    # a plane's third size is its grid for rendering only: 2 m quads look the same as 0.05 m ones (a few scattered
    # pixels of a frame differ) and take a CPU renderer 8-10 ms less a view (benchmarks/render_floor.py)
    arena.worldbody.add("geom", name="floor", type="plane", pos=[centre[0], centre[1], 0.0],
                        size=[half[0], half[1], 2.0], material="paving", friction=[0.8, 0.005, 0.0001], **world_bits)
    # kerbs: one box outside each edge, long enough to close the corners
    for i, (p, q) in enumerate(zip(poly, np.roll(poly, -1, axis=0))):
        edge = q - p
        length = float(np.linalg.norm(edge))
        tangent = edge / length
        outward = np.array([tangent[1], -tangent[0]])  # counter-clockwise polygon: right of the edge
        mid = (p + q) / 2 + outward * cfg.kerb_width / 2
        arena.worldbody.add("geom", name=f"kerb_{i}", type="box", material="kerb",
                            pos=[mid[0], mid[1], cfg.kerb_height / 2],
                            size=[length / 2 + cfg.kerb_width, cfg.kerb_width / 2, cfg.kerb_height / 2],
                            quat=_yaw_quat(math.atan2(tangent[1], tangent[0])), **world_bits)

    # --- scooter + rider ---------------------------------------------------------------------------
    scooter = mjcf.from_path(str(C.SCOOTER_XML))
    deck = scooter.find("body", C.DECK)
    deck.freejoint.remove()  # the attachment frame carries the free joint instead
    for key in list(scooter.keyframe.key):
        key.remove()
    # MuJoCo wants mass on the body that owns the free joint: move the deck's inertial to the frame
    inertial = deck.inertial
    deck_pos = np.asarray(deck.pos, dtype=float)
    frame_inertial = dict(pos=(deck_pos + np.asarray(inertial.pos, float)).tolist(), mass=inertial.mass,
                          fullinertia=list(inertial.fullinertia))
    inertial.remove()
    # chase camera behind the rider (an attachment frame takes no camera: renamed "chase" at compile)
    deck.add("camera", name="chase", mode="track", pos=[-5.0, 0.0, 3.0], xyaxes=[0, -1, 0, 0.6, 0, 1], fovy=55)
    frame = arena.worldbody.attach(scooter)
    frame.add("freejoint", name="root")  # dm_control names it "scooter/root/": renamed at compile
    frame.add("inertial", **frame_inertial)

    # --- pedestrians: mocap bodies, parked under the floor until set_pedestrians ----------------
    ped = cfg.pedestrian
    shoulder = ped.height - 2 * ped.head_radius - 0.06  # m, top of the body capsule
    for i in range(n_pedestrians):
        body = arena.worldbody.add("body", name=f"ped_{i}", mocap=True, pos=[0.0, 0.0, -ped.hidden_depth])
        # touch only the scooter and rider (their conaffinity has BIT_PEDESTRIAN); no mass (mocap)
        bits = dict(contype=C.BIT_PEDESTRIAN, conaffinity=0, group=1, density=0.0)
        body.add("geom", name=f"ped_{i}_body", type="capsule", size=[ped.radius],
                 fromto=[0, 0, ped.radius, 0, 0, shoulder - ped.radius], rgba=_pedestrian_rgba(i), **bits)
        body.add("geom", name=f"ped_{i}_head", type="sphere", size=[ped.head_radius],
                 pos=[0.04, 0, ped.height - ped.head_radius], rgba=[0.85, 0.66, 0.53, 1.0], **bits)
        # a nose marks the facing direction in a top view (visual only)
        body.add("geom", name=f"ped_{i}_nose", type="box", size=[0.1, 0.05, 0.04],
                 pos=[ped.radius * 0.75, 0, shoulder - 0.2], rgba=[0.1, 0.1, 0.1, 1.0],
                 contype=0, conaffinity=0, group=1, density=0.0)

    # --- top-down camera over the area or the given view (fovy 45 deg, 4:3 frames) ------------
    v_lo, v_hi = (lo, hi) if top_view is None else (np.asarray(top_view[:2], float), np.asarray(top_view[2:], float))
    v_c = (v_lo + v_hi) / 2
    extent = max((v_hi - v_lo)[0] / (4 / 3), (v_hi - v_lo)[1]) + 2.0
    height = extent / 2 / math.tan(math.radians(22.5))
    arena.worldbody.add("camera", name="top", pos=[v_c[0], v_c[1], height], xyaxes=[1, 0, 0, 0, 1, 0], fovy=45)
    return arena


def compile_mjcf(root: mjcf.RootElement) -> mujoco.MjModel:
    """Compile an mjcf tree to a raw MjModel (with its assets); the scooter's chase camera is named "chase"."""
    spec = mujoco.MjSpec.from_string(root.to_xml_string(), root.get_assets())
    camera = spec.camera(C.SCOOTER_PREFIX + "chase")
    if camera is not None:
        camera.name = "chase"
    root_joint = spec.joint(C.SCOOTER_PREFIX + "root/")
    if root_joint is not None:
        root_joint.name = C.SCOOTER_PREFIX + "root"
    return spec.compile()


class World:
    """The compiled world with named accessors; step with ``step()`` or raw ``mujoco.mj_step``."""

    def __init__(self, model: mujoco.MjModel, area: np.ndarray, n_pedestrians: int, config: WorldConfig):
        self.model = model
        self.data = mujoco.MjData(model)
        self.area = area  # (K, 2) counter-clockwise drivable polygon [m]
        self.n_pedestrians = n_pedestrians
        self.config = config
        P = C.SCOOTER_PREFIX
        m = model
        root = m.joint(P + "root")
        self.qadr_root = int(root.qposadr[0])  # free joint qpos: x y z qw qx qy qz
        self.vadr_root = int(root.dofadr[0])  # free joint qvel: vx vy vz (world) wx wy wz (body)
        self.body_frame = int(m.body(P).id)
        self.body_deck = int(m.body(P + C.DECK).id)
        self.body_rider = int(m.body(P + C.RIDER).id)
        self.body_leg = int(m.body(P + C.SUPPORT_LEG).id)  # right (rear) shank and foot
        self.body_leg_left = int(m.body(P + C.SUPPORT_LEG_LEFT).id)  # left (front) shank and foot

        def jq(name):
            return int(m.joint(P + name).qposadr[0])

        def jv(name):
            return int(m.joint(P + name).dofadr[0])

        self.q_steer, self.v_steer = jq(C.STEER_JOINT), jv(C.STEER_JOINT)
        self.q_lean, self.v_lean = jq(C.LEAN_JOINT), jv(C.LEAN_JOINT)
        self.q_foot, self.v_foot = jq(C.FOOT_JOINT), jv(C.FOOT_JOINT)  # right foot
        self.q_foot_left, self.v_foot_left = jq(C.FOOT_LEFT_JOINT), jv(C.FOOT_LEFT_JOINT)
        self.q_front, self.v_front = jq(C.FRONT_WHEEL), jv(C.FRONT_WHEEL)
        self.q_rear, self.v_rear = jq(C.REAR_WHEEL), jv(C.REAR_WHEEL)
        self.act_motor = int(m.actuator(P + C.ACT_MOTOR).id)
        self.act_front_brake = int(m.actuator(P + C.ACT_FRONT_BRAKE).id)
        self.act_rear_brake = int(m.actuator(P + C.ACT_REAR_BRAKE).id)
        self.act_steer = int(m.actuator(P + C.ACT_STEER).id)
        self.act_lean = int(m.actuator(P + C.ACT_LEAN).id)
        self.act_foot = int(m.actuator(P + C.ACT_FOOT).id)  # right foot
        self.act_foot_left = int(m.actuator(P + C.ACT_FOOT_LEFT).id)
        self.geom_support_foot = int(m.geom(P + C.SUPPORT_FOOT_GEOM).id)  # right foot
        self.geom_support_foot_left = int(m.geom(P + C.SUPPORT_FOOT_LEFT_GEOM).id)
        self.geom_floor = int(m.geom("floor").id)
        # geoms whose touching the floor means the rider fell: the rider's body, the support foot excepted
        self._rider_fall_geom = (m.geom_bodyid == self.body_rider) & (np.arange(m.ngeom) != self.geom_support_foot)
        self._rider_fall_geom.flags.writeable = False
        # geoms of the scooter and the rider (bodies in the scooter's subtree)
        scooter_bodies = {b for b in range(m.nbody) if self._in_subtree(b, self.body_frame)}
        self._scooter_geom = np.array([m.geom_bodyid[g] in scooter_bodies for g in range(m.ngeom)])  # (ngeom,) bool
        self._scooter_geom.flags.writeable = False
        self._scooter_geom_ids = np.nonzero(self._scooter_geom)[0]
        self._scooter_geom_ids.flags.writeable = False
        collides = (m.geom_contype != 0) | (m.geom_conaffinity != 0)
        self._scooter_collision_geom_ids = np.nonzero(self._scooter_geom & collides)[0]
        self._scooter_collision_geom_ids.flags.writeable = False
        # the kerbs of the drivable area (kerb_0, kerb_1, ...: one per edge)
        self._kerb_geom = np.array([(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or "").startswith("kerb_")
                                    for g in range(m.ngeom)])
        self._kerb_geom.flags.writeable = False
        # pedestrians: mocap ids and geom ids
        self.ped_mocap = np.array([int(m.body_mocapid[m.body(f"ped_{i}").id]) for i in range(n_pedestrians)], dtype=int)
        self._ped_of_geom = np.full(m.ngeom, -1)  # (ngeom,) pedestrian slot of each geom, -1 otherwise
        for i in range(n_pedestrians):
            for g in np.nonzero(m.geom_bodyid == m.body(f"ped_{i}").id)[0]:
                self._ped_of_geom[g] = i
        self._ped_of_geom.flags.writeable = False
        self._ped_or_kerb_geom = (self._ped_of_geom >= 0) | self._kerb_geom  # (ngeom,) bool
        self._ped_or_kerb_geom.flags.writeable = False
        self._ped_geom_ids = [np.nonzero(self._ped_of_geom == i)[0] for i in range(n_pedestrians)]
        self._ped_body_geoms = np.array([self.model.geom(f"ped_{i}_body").id for i in range(n_pedestrians)], dtype=int)
        for ids in self._ped_geom_ids:
            ids.flags.writeable = False
        # mocap rows of the pedestrians: one slice when contiguous (as build_mjcf makes them), so that
        # set_pedestrians writes views of MjData's arrays (cached: MjData never reallocates them)
        self._mocap_pos = self.data.mocap_pos
        self._mocap_quat = self.data.mocap_quat
        lo = int(self.ped_mocap[0]) if n_pedestrians else 0
        if n_pedestrians and np.array_equal(self.ped_mocap, np.arange(lo, lo + n_pedestrians)):
            self._ped_rows = slice(lo, lo + n_pedestrians)
        else:
            self._ped_rows = self.ped_mocap
        self._ped_visible = np.zeros(n_pedestrians, dtype=bool)
        self.reset_scooter(0.0, 0.0, 0.0)

    # --- ids for contact bookkeeping (read-only arrays) ---------------------------------------------
    @property
    def scooter_geom_ids(self) -> np.ndarray:
        """Ids of every geom of the scooter and the rider (visual ones included), sorted, read-only."""
        return self._scooter_geom_ids

    @property
    def scooter_collision_geom_ids(self) -> np.ndarray:
        """Ids of the scooter's and rider's geoms that take part in contacts (contype or conaffinity set)."""
        return self._scooter_collision_geom_ids

    @property
    def scooter_geom_mask(self) -> np.ndarray:
        """(ngeom,) bool, True for a geom of the scooter or the rider; read-only."""
        return self._scooter_geom

    @property
    def geom_pedestrian(self) -> np.ndarray:
        """(ngeom,) int: the pedestrian slot a geom belongs to, -1 for any other geom; read-only."""
        return self._ped_of_geom

    def pedestrian_of_geom(self, geom_id: int) -> int | None:
        """The pedestrian slot that geom ``geom_id`` belongs to, or None (not a pedestrian's geom)."""
        if not 0 <= geom_id < self.model.ngeom:
            raise IndexError(f"pedestrian_of_geom: geom id {geom_id} outside 0..{self.model.ngeom - 1}")
        i = int(self._ped_of_geom[geom_id])
        return i if i >= 0 else None

    def pedestrian_geom_ids(self, i: int) -> np.ndarray:
        """Ids of pedestrian slot ``i``'s geoms (body, head, nose), sorted, read-only."""
        if not 0 <= i < self.n_pedestrians:
            raise IndexError(f"pedestrian_geom_ids: slot {i} outside 0..{self.n_pedestrians - 1}")
        return self._ped_geom_ids[i]

    def _in_subtree(self, body: int, root: int) -> bool:
        while body != 0:
            if body == root:
                return True
            body = int(self.model.body_parentid[body])
        return False

    # --- time --------------------------------------------------------------------------------------
    @property
    def time(self) -> float:
        return float(self.data.time)

    def step(self) -> None:
        """One physics step (``config.physics_dt``)."""
        mujoco.mj_step(self.model, self.data)

    # --- scooter -----------------------------------------------------------------------------------
    def foot_ground_extension(self, lean: float, roll: float = 0.0, side: int = -1) -> float:
        """Support-leg extension [m] that puts a foot on the ground.

        ``lean`` [rad] is the rider's lean on the deck, ``roll`` [rad] the deck's (both positive =
        left); ``side`` -1 is the right (rear) foot, +1 the left (front) foot. The deck rolls about
        the tyres' contact line, where the rider frame's origin is ``RIDER_HINGE_HEIGHT`` up.
        """
        # roll and rider_lean both turn about -x (positive = left): a rider-frame vector v has the
        # world height v_y sin(-(roll + lean)) + v_z cos(roll + lean)
        tilt = roll + lean
        s, c = math.sin(-tilt), math.cos(tilt)
        p0, a = (C.FOOT_LEFT_CENTRE_0, C.FOOT_LEFT_AXIS) if side > 0 else (C.FOOT_CENTRE_0, C.FOOT_AXIS)
        z0 = p0[1] * s + p0[2] * c
        za = a[1] * s + a[2] * c
        return (C.FOOT_RADIUS - C.RIDER_HINGE_HEIGHT * math.cos(roll) - z0) / za

    def foot_load(self, side: int = -1) -> float:
        """Normal force [N] of the floor on a support foot now (``side`` -1 right, +1 left; 0 if in the air)."""
        m, d = self.model, self.data
        foot = self.geom_support_foot_left if side > 0 else self.geom_support_foot
        total = 0.0
        force = np.zeros(6)
        for i in range(d.ncon):
            c = d.contact[i]
            if {int(c.geom1), int(c.geom2)} == {foot, self.geom_floor}:
                mujoco.mj_contactForce(m, d, i, force)
                total += float(force[0])
        return total

    def place_root(self, x: float, y: float, yaw: float, roll: float) -> None:
        """The scooter's free joint (qpos only) with the rear axle over (x, y) [m], heading ``yaw`` and the deck
        rolled ``roll`` [rad] (positive = left) about the tyres' contact line."""
        d, q = self.data, self.qadr_root
        # heading, then the roll about the tyres' contact line (positive = left = about -x)
        cz, sz = math.cos(yaw / 2), math.sin(yaw / 2)
        cx, sx = math.cos(-roll / 2), math.sin(-roll / 2)
        qw, qx, qy, qz = cz * cx, cz * sx, sz * sx, sz * cx
        d.qpos[q + 3 : q + 7] = [qw, qx, qy, qz]
        # the frame sits on the ground under the rear axle: place it so that the axle is over (x, y)
        r02, r12 = 2 * (qx * qz + qw * qy), 2 * (qy * qz - qw * qx)
        d.qpos[q : q + 3] = [x - C.WHEEL_RADIUS * r02, y - C.WHEEL_RADIUS * r12, 0.0]

    def reset_scooter(self, x: float, y: float, yaw: float, speed: float = 0.0, foot_down: bool | None = None) -> None:
        """Put the scooter at rear-axle point (x, y) [m], heading yaw [rad], forward speed [m/s].

        Resets the scooter's joints, velocities and controls and the time to 0; pedestrians keep their poses.
        ``foot_down`` None: the right support foot is on the ground when ``speed < config.foot_down_below``.
        With the foot down the scooter stands leaning ``config.foot_roll`` onto it; otherwise upright.
        """
        m, d = self.model, self.data
        mocap_pos, mocap_quat = d.mocap_pos.copy(), d.mocap_quat.copy()
        mujoco.mj_resetData(m, d)
        d.mocap_pos[:], d.mocap_quat[:] = mocap_pos, mocap_quat
        if foot_down is None:
            foot_down = speed < self.config.foot_down_below
        roll = self.config.foot_roll if foot_down else 0.0
        self.place_root(x, y, yaw, roll)
        v = self.vadr_root
        d.qvel[v : v + 3] = [speed * math.cos(yaw), speed * math.sin(yaw), 0.0]
        d.qvel[self.v_front] = d.qvel[self.v_rear] = speed / C.WHEEL_RADIUS
        if foot_down:
            lean = self.config.foot_lean
            d.qpos[self.q_lean] = lean
            d.qpos[self.q_foot] = self.foot_ground_extension(lean, roll, -1)
            d.ctrl[self.act_lean] = lean
            d.ctrl[self.act_foot] = d.qpos[self.q_foot] + self.config.foot_preload
        mujoco.mj_forward(m, d)

    def ego_state(self) -> EgoState:
        """The scooter at its rear axle, read from qpos/qvel (not the lagging xpos)."""
        d = self.data
        q, v = self.qadr_root, self.vadr_root
        px, py = d.qpos[q], d.qpos[q + 1]
        w, qx, qy, qz = d.qpos[q + 3], d.qpos[q + 4], d.qpos[q + 5], d.qpos[q + 6]
        r00 = 1 - 2 * (qy * qy + qz * qz)
        r10 = 2 * (qx * qy + w * qz)
        r21 = 2 * (qy * qz + w * qx)
        r22 = 1 - 2 * (qx * qx + qy * qy)
        r02 = 2 * (qx * qz + w * qy)
        r12 = 2 * (qy * qz - w * qx)
        yaw = math.atan2(r10, r00)
        roll = -math.atan2(r21, r22)  # positive = leaning left
        h = C.WHEEL_RADIUS
        ax, ay = px + h * r02, py + h * r12  # rear axle centre, projected on the ground
        cy, sy = math.cos(yaw), math.sin(yaw)
        speed = d.qvel[v] * cy + d.qvel[v + 1] * sy
        wx, wy, wz = d.qvel[v + 3], d.qvel[v + 4], d.qvel[v + 5]
        r20 = 2 * (qx * qz - w * qy)
        yaw_rate = r20 * wx + r21 * wy + r22 * wz  # world z of the body angular velocity
        return EgoState(t=float(d.time), x=float(ax), y=float(ay), yaw=float(yaw), speed=float(speed),
                        yaw_rate=float(yaw_rate), roll=float(roll), steer=float(d.qpos[self.q_steer]))

    def roll(self) -> float:
        """Lean of the deck [rad], positive = left."""
        q = self.qadr_root
        w, qx, qy, qz = self.data.qpos[q + 3 : q + 7]
        return -math.atan2(2 * (qy * qz + w * qx), 1 - 2 * (qx * qx + qy * qy))

    def fallen(self, max_roll: float = math.radians(50)) -> bool:
        """True if the scooter lies over (|roll| > max_roll) or the rider's body other than the feet touches the ground."""
        if abs(self.roll()) > max_roll:
            return True
        d = self.data
        if d.ncon == 0:
            return False
        # every active contact at once (a Python loop over d.contact costs a struct per contact): the floor on
        # one side, a geom of the rider's body (not the support foot) on the other
        geoms = d.contact.geom
        g1, g2, floor, rider = geoms[:, 0], geoms[:, 1], self.geom_floor, self._rider_fall_geom
        return bool(np.any(((g1 == floor) & rider[g2]) | ((g1 != floor) & (g2 == floor) & rider[g1])))

    # --- pedestrians -------------------------------------------------------------------------------
    def set_pedestrian_colours(self, colour: np.ndarray) -> None:
        """Colour each pedestrian slot's body with ``PEDESTRIAN_PALETTE[colour[i] % 8]`` (N,) (the video's
        look only: a pedestrian drawn in another slot keeps their colour)."""
        colour = np.asarray(colour, dtype=int)
        if colour.shape != (self.n_pedestrians,):
            raise ValueError(f"set_pedestrian_colours: colour must be ({self.n_pedestrians},), got {colour.shape}")
        self.model.geom_rgba[self._ped_body_geoms, :3] = PEDESTRIAN_PALETTE[colour % len(PEDESTRIAN_PALETTE)]

    def set_pedestrians(self, xy: np.ndarray, yaw: np.ndarray, visible: np.ndarray) -> None:
        """Pose every pedestrian slot: xy (N, 2) [m], yaw (N,) [rad] facing, visible (N,) bool (False: parked below the floor)."""
        n = self.n_pedestrians
        if n == 0:
            return
        xy = np.asarray(xy, dtype=float)
        if xy.shape != (n, 2):
            raise ValueError(f"set_pedestrians: xy must be ({n}, 2), got {xy.shape}")
        visible = np.asarray(visible, dtype=bool)
        yaw = np.asarray(yaw, dtype=float)
        if visible.shape != (n,) or yaw.shape != (n,):
            raise ValueError(f"set_pedestrians: yaw and visible must be ({n},), got {yaw.shape} and {visible.shape}")
        # whole-array writes into MjData's mocap rows (no Python loop over pedestrians)
        rows = self._ped_rows
        if isinstance(rows, slice):  # views: written in place
            pos, quat = self._mocap_pos[rows], self._mocap_quat[rows]
        else:
            pos, quat = np.empty((n, 3)), np.empty((n, 4))
        pos[:, :2] = xy
        pos[:, 2] = 0.0
        hidden = ~visible
        if hidden.any():
            pos[hidden] = (0.0, 0.0, -self.config.pedestrian.hidden_depth)
        half = 0.5 * yaw
        finite = np.isfinite(half)
        if not finite.all():
            half[~finite] = 0.0
        np.cos(half, out=quat[:, 0])
        quat[:, 1:3] = 0.0
        np.sin(half, out=quat[:, 3])
        if not isinstance(rows, slice):
            self._mocap_pos[rows], self._mocap_quat[rows] = pos, quat
        self._ped_visible = visible.copy()

    def pedestrian_contacts(self) -> np.ndarray:
        """Indices of the pedestrians in contact with the scooter or the rider now (sorted, unique)."""
        d = self.data
        if self.n_pedestrians == 0 or d.ncon == 0:
            return np.zeros(0, dtype=int)
        geoms = d.contact.geom  # (ncon, 2) geom ids of every active contact
        p1, p2 = self._ped_of_geom[geoms[:, 0]], self._ped_of_geom[geoms[:, 1]]
        s1, s2 = self._scooter_geom[geoms[:, 0]], self._scooter_geom[geoms[:, 1]]
        hits = np.concatenate([p1[(p1 >= 0) & s2], p2[(p2 >= 0) & s1]])
        return np.unique(hits).astype(int)

    def pedestrian_or_kerb_contact(self) -> bool:
        """Does any active contact involve a pedestrian or a kerb (with whatever)? False: neither
        ``pedestrian_contacts`` nor ``kerb_contact`` has anything to find (a cheap look first)."""
        d = self.data
        if d.ncon == 0:
            return False
        geoms = d.contact.geom
        return bool(self._ped_or_kerb_geom[geoms].any())

    def kerb_contact(self) -> bool:
        """Is the scooter or the rider (a wheel, the deck, a foot) touching a kerb of the area now?"""
        d = self.data
        if d.ncon == 0:
            return False
        geoms = d.contact.geom
        k1, k2 = self._kerb_geom[geoms[:, 0]], self._kerb_geom[geoms[:, 1]]
        s1, s2 = self._scooter_geom[geoms[:, 0]], self._scooter_geom[geoms[:, 1]]
        return bool(np.any((k1 & s2) | (k2 & s1)))


def build_world(area, n_pedestrians: int = 0, config: WorldConfig = WorldConfig(), top_view=None) -> World:
    """Compile the world once: ``area`` is the drivable polygon (K, 2) or box (xmin, ymin, xmax, ymax) [m];
    ``n_pedestrians`` mocap slots; ``top_view`` the box the "top" camera frames (default: the area)."""
    if n_pedestrians < 0:
        raise ValueError(f"n_pedestrians must be >= 0, got {n_pedestrians}")
    poly = as_polygon(area)
    model = compile_mjcf(build_mjcf(poly, n_pedestrians, config, top_view))
    return World(model, poly, n_pedestrians, config)
