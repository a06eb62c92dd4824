"""A clairvoyant bound for a ride: the cleanest ride to the goal with the pedestrians' true future.

``clairvoyant_bound(spec)`` searches a whole ride of a ScenarioSpec against the very mocap poses the
closed loop gives its pedestrians (``Setup.crowd.poses``, walk-ins included; nobody yields), and
returns whether any ride reaches the finish line in time without touching anyone, and the largest
body-to-body clearance such a ride keeps (capped at ``BoundConfig.cap_m``, 1 m). A failed
closed-loop ride can then be classed "a clean ride existed (best clearance X)" or "none found".

The ride model (a kinematic scooter on the rear axle, free in heading):

    state x, y, yaw, speed v, path curvature kappa; rolling start at the start, heading start -> goal
    controls piecewise constant per ``stage_s`` (0.25 s): acceleration a, curvature rate q
    substeps of ``dt`` (0.05 s): v' = clip(v + a dt, 0, v_max);
        kappa' = clip(kappa + q dt, +-min(kappa_max, lat_max / v'^2)); yaw' = yaw + mean(v) kappa' dt;
        x, y move mean(v) dt along the mean heading
    limits: a in [-3.5, 1.5] m/s^2, |q| <= 0.9 1/(m s), |kappa| <= 0.42 1/m (2.4 m, full lock),
        v^2 |kappa| <= 4 m/s^2, v <= 5.56 m/s (20 km/h); no braking harder than 1.5 m/s^2 while the
        lean atan(v^2 kappa / g) exceeds 0.08 rad (the rider's ``brake_free_lean``: clipped there)
    success: the rear axle crosses the line through the goal perpendicular to start -> goal before the
        time limit (``setup.default_time_limit``); both tyres' contact points, and the foot when it
        is down (below 1.6 m/s, the rider's ``v_foot_up``), stay inside the drivable area

Clearance is body to body: ``mj_geomDistance`` between the scooter-plus-rider's collision geoms
(``World.scooter_collision_geom_ids``) and a pedestrian's collision geoms (the body capsule and the
head; the nose is visual) with the scooter posed as it rides: the deck rolled to the lean
atan(v^2 kappa / g), the handlebar at atan(L kappa), the rider upright on the deck, below 1.6 m/s
the foot on the lean side on the ground. The search reads it from a ``DistanceLookup``: per
scooter pose (stance x lean x steer on a grid), the distance to the body capsule and to the head
as a function of where it stands in the scooter's frame on a 2 cm grid, interpolated; the ride it
finds is verified every ``verify_dt`` (0.01 s) on the full MuJoCo pose.

The search: for a threshold c, a beam search over the stages (``beam`` nodes kept, ``accels`` x
``curv_rates`` controls each) keeps only rides whose clearance so far is at least c, cannot miss
the time limit (the remaining distance at full acceleration) and stay in the area; nodes are merged
per cell of (x, y, heading, speed) and kept spread over lateral offset, speed and heading. c is
bisected between the best clearance found and the cap.
"""

from __future__ import annotations

import hashlib
import math
import os
from dataclasses import asdict, dataclass
from pathlib import Path

import mujoco
import numpy as np

from ecas_mj.scenarios.setup import Setup, ScenarioSpec, build_setup, default_time_limit
from ecas_mj.sim import constants as C
from ecas_mj.sim.world import World, build_world
from ecas_mj.types import SPEED_LIMIT

G = 9.81  # m/s^2
STANCES = ("none", "right", "left")  # no foot down; the right (rear) foot; the left (front) foot


@dataclass(frozen=True)
class LookupConfig:
    """The grid of the distance lookup (scooter frame: origin on the ground under the rear axle, x forward)."""

    step_m: float = 0.02
    x_range: tuple[float, float] = (-1.6, 2.4)  # m: 1 m + a pedestrian's 0.27 m beyond the scooter's ends
    y_range: tuple[float, float] = (-2.6, 2.6)  # m: and beyond the rider's head in the deepest lean
    rolls: tuple[float, ...] = tuple(np.round(np.arange(-0.45, 0.4501, 0.05), 3).tolist())  # rad, deck lean
    foot_rolls: tuple[float, ...] = tuple(np.round(np.arange(-0.15, 0.1501, 0.05), 3).tolist())  # rad, foot down
    steers: tuple[float, ...] = (-0.4, -0.2, 0.0, 0.2, 0.4)  # rad, handlebar
    cap_m: float = 1.05  # m, distances beyond this are stored as this


