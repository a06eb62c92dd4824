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
per cell of (x, y, heading, speed) and kept spread over groups of lateral offset, speed and heading
(where that finds nothing, a second try keeps the best fifth by progress and clearance, two fifths
spread over the groups and the rest drawn at random, seeded). Once a ride reaches the line, only
cleaner ones are searched for. c is bisected between the best clearance found and the cap, to
``tol_m``; the bound is a search result (a lower bound on the best clean ride of the model), not a
proof that no cleaner ride exists.
"""

from __future__ import annotations

import hashlib
import math
import os
from dataclasses import asdict, dataclass
from pathlib import Path

import mujoco
import numpy as np

from ecas_mj import geometry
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
    world.place_root(x, y, yaw, roll)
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
                    t = np.minimum(t, part(("leg", side, roll, down), leg[side], kind, roll, 0.0,
                                           foot if down else 0))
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


LOOKUP_VERSION = "2"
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


# --- the ride model -------------------------------------------------------------------------------------
@dataclass(frozen=True)
class RideLimits:
    """The scooter's limits in the ride model (the module docstring); SI units."""

    accel_min: float = -3.5  # m/s^2, hardest braking (BENCHMARKS "Manoeuvres and physics speed": the MuJoCo scooter's 3.5)
    accel_max: float = 1.5  # m/s^2
    curv_rate_max: float = 0.9  # 1/(m s)
    kappa_max: float = 0.42  # 1/m, full lock (2.4 m radius)
    lat_max: float = 4.0  # m/s^2, v^2 |kappa|
    v_max: float = SPEED_LIMIT  # m/s, 20 km/h
    lean_brake_rad: float = 0.08  # rad, above this lean braking is limited (rider.py brake_free_lean)
    lean_brake_mps2: float = 1.5  # m/s^2, to this


def ride_step(s: np.ndarray, a: np.ndarray, q: np.ndarray, dt: float, lim: RideLimits = RideLimits()) -> np.ndarray:
    """One substep of the ride model: states (n, 5) [x, y, yaw, v, kappa], controls a (n,), q (n,)."""
    x, y, yaw, v, k = s.T
    lean = np.arctan(v * v * k / G)
    a = np.where(np.abs(lean) > lim.lean_brake_rad, np.maximum(a, -lim.lean_brake_mps2), a)
    v1 = np.clip(v + a * dt, 0.0, lim.v_max)
    kmax = np.minimum(lim.kappa_max, lim.lat_max / np.maximum(v1 * v1, 1e-9))
    k1 = np.clip(k + q * dt, -kmax, kmax)
    vm = 0.5 * (v + v1)
    yaw1 = yaw + vm * k1 * dt
    hm = 0.5 * (yaw + yaw1)
    return np.stack([x + vm * dt * np.cos(hm), y + vm * dt * np.sin(hm), yaw1, v1, k1], axis=1)


def integrate(start_state: np.ndarray, controls: np.ndarray, stage_s: float = 0.25, dt: float = 0.05,
              lim: RideLimits = RideLimits()) -> np.ndarray:
    """(stages * substeps + 1, 5) states of a ride from ``start_state`` (5,) under ``controls`` (stages, 2)."""
    n_sub = int(round(stage_s / dt))
    out = [np.asarray(start_state, float)[None]]
    s = out[0]
    for a, q in np.asarray(controls, float).reshape(-1, 2):
        for _ in range(n_sub):
            s = ride_step(s, np.array([a]), np.array([q]), dt, lim)
            out.append(s)
    return np.concatenate(out)


@dataclass(frozen=True)
class BoundConfig:
    """The clairvoyant search (module docstring)."""

    stage_s: float = 0.25  # s per piecewise-constant control
    dt: float = 0.05  # s, integration and collision-check substep
    verify_dt: float = 0.01  # s, the found ride's check on the full MuJoCo pose
    limits: RideLimits = RideLimits()
    accels: tuple[float, ...] = (-3.5, -2.0, -1.0, 0.0, 0.75, 1.5)  # m/s^2, the controls tried per stage
    curv_rates: tuple[float, ...] = (-0.9, -0.45, 0.0, 0.45, 0.9)  # 1/(m s)
    beam: int = 200  # nodes kept per stage
    cap_m: float = 1.0  # m, clearance counted up to this
    tol_m: float = 0.03  # m, bisection of the clearance threshold stops at this
    cell_xy_m: float = 0.25  # m, nodes merged per cell of position,
    cell_yaw_rad: float = math.radians(10.0)  # heading
    cell_v_mps: float = 0.5  # and speed
    elite_fraction: float = 0.2  # of the beam kept by rank (progress + clearance),
    group_fraction: float = 0.4  # the best of groups of lateral offset, speed and heading (each group's best, then
    # each one's second, ...; by rank); the rest drawn at random
    strategies: tuple[tuple[float, ...], ...] = ((0.0, 1.0), (0.2, 0.4))  # (elite_fraction, group_fraction[,
    # group_along_m]) of the searches tried per threshold, the next only where the one before found nothing
    group_along_m: float = 1e9  # m, the groups: progress along the axis (1e9: one),
    group_lat_m: float = 0.5  # m, lateral offset,
    group_v_mps: float = 1.0  # speed
    group_yaw_rad: float = math.radians(30.0)  # and heading relative to the axis
    seed: int = 0  # of that draw
    clearance_weight: float = 2.0  # m of progress a metre of clearance is worth in the beam's ranking


class _Problem:
    """One window prepared for the search: the pedestrians at every substep, the area, the goal line."""

    def __init__(self, setup: Setup, lookup: DistanceLookup, config: BoundConfig, start_speed: float,
                 time_limit: float):
        self.setup, self.lookup, self.cfg = setup, lookup, config
        self.time_limit = time_limit
        self.start, self.goal = np.asarray(setup.start, float), np.asarray(setup.goal, float)
        axis = self.goal - self.start
        self.length = float(np.hypot(*axis))
        self.u = axis / self.length
        self.yaw0 = math.atan2(axis[1], axis[0])
        self.start_state = np.array([*self.start, self.yaw0, start_speed, 0.0])
        self.normals, self.offsets = geometry.halfplanes(geometry.convex_polygon(setup.bounds))
        n_t = int(math.ceil(time_limit / config.dt)) + 2
        self.times = config.dt * np.arange(n_t)
        crowd = setup.crowd
        body, head, vis = [], [], []
        fwd = lookup.shape["head_forward"]
        for t in self.times:
            xy, yaw, visible = crowd.poses(float(t))
            xy = np.where(visible[:, None], xy, 1e4)
            body.append(xy)
            head.append(xy + fwd * np.stack([np.cos(yaw), np.sin(yaw)], axis=1))
            vis.append(visible)
        self.body, self.head, self.visible = np.array(body), np.array(head), np.array(vis)
        c = lookup.config
        self.reach = (c.x_range, c.y_range)
        self.rng = np.random.default_rng(config.seed)
        self.elite_fraction, self.group_fraction = config.elite_fraction, config.group_fraction
        self.group_along_m = config.group_along_m

    def clearance(self, s: np.ndarray, k: int) -> np.ndarray:
        """(n,) capped body clearance of the nodes ``s`` (n, 5) at substep k."""
        cap = self.cfg.cap_m
        out = np.full(len(s), cap, np.float32)
        if not len(s):
            return out
        (x0, x1), (y0, y1) = self.reach
        r = max(abs(x0), abs(x1), abs(y0), abs(y1))
        lo, hi = s[:, :2].min(axis=0) - r, s[:, :2].max(axis=0) + r
        b = self.body[k]
        sel = np.nonzero(self.visible[k] & (b[:, 0] > lo[0]) & (b[:, 0] < hi[0]) & (b[:, 1] > lo[1])
                         & (b[:, 1] < hi[1]))[0]
        if not sel.size:
            return out
        bx, by = self.body[k, sel, 0], self.body[k, sel, 1]
        cy, sy = np.cos(s[:, 2])[:, None], np.sin(s[:, 2])[:, None]
        dx, dy = bx[None] - s[:, 0, None], by[None] - s[:, 1, None]
        fx = cy * dx + sy * dy
        fy = -sy * dx + cy * dy
        rows, cols = np.nonzero((fx > x0) & (fx < x1) & (fy > y0) & (fy < y1))
        if not rows.size:
            return out
        hx = self.head[k, sel[cols], 0] - s[rows, 0]
        hy = self.head[k, sel[cols], 1] - s[rows, 1]
        c, sn = cy[rows, 0], sy[rows, 0]
        stance, roll, steer = self.lookup.pose_weights(s[rows, 3], s[rows, 4])
        d = self.lookup.distance(fx[rows, cols], fy[rows, cols], c * hx + sn * hy, -sn * hx + c * hy,
                                 stance, roll, steer)
        np.minimum.at(out, rows, np.minimum(d, cap).astype(np.float32))
        return out

    def inside(self, s: np.ndarray) -> np.ndarray:
        """(n,) bool: both tyres' contact points (and a foot that is down) inside the area."""
        rear = s[:, :2]
        front = rear + C.WHEELBASE * np.stack([np.cos(s[:, 2]), np.sin(s[:, 2])], axis=1)
        ok = (geometry.edge_distances(rear, self.normals, self.offsets) >= 0).all(axis=1)
        ok &= (geometry.edge_distances(front, self.normals, self.offsets) >= 0).all(axis=1)
        stance, roll, _ = self.lookup.pose_weights(s[:, 3], s[:, 4])
        down = stance > 0
        if down.any():
            foot = self.lookup.foot_point(s[down, 0], s[down, 1], s[down, 2], stance[down], roll[down])
            ok[down] &= (geometry.edge_distances(foot, self.normals, self.offsets) >= 0).all(axis=1)
        return ok

    def along(self, s: np.ndarray) -> np.ndarray:
        """(n,) m past the goal line along the axis (negative before it)."""
        return (s[:, :2] - self.goal) @ self.u

    def min_time(self, remaining: np.ndarray, v: np.ndarray) -> np.ndarray:
        """(n,) s, the least time to ride ``remaining`` m from speed v (full acceleration, straight)."""
        lim = self.cfg.limits
        a, vm = lim.accel_max, lim.v_max
        r = np.maximum(remaining, 0.0)
        ta = (vm - v) / a
        da = 0.5 * (v + vm) * ta
        t_acc = (-v + np.sqrt(v * v + 2 * a * r)) / a
        return np.where(r <= da, t_acc, ta + (r - da) / vm)