def pose_scooter(world: World, x: float, y: float, yaw: float, roll: float, steer: float, foot: int) -> None:
    """Put the scooter's rear axle over (x, y) heading ``yaw``, the deck rolled ``roll`` (positive = left)
    about the tyres' contact line, the handlebar at ``steer``, the rider upright on the deck, and
    ``foot`` -1 / +1: the right / left foot on the ground (0: both on the deck). Positions only (no
    kinematics: call mj_kinematics after)."""
    d = world.data
    q = world.qadr_root
    cz, sz = math.cos(yaw / 2), math.sin(yaw / 2)
    cx, sx = math.cos(-roll / 2), math.sin(-roll / 2)
    qw, qx, qy, qz = cz * cx, cz * sx, sz * sx, sz * cx
    d.qpos[q + 3: q + 7] = [qw, qx, qy, qz]
    r02, r12 = 2 * (qx * qz + qw * qy), 2 * (qy * qz - qw * qx)
    d.qpos[q: q + 3] = [x - C.WHEEL_RADIUS * r02, y - C.WHEEL_RADIUS * r12, 0.0]
    d.qpos[world.q_lean] = 0.0
    d.qpos[world.q_steer] = steer
    d.qpos[world.q_foot] = d.qpos[world.q_foot_left] = 0.0
    if foot:
        ext = float(np.clip(world.foot_ground_extension(0.0, roll, foot), 0.0, 0.32))
        d.qpos[world.q_foot if foot < 0 else world.q_foot_left] = ext


def _ped_geoms(world: World, i: int) -> tuple[int, int]:
    m = world.model
    return int(m.geom(f"ped_{i}_body").id), int(m.geom(f"ped_{i}_head").id)


def pedestrian_shape(world: World) -> dict:
    """Heights and radii of a mocap pedestrian's collision geoms (body capsule, head sphere)."""
    m = world.model
    body, head = _ped_geoms(world, 0)
    ped = world.config.pedestrian
    shoulder = ped.height - 2 * ped.head_radius - 0.06
    return {"body_radius": float(m.geom_size[body, 0]), "body_z": shoulder / 2,
            "head_radius": float(m.geom_size[head, 0]), "head_z": ped.height - ped.head_radius,
            "head_forward": float(m.geom_pos[head, 0])}