def _search(p: _Problem, threshold: float) -> dict | None:
    """The beam search for a ride to the line whose clearance stays >= ``threshold``; the cleanest found."""
    cfg = p.cfg
    controls = np.array([(a, q) for a in cfg.accels for q in cfg.curv_rates])
    n_ctrl = len(controls)
    n_sub = int(round(cfg.stage_s / cfg.dt))
    n_stages = int(math.ceil(p.time_limit / cfg.stage_s))
    states = p.start_state[None].copy()
    clr = p.clearance(states, 0)
    if clr[0] < threshold:
        return None
    history: list[tuple[np.ndarray, np.ndarray]] = []  # per stage: (parent, control) of each kept node
    best = None
    bar = threshold
    for stage in range(n_stages):
        s = np.repeat(states, n_ctrl, axis=0)
        c = np.repeat(clr, n_ctrl)
        a = np.tile(controls[:, 0], len(states))
        q = np.tile(controls[:, 1], len(states))
        alive = np.ones(len(s), bool)
        reached_t = np.full(len(s), np.inf)
        for j in range(n_sub):
            k = stage * n_sub + j + 1
            idx = np.nonzero(alive)[0]
            before = p.along(s[idx])
            s1 = ride_step(s[idx], a[idx], q[idx], cfg.dt, cfg.limits)
            s[idx] = s1
            c[idx] = np.minimum(c[idx], p.clearance(s1, k))
            after = p.along(s1)
            bad = (c[idx] < bar) | ~p.inside(s1)
            crossed = (after >= 0) & ~bad
            frac = np.clip(-before / np.maximum(after - before, 1e-9), 0.0, 1.0)
            reached_t[idx[crossed]] = p.times[k - 1] + frac[crossed] * cfg.dt
            alive[idx[bad | crossed]] = False
            if p.times[k] > p.time_limit:
                alive[:] = False
        done = np.isfinite(reached_t) & (reached_t <= p.time_limit)
        if done.any():
            ids = np.nonzero(done)[0]
            j = ids[np.lexsort((reached_t[ids], -c[ids]))[0]]
            if best is None or c[j] > best["clearance"] + 1e-6:
                best = {"clearance": float(c[j]), "time": float(reached_t[j]), "stage": stage, "child": int(j),
                        "history": list(history)}
                bar = max(bar, float(c[j]) + 0.01)  # only a cleaner ride is worth finding now
        t_now = (stage + 1) * cfg.stage_s
        keep = alive & (c >= bar)
        keep &= t_now + p.min_time(-p.along(s), s[:, 3]) <= p.time_limit
        ids = np.nonzero(keep)[0]
        if not ids.size:
            break
        ids = _select(p, s, c, ids)
        history.append((ids // n_ctrl, ids % n_ctrl))
        states, clr = s[ids], c[ids]
    if best is None:
        return None
    # the controls of the best ride, back through the kept nodes
    hist = best["history"]
    j = best["child"]
    seq = [int(j % n_ctrl)]
    node = int(j // n_ctrl)
    for parent, ctrl in reversed(hist):
        seq.append(int(ctrl[node]))
        node = int(parent[node])
    seq.reverse()
    return {"clearance": best["clearance"], "time": best["time"], "controls": controls[seq]}


def _select(p: _Problem, s: np.ndarray, c: np.ndarray, ids: np.ndarray) -> np.ndarray:
    """At most ``beam`` of the candidate children ``ids``: one per cell, the best and a random draw of the rest."""
    cfg = p.cfg
    st = s[ids]
    along = p.along(st)
    rel = np.mod(st[:, 2] - p.yaw0 + math.pi, 2 * math.pi) - math.pi
    score = along + cfg.clearance_weight * c[ids]
    cell = _key(np.floor(st[:, 0] / cfg.cell_xy_m), np.floor(st[:, 1] / cfg.cell_xy_m),
                np.floor(rel / cfg.cell_yaw_rad), np.floor(st[:, 3] / cfg.cell_v_mps))
    order = np.lexsort((-score, cell))
    first = np.ones(len(order), bool)
    first[1:] = cell[order[1:]] != cell[order[:-1]]
    pick = order[first]
    if len(pick) <= cfg.beam:
        return ids[pick]
    # the best by score; the best of each group of lateral offset, speed and heading, round robin; a seeded
    # random draw over the other cells (keeps slow, wide and waiting rides)
    n_elite = int(p.elite_fraction * cfg.beam)
    n_group = int(p.group_fraction * cfg.beam)
    ranked = pick[np.argsort(-score[pick], kind="stable")]
    chosen = [ranked[:n_elite]]
    rest = ranked[n_elite:]
    if n_group and len(rest):
        lat = (st[rest, :2] - p.start) @ np.array([-p.u[1], p.u[0]])
        group = _key(np.floor(along[rest] / p.group_along_m), np.floor(lat / cfg.group_lat_m),
                     np.floor(st[rest, 3] / cfg.group_v_mps), np.floor(rel[rest] / cfg.group_yaw_rad))
        order = np.lexsort((-score[rest], group))
        g = group[order]
        first_of = np.ones(len(g), bool)
        first_of[1:] = g[1:] != g[:-1]
        rank = np.arange(len(g)) - np.maximum.accumulate(np.where(first_of, np.arange(len(g)), 0))
        take = order[np.lexsort((-score[rest][order], rank))[:n_group]]
        chosen.append(rest[take])
        rest = np.delete(rest, take)
    n_draw = min(cfg.beam - sum(len(c) for c in chosen), len(rest))
    chosen.append(rest[p.rng.choice(len(rest), size=n_draw, replace=False)])
    return ids[np.concatenate(chosen)]


def _key(*parts: np.ndarray) -> np.ndarray:
    out = np.zeros(len(parts[0]), np.int64)
    for part in parts:
        out = out * 100003 + (part.astype(np.int64) + 50000)
    return out


# --- verification and the bound -----------------------------------------------------------------------
def fine_states(states: np.ndarray, dt: float, fine_dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(times, states) every ``fine_dt`` along a ride sampled every ``dt``: linear within a substep
    (the ride model moves on a straight chord per substep)."""
    n = int(round(dt / fine_dt))
    t_coarse = dt * np.arange(len(states))
    t = fine_dt * np.arange((len(states) - 1) * n + 1)
    out = np.stack([np.interp(t, t_coarse, states[:, i]) for i in range(states.shape[1])], axis=1)
    return t, out


def evaluate_ride(setup: Setup, start_state: np.ndarray, controls: np.ndarray, time_limit: float,
                  lookup: DistanceLookup, config: BoundConfig = BoundConfig(), mujoco_check=None) -> dict:
    """A ride of piecewise-constant ``controls`` judged every ``config.verify_dt`` up to where the rear
    axle crosses the goal line: body clearance on the full MuJoCo pose and from the lookup, crossing
    time, whether it stays in the area."""
    cfg = config
    states = integrate(start_state, controls, cfg.stage_s, cfg.dt, cfg.limits)
    t, fine = fine_states(states, cfg.dt, cfg.verify_dt)
    goal, start = np.asarray(setup.goal, float), np.asarray(setup.start, float)
    u = (goal - start) / np.hypot(*(goal - start))
    along = (fine[:, :2] - goal) @ u
    past = np.nonzero(along >= 0)[0]
    end = int(past[0]) if past.size else len(t) - 1
    cross_t = None
    if past.size:
        i = int(past[0])
        frac = -along[i - 1] / max(along[i] - along[i - 1], 1e-12) if i > 0 else 0.0
        cross_t = float(t[i - 1] + frac * (t[i] - t[i - 1])) if i > 0 else 0.0
    t, fine = t[: end + 1], fine[: end + 1]
    crowd = setup.crowd
    check = mujoco_check or MujocoClearance(crowd.n_slots, cap_m=cfg.cap_m)
    stance, roll, steer = lookup.pose_weights(fine[:, 3], fine[:, 4])
    fwd = lookup.shape["head_forward"]
    d_mj = np.empty(len(t))
    d_lu = np.empty(len(t))
    for i, ti in enumerate(t):
        xy, yaw, vis = crowd.poses(float(ti))
        x, y, h = fine[i, :3]
        foot = 0 if stance[i] == 0 else (-1 if stance[i] == 1 else 1)
        d_mj[i] = check.distance(x, y, h, roll[i], steer[i], foot, xy, yaw, vis)
        if vis.any():
            b = xy[vis] - (x, y)
            hd = xy[vis] + fwd * np.stack([np.cos(yaw[vis]), np.sin(yaw[vis])], axis=1) - (x, y)
            ch, sh = math.cos(h), math.sin(h)
            n = int(vis.sum())
            d_lu[i] = lookup.distance(ch * b[:, 0] + sh * b[:, 1], -sh * b[:, 0] + ch * b[:, 1],
                                      ch * hd[:, 0] + sh * hd[:, 1], -sh * hd[:, 0] + ch * hd[:, 1],
                                      np.full(n, stance[i]), np.full(n, roll[i]), np.full(n, steer[i])).min()
        else:
            d_lu[i] = cfg.cap_m
    normals, offsets = geometry.halfplanes(geometry.convex_polygon(setup.bounds))
    rear = fine[:, :2]
    front = rear + C.WHEELBASE * np.stack([np.cos(fine[:, 2]), np.sin(fine[:, 2])], axis=1)
    inside = (geometry.edge_distances(rear, normals, offsets) >= -1e-9).all(axis=1)
    inside &= (geometry.edge_distances(front, normals, offsets) >= -1e-9).all(axis=1)
    down = stance > 0
    if down.any():
        foot_xy = lookup.foot_point(fine[down, 0], fine[down, 1], fine[down, 2], stance[down], roll[down])
        inside[down] &= (geometry.edge_distances(foot_xy, normals, offsets) >= -1e-9).all(axis=1)
    reached = cross_t is not None and cross_t <= time_limit + 1e-9
    return {"reached": bool(reached), "crosses_line_at_s": cross_t, "inside": bool(inside.all()),
            "body_clearance_m": float(min(d_mj.min(), cfg.cap_m)),
            "lookup_clearance_m": float(min(d_lu.min(), cfg.cap_m)),
            "worst_t_s": float(t[int(np.argmin(d_mj))]), "times": t, "states": fine, "mujoco_m": d_mj,
            "lookup_m": d_lu}


_LOOKUP: dict = {}


def default_lookup() -> DistanceLookup:
    """The distance lookup of the default grid, built once per process (cached on disk)."""
    if "default" not in _LOOKUP:
        _LOOKUP["default"] = DistanceLookup.load()
    return _LOOKUP["default"]


def clairvoyant_bound(spec: ScenarioSpec | Setup, config: BoundConfig = BoundConfig(),
                      lookup: DistanceLookup | None = None, time_limit: float | None = None,
                      verify: bool = True) -> dict:
    """The clairvoyant bound of one ride: {"label", "found", "best_clearance_m" (the found ride's body
    clearance on the full MuJoCo pose, capped at ``config.cap_m``; None if none found),
    "search_clearance_m" (the same from the lookup at the search's substeps), "time_to_goal_s",
    "time_limit_s", "controls" [[a, q] per stage], "ride" [[t, x, y, yaw, v, kappa] every dt], "v_min_mps",
    "v_max_mps", "max_lateral_m", "thresholds" (the searches: [threshold, found clearance or None]),
    "seconds"}. ``spec`` a ScenarioSpec (resolved with build_setup) or a Setup; the time limit is the
    window's ``default_time_limit`` unless given; the start speed the spec's start_speed or speed."""
    import time as _time

    t_begin = _time.perf_counter()
    if isinstance(spec, Setup):
        setup, start_speed = spec, spec.speed
    else:
        setup = build_setup(spec)
        start_speed = spec.start_speed if spec.start_speed is not None else setup.speed
    limit = time_limit if time_limit is not None else default_time_limit(setup.start, setup.goal, setup.speed)
    lookup = lookup or default_lookup()
    p = _Problem(setup, lookup, config, float(start_speed), float(limit))
    tried: list[list] = []
    best = None

    def run(threshold: float):
        r = None
        for strategy in config.strategies:
            p.elite_fraction, p.group_fraction = strategy[:2]
            p.group_along_m = strategy[2] if len(strategy) > 2 else config.group_along_m
            r = _search(p, threshold)
            if r is not None:
                break
        tried.append([round(threshold, 4), None if r is None else round(r["clearance"], 4)])
        return r

    top = run(config.cap_m)
    if top is not None:
        best = top
    else:
        best = run(0.0)
        if best is not None:
            lo, hi = best["clearance"], config.cap_m
            while hi - lo > config.tol_m:
                mid = 0.5 * (lo + hi)
                r = run(mid)
                if r is None:
                    hi = mid
                else:
                    best, lo = r, max(r["clearance"], mid)
    out = {"label": setup.label, "found": best is not None, "best_clearance_m": None, "search_clearance_m": None,
           "time_to_goal_s": None, "time_limit_s": float(limit), "controls": [], "ride": [], "thresholds": tried}
    if best is not None:
        states = integrate(p.start_state, best["controls"], config.stage_s, config.dt, config.limits)
        lat = (states[:, :2] - p.start) @ np.array([-p.u[1], p.u[0]])
        out.update({"search_clearance_m": best["clearance"], "best_clearance_m": best["clearance"],
                    "time_to_goal_s": best["time"], "controls": np.round(best["controls"], 4).tolist(),
                    "ride": np.round(np.column_stack([config.dt * np.arange(len(states)), states]), 4).tolist(),
                    "v_min_mps": float(states[:, 3].min()), "v_max_mps": float(states[:, 3].max()),
                    "max_lateral_m": float(np.abs(lat).max())})
        if verify:
            ev = evaluate_ride(setup, p.start_state, best["controls"], limit, lookup, config)
            out.update({"best_clearance_m": ev["body_clearance_m"], "verified_lookup_clearance_m":
                        ev["lookup_clearance_m"], "verified_reached": ev["reached"], "verified_inside": ev["inside"],
                        "verified_crosses_line_at_s": ev["crosses_line_at_s"]})
    out["seconds"] = _time.perf_counter() - t_begin
    return out


def bound_class(result: dict) -> str:
    """A failed closed-loop ride's class from its window's ``clairvoyant_bound`` result."""
    if result.get("found"):
        return f"a clean ride existed (best clearance {result['best_clearance_m']:.2f} m)"
    return "none found"