class DistanceLookup:
    """Body-to-body distance from the scooter with rider to a pedestrian standing at (x, y) of the
    scooter's frame, per pose (stance, lean, steer): two tables, the body capsule's and the head's
    (the head stands ``head_forward`` ahead of the body along the pedestrian's facing)."""

    def __init__(self, config: LookupConfig, tables: np.ndarray, foot_xy: np.ndarray, shape: dict):
        self.config = config
        c = config
        self.nx = int(round((c.x_range[1] - c.x_range[0]) / c.step_m)) + 1
        self.ny = int(round((c.y_range[1] - c.y_range[0]) / c.step_m)) + 1
        self.rolls = np.asarray(c.rolls, float)
        self.foot_rolls = np.asarray(c.foot_rolls, float)
        self.steers = np.asarray(c.steers, float)
        self.tables = tables  # (2 kinds, states, nx * ny) float16: kind 0 body capsule, 1 head
        self.foot_xy = foot_xy  # (2 sides, n foot rolls, 2) m, foot contact in the scooter frame (right, left)
        self.shape = shape
        ns = len(c.steers)
        self._base = np.array([0, len(c.rolls) * ns, len(c.rolls) * ns + len(c.foot_rolls) * ns])

    @property
    def n_states(self) -> int:
        return int(self._base[2] + len(self.config.foot_rolls) * len(self.config.steers))

    def state_index(self, stance: int, i_roll: int, i_steer: int) -> int:
        return int(self._base[stance] + i_roll * len(self.config.steers) + i_steer)

    # --- building ------------------------------------------------------------------------------------
    @classmethod
    def build(cls, config: LookupConfig = LookupConfig(), progress=None) -> "DistanceLookup":
        c = config
        world = build_world((-5.0, -5.0, 5.0, 5.0), 1)
        m, d = world.model, world.data
        world.set_pedestrians(np.array([[0.0, 4.0]]), np.zeros(1), np.ones(1, bool))
        shape = pedestrian_shape(world)
        gbody, ghead = _ped_geoms(world, 0)
        xs = c.x_range[0] + c.step_m * np.arange(int(round((c.x_range[1] - c.x_range[0]) / c.step_m)) + 1)
        ys = c.y_range[0] + c.step_m * np.arange(int(round((c.y_range[1] - c.y_range[0]) / c.step_m)) + 1)
        pts = np.stack(np.meshgrid(xs, ys, indexing="ij"), axis=-1).reshape(-1, 2)
        names = {g: m.geom(int(g)).name.split("/")[-1] for g in world.scooter_collision_geom_ids}
        by_name = {v: int(k) for k, v in names.items()}
        deck = [by_name[n] for n in ("deck_collision", "neck_collision", "rear_tyre")]
        fork = [by_name[n] for n in ("stem_collision", "handlebar_collision", "front_tyre")]
        rider = [by_name[n] for n in ("torso_collision", "head_collision", "front_thigh_collision",
                                      "rear_thigh_collision", "arm_left_collision", "arm_right_collision")]
        leg = {-1: [by_name["support_shank_collision"], by_name["support_foot"]],
               +1: [by_name["support_shank_left_collision"], by_name["support_foot_left"]]}
        cap = c.cap_m
        cache: dict = {}

        def geom_table(g: int, kind: int) -> np.ndarray:
            """(points,) the distance from geom g (as posed now) to the pedestrian's body (kind 0) or head."""
            pg = gbody if kind == 0 else ghead
            r = shape["body_radius"] if kind == 0 else shape["head_radius"]
            z = shape["body_z"] if kind == 0 else shape["head_z"]
            lb = np.hypot(*(pts - d.geom_xpos[g, :2]).T) - m.geom_rbound[g] - r
            out = np.full(len(pts), cap, np.float32)
            xpos = d.geom_xpos[pg]
            xpos[2] = z
            for i in np.nonzero(lb < cap)[0]:
                xpos[0], xpos[1] = pts[i]
                out[i] = mujoco.mj_geomDistance(m, d, g, pg, cap, None)
            return out

        def part(key, geoms, kind, roll, steer, foot) -> np.ndarray:
            k = (key, kind)
            if k not in cache:
                pose_scooter(world, 0.0, 0.0, 0.0, roll, steer, foot)
                mujoco.mj_kinematics(m, d)
                t = np.full(len(pts), cap, np.float32)
                for g in geoms:
                    t = np.minimum(t, geom_table(g, kind))
                cache[k] = t
            return cache[k]

        states = [(0, r, s) for r in c.rolls for s in c.steers]
        states += [(side, r, s) for side in (1, 2) for r in c.foot_rolls for s in c.steers]
        tables = np.empty((2, len(states), len(pts)), np.float16)
        for j, (stance, roll, steer) in enumerate(states):
            foot = 0 if stance == 0 else (-1 if stance == 1 else 1)
            for kind in (0, 1):
                t = part(("deck", roll), deck, kind, roll, 0.0, 0)
                t = np.minimum(t, part(("fork", roll, steer), fork, kind, roll, steer, 0))
                t = np.minimum(t, part(("rider", roll), rider, kind, roll, 0.0, 0))
                for side in (-1, 1):
                    down = foot == side
                    t = np.minimum(t, part(("leg", side, roll if down else 0.0, down), leg[side], kind,
                                           roll if down else 0.0, 0.0, foot if down else 0))
                tables[kind, j] = np.clip(t, -0.5, cap)
            if progress is not None:
                progress(j + 1, len(states))
        foot_xy = np.zeros((2, len(c.foot_rolls), 2))
        for k, side in enumerate((-1, 1)):
            geom = world.geom_support_foot if side < 0 else world.geom_support_foot_left
            for i, roll in enumerate(c.foot_rolls):
                pose_scooter(world, 0.0, 0.0, 0.0, roll, 0.0, side)
                mujoco.mj_kinematics(m, d)
                foot_xy[k, i] = d.geom_xpos[geom, :2]
        return cls(config, tables, foot_xy, shape)

    @classmethod
    def load(cls, config: LookupConfig = LookupConfig(), cache_dir: str | Path | None = None,
             progress=None) -> "DistanceLookup":
        """The lookup from the cache (built and written there on first use: about a minute)."""
        path = lookup_cache_path(config, cache_dir)
        if path.exists():
            z = np.load(path, allow_pickle=False)
            shape = dict(zip([str(k) for k in z["shape_keys"]], [float(v) for v in z["shape_values"]]))
            return cls(config, z["tables"], z["foot_xy"], shape)
        lookup = cls.build(config, progress)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".{os.getpid()}.tmp.npz")
        np.savez(tmp, tables=lookup.tables, foot_xy=lookup.foot_xy,
                 shape_keys=np.array(list(lookup.shape)), shape_values=np.array(list(lookup.shape.values())))
        os.replace(tmp, path)
        return lookup

    # --- queries ---------------------------------------------------------------------------------------
    def pose_weights(self, v: np.ndarray, kappa: np.ndarray):
        """The ride's pose per sample (speed, curvature): (stance (n,) int, roll (n,), steer (n,))."""
        roll = np.arctan(v * v * kappa / G)
        steer = np.arctan(C.WHEELBASE * kappa)
        stance = np.where(v < FOOT_UP_SPEED, np.where(roll > 0, 2, 1), 0)
        return stance, roll, steer

    def distance(self, bx, by, hx, hy, stance, roll, steer) -> np.ndarray:
        """Distance [m] (capped at ``cap_m``) from the scooter posed (stance, roll, steer) to a pedestrian
        whose body stands at (bx, by) and head at (hx, hy) of the scooter's frame; arrays of one shape."""
        c = self.config
        out = np.full(np.shape(bx), c.cap_m, np.float32)
        if out.size == 0:
            return out
        ns = len(self.steers)
        foot = stance > 0
        fr = np.where(foot, _frac(self.foot_rolls, roll), _frac(self.rolls, roll))
        nr = np.where(foot, len(self.foot_rolls), len(self.rolls))
        ir = np.minimum(np.floor(fr).astype(int), nr - 2)
        wr = fr - ir
        fs = _frac(self.steers, steer)
        js = np.minimum(np.floor(fs).astype(int), ns - 2)
        ws = fs - js
        base = self._base[stance]
        for kind, (px, py) in enumerate(((bx, by), (hx, hy))):
            gx = (np.asarray(px) - c.x_range[0]) / c.step_m
            gy = (np.asarray(py) - c.y_range[0]) / c.step_m
            inside = (gx >= 0) & (gx < self.nx - 1) & (gy >= 0) & (gy < self.ny - 1)
            if not inside.any():
                continue
            gxi, gyi = gx[inside], gy[inside]
            ix, iy = np.floor(gxi).astype(int), np.floor(gyi).astype(int)
            wx, wy = gxi - ix, gyi - iy
            cell = ix * self.ny + iy
            b, irr, wrr, jss, wss = base[inside], ir[inside], wr[inside], js[inside], ws[inside]
            table = self.tables[kind]
            acc = np.zeros(len(gxi), np.float32)
            for dr, fwr in ((0, 1 - wrr), (1, wrr)):
                for ds, fws in ((0, 1 - wss), (1, wss)):
                    state = b + (irr + dr) * ns + (jss + ds)
                    w = fwr * fws
                    val = ((1 - wx) * (1 - wy) * table[state, cell] + (1 - wx) * wy * table[state, cell + 1]
                           + wx * (1 - wy) * table[state, cell + self.ny] + wx * wy * table[state, cell + self.ny + 1])
                    acc += (w * val).astype(np.float32)
            sub = out[inside]
            out[inside] = np.minimum(sub, acc)
        return out

    def foot_point(self, x, y, yaw, stance, roll) -> np.ndarray:
        """(n, 2) m, where the foot is down in the world (NaN where none is)."""
        out = np.full((len(x), 2), np.nan)
        for k, st in enumerate((1, 2)):
            sel = stance == st
            if sel.any():
                fr = _frac(self.foot_rolls, roll[sel])
                i = np.minimum(np.floor(fr).astype(int), len(self.foot_rolls) - 2)
                w = (fr - i)[:, None]
                off = (1 - w) * self.foot_xy[k, i] + w * self.foot_xy[k, i + 1]
                cy, sy = np.cos(yaw[sel]), np.sin(yaw[sel])
                out[sel, 0] = x[sel] + cy * off[:, 0] - sy * off[:, 1]
                out[sel, 1] = y[sel] + sy * off[:, 0] + cy * off[:, 1]
        return out


def _frac(grid: np.ndarray, value) -> np.ndarray:
    """Fractional index of ``value`` in the even ``grid`` (clipped to its ends)."""
    step = grid[1] - grid[0]
    return np.clip((np.asarray(value, float) - grid[0]) / step, 0.0, len(grid) - 1 - 1e-9)


def lookup_cache_path(config: LookupConfig = LookupConfig(), cache_dir: str | Path | None = None) -> Path:
    """Where the lookup of ``config`` is cached: keyed by the config, the scooter model and this file's lookup code."""
    root = Path(cache_dir or os.environ.get("ECAS_MJ_CACHE") or Path.home() / ".cache" / "ecas_mj")
    h = hashlib.sha1(repr(asdict(config)).encode())
    h.update(C.SCOOTER_XML.read_bytes())
    h.update(LOOKUP_VERSION.encode())
    return root / f"clairvoyant_lookup_{h.hexdigest()[:12]}.npz"


LOOKUP_VERSION = "1"
FOOT_UP_SPEED = 1.6  # m/s, below this a foot is out (the rider's v_foot_up / v_foot_ready)


class MujocoClearance:
    """Body-to-body distance on the full MuJoCo pose: the scooter posed by ``pose_scooter``, the
    pedestrians as mocap bodies; mj_geomDistance between every scooter collision geom and each
    nearby pedestrian's body capsule and head."""

    def __init__(self, n_pedestrians: int, cap_m: float = 1.05, candidate_m: float = 3.5):
        self.world = build_world((-50.0, -50.0, 50.0, 50.0), n_pedestrians)
        self.cap_m = cap_m
        self.candidate_m = candidate_m
        self.scooter = [int(g) for g in self.world.scooter_collision_geom_ids]
        self.peds = [_ped_geoms(self.world, i) for i in range(n_pedestrians)]

    def distance(self, x: float, y: float, yaw: float, roll: float, steer: float, foot: int,
                 ped_xy: np.ndarray, ped_yaw: np.ndarray, visible: np.ndarray) -> float:
        """Smallest distance [m] (capped) from the posed scooter to a visible pedestrian."""
        w = self.world
        m, d = w.model, w.data
        pose_scooter(w, x, y, yaw, roll, steer, foot)
        centre = np.array([x + 0.45 * math.cos(yaw), y + 0.45 * math.sin(yaw)])
        near = visible & (np.hypot(*(np.asarray(ped_xy) - centre).T) < self.candidate_m)
        if not near.any():
            return self.cap_m
        w.set_pedestrians(np.where(near[:, None], ped_xy, 0.0), np.where(near, ped_yaw, 0.0), near)
        mujoco.mj_kinematics(m, d)
        best = self.cap_m
        for i in np.nonzero(near)[0]:
            for pg in self.peds[i]:
                for g in self.scooter:
                    best = min(best, mujoco.mj_geomDistance(m, d, g, pg, best, None))
        return float(best)
