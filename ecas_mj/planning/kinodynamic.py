"""A receding-horizon search over the scooter's own kinematics among the predicted pedestrians.

The time-aware planner offers the speed plan a fixed list of geometries (its path, lane shifts) and
times each; where a ride exists only as a crawl followed by a sharp cut through a gap, or as a
shift that starts late, none of the geometries is it. Here the geometry and the timing are one
search, over what the scooter can ride:

    state   x, y (rear axle), yaw, speed v, path curvature kappa
    inputs  per stage (``stage_s``, 0.4 s: one re-plan), constant: an acceleration a from
            ``accelerations_mps2`` and a curvature rate q as a fraction of its limit (``curvature_rates``)
    model   per substep h (``substep_s``, 0.1 s: where every conflict and edge is checked):
              a is clipped to the lean-braking limit (no braking harder than ``lean_brake_mps2`` while
              the lean atan(v^2 kappa / g) exceeds ``lean_brake_rad``) and to the push-off limit
              (below ``pushoff_speed_mps`` at most ``pushoff_accel_mps2``);
              v' = clip(v + a h, 0, v_top)
              kappa' = clip(kappa + q q_max(v) h, +-min(max_curvature, lateral_accel / v'^2))
                  q_max(v) = min(curvature_rate_max, max(curvature_rate_per_m v, curvature_rate_rest),
                                 lateral_jerk / v^2)
              yaw' = yaw + mean(v) kappa' h, x, y move mean(v) h along the mean heading
            (``ecas_mj.planning.rideable``'s limits: curvature, curvature per metre, lateral acceleration)

The cost of a ride is, per substep at t s ahead (nothing once the rear axle has crossed the finish
line with both wheels inside the area, ``edge_line_hard_m`` from its edges: the ride is over there; a ride whose
front wheel is in the kerb as the rear axle crosses the line goes on, r = 0)::

    h [ w_time + w_progress r                             r: m still to the finish line
      + w_accel a^2 + w_curvature_rate q^2 + w_lateral (v^2 kappa)^2 + w_crawl [0 < v < crawl_speed]
      + w_clear (max(0, d_soft(t) - d) / (d_soft(t) - d_hard(t)))^2
      + C exp(-t / forbidden_decay) (1 + w_depth (d_hard(t) - d) / d_hard(t))   if d < d_hard(t)
      + w_edge max(0, edge_soft - e)^2 + C (1 + w_depth (edge_hard - e) / edge_hard) [e < edge_hard]
      + C [e_foot < foot_edge_hard] ]

with d the body-to-body clearance of the footprint (discs along the deck and rider, the rider's
shifted sideways by the lean, and the foot below ``foot_speed_mps`` on either side) to every
pedestrian's body (``PEDESTRIAN_RADIUS``) where the prediction puts them (linear between its steps,
constant velocity past them), d_hard(t) = hard_clearance_m + hard_growth_mps t and d_soft(t) =
d_hard(t) + soft_clearance_m + error_growth_mps t (the prediction's measured p90 error grows about
0.3 m per second ahead, BENCHMARKS "Error by time ahead"), e the wheels' distance to the drivable
area's edges (``edge_line_hard_m`` instead of edge_hard for a wheel past the finish line), e_foot the
foot's. A wheel inside the edge's margin costs the more the deeper it is, as a pedestrian does: issue
#22, with the pedestrians predicted to walk into the scooter wherever it stopped (every ride forbidden),
the search chose a turn through the kerb (a wheel 0.75 m past it, as forbidden per second as one grazing
the margin) over a stop short of it, and the scooter rode into the kerb at 1.6 m/s and fell
(students003 at 148.3 s, pedestrians reacting); cornered at walking pace, it crept on into the kerb.
Beyond the horizon a cost to go::

    (w_time + w_progress r / 2) T

with T the time to ride the shortest forward ride to the line from the node's pose, speeding up at
``accel_ref_mps2`` from its speed to v_ref (the integral of r over T, were the speed constant, is r T / 2).
The shortest rides are a field computed once per run (``_line_field``): over cells of ``field_cell_m`` and
``field_headings`` heading bins, straight steps and full-lock arcs, both wheels kept inside the area's edges
(``edge_hard_m``, ``edge_line_hard_m`` past the line), read bilinearly between cell centres. A pose from which
no such ride exists (a scooter that cannot turn on the spot, facing a kerb short of the line where it meets
that kerb) costs the time along the axis from the speed towards it plus ``corner_cost``.

The search is a beam search: every stage, each of ``beam`` nodes is expanded by every input, the
children ranked by cost so far plus cost to go (ties by the order of the nodes and inputs), one per cell of
(x, y, yaw, v) kept (``cell_*``; below 0.05 m/s a cell of its own: a start from rest is not merged into the rest),
the best ``beam`` of those go on. A node past the finish line costs nothing more: it has one child, straight on
at its speed. Each pedestrian is checked only where some child of a node can reach the soft band (a shortlist
per node and substep), and costs only within it. The previous plan's inputs, shifted by the time since, are
replayed from the new state as one lineage that is always kept (the warm start). The best ride
at the horizon is the plan; its first re-plan period is what gets ridden.

Its reference is the ride itself (``ride_reference``): points every ``spacing_m`` of arc length (two
at each wait: where it comes to rest and just past, the time jumping between), with the ride's
yaw, speed, curvature and time, then straight on along the last heading for ``extend_m``; the
tracker follows it by the clock.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from numba import njit

from ecas_mj import geometry
from ecas_mj.data import DT
from ecas_mj.planning.base import PlanResult, check_prediction, predicted_positions
from ecas_mj.types import PEDESTRIAN_RADIUS, SPEED_LIMIT, Reference

G = 9.81  # m/s^2


@dataclass(frozen=True)
class KinodynamicConfig:
    """The kinodynamic search's model, footprint, margins, weights and beam (SI units)."""

    stage_s: float = 0.4  # s, inputs are constant over a stage (a re-plan period: the warm start shifts by stages)
    substep_s: float = 0.1  # s, integration step, where every conflict and edge is checked
    horizon_s: float = 6.0  # s (past the prediction's 4.8 s: constant velocity)
    beam: int = 160  # nodes kept per stage
    accelerations_mps2: tuple[float, ...] = (-3.0, -1.5, -0.5, 0.0, 0.5, 1.0)  # m/s^2, the inputs
    curvature_rates: tuple[float, ...] = (-1.0, -0.4, 0.0, 0.4, 1.0)  # fractions of q_max(v), the inputs
    # --- what the scooter can ride (``planning.rideable``'s limits, the rider's lean braking)
    max_curvature: float = 0.38  # 1/m, a 2.6 m radius (full lock: 2.4 m)
    curvature_rate_per_m: float = 0.5  # 1/m per m ridden: the lean has to follow the handlebar
    curvature_rate_rest_mps: float = 0.2  # 1/(m s), at walking pace and below (the handlebar turns anyway)
    curvature_rate_max: float = 0.9  # 1/(m s), the fastest the curvature changes at any speed
    lateral_accel_mps2: float = 1.5  # m/s^2, v^2 |kappa| at most this
    lateral_jerk_mps3: float = 8.0  # m/s^3, v^2 |d kappa / dt| at most this: the lean follows the turn at a
    # finite rate (binding above 3.2 m/s; tuned in the closed loop, BENCHMARKS "The kinodynamic planner")
    lean_brake_rad: float = 0.08  # rad, leaning more than this the rider brakes at most ...
    lean_brake_mps2: float = 1.5  # m/s^2 ... this hard
    pushoff_speed_mps: float = 0.75  # m/s, below this (pushing off with a foot) the scooter speeds up ...
    pushoff_accel_mps2: float = 0.5  # m/s^2 ... at most this much
    # --- the footprint, scooter frame (x forward from the rear axle, y left)
    disc_x_m: tuple[float, ...] = (0.0, 0.3, 0.6, 0.9)  # m, discs along the deck and rider ...
    disc_radius_m: float = 0.36  # m ... of this radius: they cover the capsule of types.FOOTPRINT_*
    disc_lean_height_m: tuple[float, ...] = (0.3, 1.2, 1.2, 0.8)  # m, each disc's height: it shifts by
    # height x sin(lean) towards the inside of a turn (the rider's shoulders, the handlebar)
    foot_speed_mps: float = 1.6  # m/s, below this a foot is down or on its way (the rider's v_foot_up) ...
    foot_x_m: float = 0.3  # m ... here along the deck ...
    foot_y_m: float = 0.38  # m ... this far to the side (either: the lean decides which) ...
    foot_radius_m: float = 0.1  # m ... of this size
    # --- the margins (body-to-body) and the cost
    hard_clearance_m: float = 0.2  # m, closer than this to a pedestrian is forbidden ...
    hard_growth_mps: float = 0.05  # m/s ... growing by this per second ahead
    soft_clearance_m: float = 0.5  # m, beyond the forbidden distance, closer than this costs ...
    error_growth_mps: float = 0.3  # m/s ... a band that widens with the prediction's p90 error per second ahead
    w_progress: float = 1.0  # per m still to the finish line per s
    w_time: float = 5.0  # per s before the finish line (the distance term fades near it: this one does not,
    # so that a wait close to the line is not cheaper than going)
    w_accel: float = 0.3  # per (m/s^2)^2 per s
    w_curvature_rate: float = 6.0  # per (1/(m s))^2 per s
    w_lateral: float = 0.5  # per (m/s^2)^2 per s of lateral acceleration v^2 kappa (weaving at speed)
    w_clear: float = 20.0  # per s at the forbidden distance, falling quadratically to 0 at the soft one (a
    # band that widens with time ahead costs less per metre there: the prediction is less sure)
    w_crawl: float = 1.0  # per s rolling (not at rest) slower than crawl_speed_mps
    crawl_speed_mps: float = 1.0  # m/s
    collision_cost: float = 4e4  # per s forbidden ...
    forbidden_decay_s: float = 2.0  # ... times exp(-t / this) for a pedestrian at t s ahead (the edges: no decay)
    forbidden_depth_weight: float = 3.0  # ... times 1 + this x how deep inside (the deeper, the worse; a wheel
    # within edge_hard_m of an edge: how far within, over edge_hard_m)
    accel_ref_mps2: float = 1.0  # m/s^2, the speed-up the cost to go assumes
    corner_cost: float = 200.0  # added to the cost to go of a node from which the field below has no forward ride
    # to the line (cornered: facing a kerb short of it; a wait there only puts off the kerb past the horizon)
    field_cell_m: float = 0.25  # m, the cost to go's field of shortest rides to the line: its cells ...
    field_headings: int = 32  # ... and heading bins (one full-lock arc turns one bin)
    # --- the drivable area's edges
    wheel_points_m: tuple[float, ...] = (0.0, 0.98)  # m along the deck: rear and front tyre contacts
    edge_hard_m: float = 0.45  # m, a wheel closer than this to an edge is forbidden
    edge_line_hard_m: float = 0.2  # m, the same for a wheel already past the finish line (the front one as the rear
    # axle crosses: the line may meet the area's edge at a slant)
    edge_soft_m: float = 1.0  # m, closer than this costs w_edge per m^2 per s
    w_edge: float = 20.0  # per m^2 per s a wheel comes closer than edge_soft_m to an edge
    foot_edge_hard_m: float = 0.1  # m, the foot (below foot_speed_mps) closer than this to an edge is forbidden
    # --- the beam's cells: one node per cell goes on
    cell_xy_m: float = 0.3  # m
    cell_yaw_rad: float = 0.12  # rad
    cell_speed_mps: float = 0.4  # m/s
    # --- the reference
    spacing_m: float = 0.25  # m between reference points
    extend_m: float = 3.0  # m, straight on past the ride's end along its last heading
    prediction_dt_s: float = DT  # s between predicted steps, step j at (j + 1) dt

    def __post_init__(self) -> None:
        for name in ("stage_s", "substep_s", "horizon_s", "max_curvature", "curvature_rate_per_m",
                     "curvature_rate_rest_mps", "curvature_rate_max", "lateral_accel_mps2", "disc_radius_m",
                     "cell_xy_m", "cell_yaw_rad", "cell_speed_mps", "spacing_m", "prediction_dt_s", "accel_ref_mps2"):
            if not getattr(self, name) > 0:
                raise ValueError(f"KinodynamicConfig.{name} must be positive, got {getattr(self, name)}")
        ratio = self.stage_s / self.substep_s
        if abs(ratio - round(ratio)) > 1e-9:
            raise ValueError(f"KinodynamicConfig: stage_s {self.stage_s} must be a multiple of substep_s {self.substep_s}")
        if isinstance(self.beam, bool) or not isinstance(self.beam, int) or self.beam < 1:
            raise ValueError(f"KinodynamicConfig.beam must be an integer >= 1, got {self.beam!r}")
        if not self.accelerations_mps2 or not self.curvature_rates or 0.0 not in self.accelerations_mps2 \
                or 0.0 not in self.curvature_rates:
            raise ValueError("KinodynamicConfig: the inputs must include a = 0 and q = 0")
        if any(abs(q) > 1 for q in self.curvature_rates):
            raise ValueError(f"KinodynamicConfig.curvature_rates are fractions in [-1, 1], got {self.curvature_rates}")
        if len(self.disc_x_m) != len(self.disc_lean_height_m) or not self.disc_x_m:
            raise ValueError("KinodynamicConfig: disc_x_m and disc_lean_height_m must be as long, and not empty")


@dataclass(frozen=True, eq=False)
class Ride:
    """A ride of the model, every substep from now (K S + 1 samples)."""

    t: np.ndarray  # s
    x: np.ndarray  # m
    y: np.ndarray  # m
    yaw: np.ndarray  # rad
    v: np.ndarray  # m/s
    kappa: np.ndarray  # 1/m
    a: np.ndarray  # m/s^2, the acceleration applied over each substep (K S,)
    controls: np.ndarray  # (K,) input indices (acceleration index x len(curvature_rates) + rate index)


@njit(cache=True, inline="always")
def _q_max(v, lim):
    """1/(m s), the fastest the curvature may change at speed v (module docstring)."""
    return min(lim[4], max(lim[2] * v, lim[3]), lim[10] / max(v * v, 1e-9))


@njit(cache=True, inline="always")
def _turn(cy, sy, angle):
    """The cosine and sine of a heading whose cosine and sine are (cy, sy), turned by ``angle`` rad. A substep's turn
    is small: below 0.05 rad the turn's cosine and sine come from their series (to 1e-19, no libm call; the
    search's trigonometry was a third of its time without pedestrians)."""
    if abs(angle) < 0.05:
        a2 = angle * angle
        c = 1.0 - a2 / 2.0 * (1.0 - a2 / 12.0 * (1.0 - a2 / 30.0 * (1.0 - a2 / 56.0)))
        s = angle * (1.0 - a2 / 6.0 * (1.0 - a2 / 20.0 * (1.0 - a2 / 42.0 * (1.0 - a2 / 72.0))))
    else:
        c, s = math.cos(angle), math.sin(angle)
    return cy * c - sy * s, sy * c + cy * s


@njit(cache=True, inline="always")
def _substep(x, y, yaw, cy, sy, v, k, a, qf, h, lim):
    """One substep of the model (module docstring): the new (x, y, yaw, cos yaw, sin yaw, v, kappa) and the applied
    acceleration. lim: v_top, max curvature, curvature rate per m, at rest, at most, lateral acceleration, the lean
    braking's lateral acceleration and braking, the push-off's speed and acceleration, the lateral jerk."""
    if v * v * abs(k) > lim[6] and a < -lim[7]:
        a = -lim[7]
    if v < lim[8] and a > lim[9]:
        a = lim[9]
    v1 = min(max(v + a * h, 0.0), lim[0])
    k1 = k + qf * _q_max(v, lim) * h
    k_lim = min(lim[1], lim[5] / max(v1 * v1, 1e-9))
    k1 = min(max(k1, -k_lim), k_lim)
    vm = 0.5 * (v + v1)
    dyaw = vm * k1 * h
    cm, sm = _turn(cy, sy, 0.5 * dyaw)  # the mean heading
    cy1, sy1 = _turn(cm, sm, 0.5 * dyaw)
    return x + vm * h * cm, y + vm * h * sm, yaw + dyaw, cy1, sy1, v1, k1, a


@njit(cache=True)
def _rollout(x, y, yaw, v, k, controls, A, Q, S, h, lim):
    """The ride of input indices ``controls`` (K,) from (x, y, yaw, v, k): (K S + 1, 6) rows of
    t, x, y, yaw, v, kappa and the applied accelerations (K S,)."""
    K = controls.size
    out = np.empty((K * S + 1, 6))
    acc = np.empty(K * S)
    out[0] = (0.0, x, y, yaw, v, k)
    cy, sy = math.cos(yaw), math.sin(yaw)
    nq = Q.size
    m = 0
    for st in range(K):
        a, qf = A[controls[st] // nq], Q[controls[st] % nq]
        for _ in range(S):
            x, y, yaw, cy, sy, v, k, a_eff = _substep(x, y, yaw, cy, sy, v, k, a, qf, h, lim)
            acc[m] = a_eff
            m += 1
            out[m] = (m * h, x, y, yaw, v, k)
    return out, acc


@njit(cache=True, inline="always")
def _edge_distance(px, py, normals, offsets):
    """m from (px, py) to the nearest edge of the drivable area (negative outside)."""
    e_p = np.inf
    for e in range(offsets.size):
        e_p = min(e_p, offsets[e] - normals[e, 0] * px - normals[e, 1] * py)
    return e_p


@njit(cache=True)
def _line_field(normals, offsets, gx, gy, ax, ay, x0, y0, cell, nx, ny, nh, k_max, front, margin, margin_line):
    """(nx, ny, nh) m: the shortest forward ride, of straight steps and full-lock arcs (one heading bin each),
    from a cell's centre at a heading bin to across the finish line with both wheels inside the area's edges
    (``margin``; ``margin_line`` for a wheel past the line); inf where there is none (cornered)."""
    V = np.full((nx, ny, nh), np.inf)
    dh = 2.0 * math.pi / nh
    step = dh / k_max  # m: an arc at full lock turns one heading bin
    ok = np.zeros((nx, ny, nh), dtype=np.bool_)
    for i in range(nx):
        for j in range(ny):
            cx, cy = x0 + (i + 0.5) * cell, y0 + (j + 0.5) * cell
            past = (cx - gx) * ax + (cy - gy) * ay >= 0.0
            e_r = _edge_distance(cx, cy, normals, offsets)
            for k in range(nh):
                fx, fy = cx + front * math.cos(k * dh), cy + front * math.sin(k * dh)
                e_f = _edge_distance(fx, fy, normals, offsets)
                f_past = (fx - gx) * ax + (fy - gy) * ay >= 0.0
                if e_r >= (margin_line if past else margin) and e_f >= (margin_line if f_past else margin):
                    ok[i, j, k] = True
                    if past:
                        V[i, j, k] = 0.0
    # each primitive's displacement from heading bin k: an arc's chord at the mean heading (turn -1, +1), or
    # straight on (turn 0)
    chord = 2.0 / k_max * math.sin(0.5 * dh)
    move = np.empty((nh, 3, 2))
    for k in range(nh):
        for turn in (-1, 0, 1):
            length, heading = (step, k * dh) if turn == 0 else (chord, (k + 0.5 * turn) * dh)
            move[k, turn + 1, 0], move[k, turn + 1, 1] = length * math.cos(heading), length * math.sin(heading)
    for sweep in range(400):
        changed = False
        for i in range(nx):
            for j in range(ny):
                cx, cy = x0 + (i + 0.5) * cell, y0 + (j + 0.5) * cell
                for k in range(nh):
                    if not ok[i, j, k] or V[i, j, k] == 0.0:
                        continue
                    best = V[i, j, k]
                    for turn in (-1, 0, 1):
                        ex, ey = cx + move[k, turn + 1, 0], cy + move[k, turn + 1, 1]
                        ie, je = int(math.floor((ex - x0) / cell)), int(math.floor((ey - y0) / cell))
                        if ie < 0 or je < 0 or ie >= nx or je >= ny:
                            continue
                        ke = (k + turn) % nh
                        if not ok[ie, je, ke]:
                            continue
                        cand = step + V[ie, je, ke]
                        if cand < best - 1e-9:
                            best = cand
                    if best < V[i, j, k]:
                        V[i, j, k] = best
                        changed = True
        if not changed:
            break
    return V


@njit(cache=True)
def _cost_to_go(x, y, yaw, v, done, gx, gy, ax, ay, v_ref, acc_ref, w_prog, w_time, corner, field, grid):
    """The cost to go past the horizon: (w_time + w_progress r / 2) T, T the time to ride the field's shortest
    ride to the line (``_line_field``) speeding up at acc_ref to v_ref from the present speed; where the field
    has none (cornered, or off its grid), the time along the axis from the speed towards it, plus ``corner``."""
    if done:
        return 0.0
    r = max((gx - x) * ax + (gy - y) * ay, 0.0)
    nh = field.shape[2]
    k = int(round(yaw / (2.0 * math.pi / nh))) % nh
    # bilinear between the four nearest cell centres at the nearest heading bin (all four must have a ride)
    u, w = (x - grid[0]) / grid[2] - 0.5, (y - grid[1]) / grid[2] - 0.5
    i, j = int(math.floor(u)), int(math.floor(w))
    dist = np.inf
    if 0 <= i and 0 <= j and i + 1 < field.shape[0] and j + 1 < field.shape[1]:
        fu, fw = u - i, w - j
        dist = ((1.0 - fu) * (1.0 - fw) * field[i, j, k] + fu * (1.0 - fw) * field[i + 1, j, k]
                + (1.0 - fu) * fw * field[i, j + 1, k] + fu * fw * field[i + 1, j + 1, k])
    cornered = not dist < np.inf
    if cornered:
        cs, sn = math.cos(yaw), math.sin(yaw)
        dist = r
        v_eff = min(max(v * (cs * ax + sn * ay), 0.0), v_ref)
    else:
        v_eff = min(max(v, 0.0), v_ref)
    run_up = (v_ref * v_ref - v_eff * v_eff) / (2.0 * acc_ref)
    if dist >= run_up:
        T = (v_ref - v_eff) / acc_ref + (dist - run_up) / v_ref
    else:
        T = (math.sqrt(v_eff * v_eff + 2.0 * acc_ref * dist) - v_eff) / acc_ref
    out = (w_time + 0.5 * w_prog * r) * T
    if cornered:
        out += corner
    return out


@njit(cache=True)
def _search(x0, y0, yaw0, v0, k0, P, normals, offsets, A, Q, K, S, h, B, warm, lim, disc_x, disc_h, foot, margin,
            weights, goal, cells, field, grid):
    """The beam search (module docstring). P (N, K S + 1, 2): the pedestrians at every substep.
    Returns the best ride's input indices (K,), its cost and its smallest clearance to a pedestrian within the
    soft band (m; inf: nobody came that close)."""
    U = A.size * Q.size
    nq = Q.size
    gx, gy, ax, ay, v_ref = goal[0], goal[1], goal[2], goal[3], goal[4]
    hard0, hard_g, soft0, err_g, ped_r = margin[0], margin[1], margin[2], margin[3], margin[4]
    w_prog, w_acc, w_q, w_clear, w_crawl, crawl_v = weights[0], weights[1], weights[2], weights[3], weights[4], weights[5]
    coll, decay, depth, acc_ref = weights[6], weights[7], weights[8], weights[9]
    w_edge, edge_soft, edge_hard, foot_hard = weights[10], weights[11], weights[12], weights[13]
    wheel0, wheel1, w_time, edge_line, w_lat = weights[14], weights[15], weights[16], weights[17], weights[18]
    corner = weights[19]
    foot_v, foot_x, foot_y, foot_r = foot[0], foot[1], foot[2], foot[3]
    disc_r = foot[4]
    N = P.shape[0]
    stay = int(np.argmin(np.abs(A))) * nq + int(np.argmin(np.abs(Q)))  # a = 0, q = 0
    # the widest reach of the footprint from the rear axle at any lean the model allows (|v^2 kappa| <= the
    # lateral acceleration limit) with the foot down: the pedestrians' shortlist per parent below
    shift_max = math.sin(math.atan(lim[5] / G)) + 1e-9
    reach_max = math.hypot(foot_x, foot_y) + foot_r
    for i in range(disc_x.size):
        reach_max = max(reach_max, math.hypot(disc_x[i], disc_h[i] * shift_max) + disc_r)
    near = np.empty((S, max(N, 1)), dtype=np.int64)
    n_near = np.zeros(S, dtype=np.int64)
    # the beam: state and cost per node, and per stage each node's parent and input
    bx, by, byaw, bv, bk = np.empty(B), np.empty(B), np.empty(B), np.empty(B), np.empty(B)
    bcy, bsy = np.empty(B), np.empty(B)  # cos and sin of the heading, carried
    bg, bclr = np.empty(B), np.empty(B)
    bdone = np.zeros(B, dtype=np.bool_)
    bx[0], by[0], byaw[0], bv[0], bk[0], bg[0], bclr[0] = x0, y0, yaw0, v0, k0, 0.0, np.inf
    bcy[0], bsy[0] = math.cos(yaw0), math.sin(yaw0)
    n_beam = 1
    parent = np.zeros((K, B), dtype=np.int64)
    ctrl = np.zeros((K, B), dtype=np.int64)
    C = B * U
    cx, cy, cyaw, cv, ck = np.empty(C), np.empty(C), np.empty(C), np.empty(C), np.empty(C)
    ccy, csy = np.empty(C), np.empty(C)
    cg, cf, cclr = np.empty(C), np.empty(C), np.empty(C)
    cdone = np.zeros(C, dtype=np.bool_)
    table_size = 1
    while table_size < 4 * B:  # at most B keys go in
        table_size *= 2
    table = np.empty(table_size, dtype=np.int64)
    nx_, ny_, nyaw, nv_ = np.empty(B), np.empty(B), np.empty(B), np.empty(B)
    ncy, nsy = np.empty(B), np.empty(B)
    nk, ng, nclr = np.empty(B), np.empty(B), np.empty(B)
    ndone = np.zeros(B, dtype=np.bool_)
    for st in range(K):
        n_child = n_beam * U
        for b in range(n_beam):
            # who can come within any child's reach this stage: a child's rear axle is at most (j + 1) h v_top
            # from its parent's after substep j, so a pedestrian farther than that plus the widest reach from the
            # parent is skipped by every child (the same sums, in the same order); a node past the line checks nobody
            for j in range(S if not bdone[b] else 0):
                m = st * S + j + 1
                bound = reach_max + ped_r + hard0 + soft0 + (hard_g + err_g) * (m * h) + (j + 1) * h * lim[0] + 1e-6
                cnt = 0
                for n in range(N):
                    dx, dy = P[n, m, 0] - bx[b], P[n, m, 1] - by[b]
                    if dx * dx + dy * dy <= bound * bound:
                        near[j, cnt] = n
                        cnt += 1
                n_near[j] = cnt
            for u in range(U):
                c = b * U + u
                if bdone[b] and u != stay:  # past the line nothing costs any more: one child, straight on
                    cf[c] = np.inf
                    continue
                a, qf = A[u // nq], Q[u % nq]
                x, y, yaw, cs, sn, v, k = bx[b], by[b], byaw[b], bcy[b], bsy[b], bv[b], bk[b]
                g, clr_min, done = bg[b], bclr[b], bdone[b]
                for j in range(S):
                    x, y, yaw, cs, sn, v, k, a_eff = _substep(x, y, yaw, cs, sn, v, k, a, qf, h, lim)
                    if done:
                        continue
                    m = st * S + j + 1
                    t = m * h
                    r = (gx - x) * ax + (gy - y) * ay
                    # the wheels' distances to the area's edges: where the ride ends, and what it costs
                    rx, ry, fx_w, fy_w = x + wheel0 * cs, y + wheel0 * sn, x + wheel1 * cs, y + wheel1 * sn
                    e_rear = _edge_distance(rx, ry, normals, offsets)
                    e_front = _edge_distance(fx_w, fy_w, normals, offsets)
                    e_w = min(e_rear, e_front)
                    if r <= 0.0:
                        # over the line with both wheels inside the area (edge_line_hard_m): the ride is over. A
                        # wheel short of that margin is in (or through) the kerb, where the rear axle does not get
                        # to the line: the ride goes on, and costs
                        if e_w >= edge_line:
                            done = True
                            continue
                        r = 0.0
                    q_rate = qf * _q_max(v, lim)
                    lat_acc = v * v * k
                    g += h * (w_time + w_prog * r + w_acc * a_eff * a_eff + w_q * q_rate * q_rate + w_lat * lat_acc * lat_acc)
                    if 1e-6 < v < crawl_v:
                        g += h * w_crawl
                    # the edges: the wheels short of their margin (past the finish line, the front wheel as the rear
                    # crosses, a smaller one: the line may meet the area's edge at a slant), and the foot when down
                    short = (e_rear < (edge_line if (gx - rx) * ax + (gy - ry) * ay < 0.0 else edge_hard)
                             or e_front < (edge_line if (gx - fx_w) * ax + (gy - fy_w) * ay < 0.0 else edge_hard))
                    if e_w < edge_soft:
                        g += h * w_edge * (edge_soft - e_w) ** 2
                    if short:
                        # the deeper into the margin, the worse (as for a pedestrian): a ride through the
                        # kerb is not as cheap as one that grazes the margin
                        g += h * coll * (1.0 + depth * max(edge_hard - e_w, 0.0) / edge_hard)
                    footing = v < foot_v
                    if footing:
                        e_f = np.inf
                        for side in (-1.0, 1.0):
                            e_f = min(e_f, _edge_distance(x + foot_x * cs - side * foot_y * sn,
                                                          y + foot_x * sn + side * foot_y * cs, normals, offsets))
                        if e_f < foot_hard:
                            g += h * coll
                    # the pedestrians
                    if n_near[j] == 0:
                        continue
                    hard = hard0 + hard_g * t
                    soft = hard + soft0 + err_g * t
                    reach = reach_max + ped_r + soft  # farther from the rear axle: outside the soft band
                    band_disc = (soft + ped_r + disc_r) ** 2  # a disc's centre farther than this: outside it
                    band_foot = (soft + ped_r + foot_r) ** 2
                    shift = np.nan  # sin(lean), once someone is within reach
                    for i_near in range(n_near[j]):
                        n = near[j, i_near]
                        dx, dy = P[n, m, 0] - x, P[n, m, 1] - y
                        if dx * dx + dy * dy > reach * reach:
                            continue
                        if shift != shift:
                            z = v * v * k / G
                            shift = z / math.sqrt(1.0 + z * z)
                        fx, fy = cs * dx + sn * dy, -sn * dx + cs * dy
                        sq = np.inf
                        for i in range(disc_x.size):
                            ex, ey = fx - disc_x[i], fy - disc_h[i] * shift
                            sq = min(sq, ex * ex + ey * ey)
                        sq_f = np.inf
                        if footing:
                            ex, ey = fx - foot_x, abs(fy) - foot_y
                            sq_f = ex * ex + ey * ey
                        if sq >= band_disc and sq_f >= band_foot:
                            continue
                        d = min(math.sqrt(sq) - disc_r, math.sqrt(sq_f) - foot_r) - ped_r
                        clr_min = min(clr_min, d)
                        if d < soft:
                            g += h * w_clear * ((soft - d) / (soft - hard)) ** 2
                        if d < hard:
                            g += h * coll * math.exp(-t / decay) * (1.0 + depth * (hard - d) / hard)
                cx[c], cy[c], cyaw[c], cv[c], ck[c], cg[c], cclr[c], cdone[c] = x, y, yaw, v, k, g, clr_min, done
                ccy[c], csy[c] = cs, sn
                cf[c] = g + _cost_to_go(x, y, yaw, v, done, gx, gy, ax, ay, v_ref, acc_ref, w_prog, w_time, corner,
                                        field, grid)
        # the next beam: the warm lineage first, then the best child of each cell
        order = np.argsort(cf[:n_child], kind="mergesort")
        table[:] = -1
        taken = 0
        first = -1
        if warm[st] >= 0 and n_beam > 0:
            first = stay if bdone[0] else warm[st]  # node 0 is the warm lineage
        if first >= 0:
            c = first
            nx_[0], ny_[0], nyaw[0], nv_[0], nk[0], ng[0], nclr[0], ndone[0] = \
                cx[c], cy[c], cyaw[c], cv[c], ck[c], cg[c], cclr[c], cdone[c]
            ncy[0], nsy[0] = ccy[c], csy[c]
            parent[st, 0], ctrl[st, 0] = c // U, c % U
            taken = 1
        for o in range(n_child):
            if taken >= B:
                break
            c = order[o]
            if cf[c] == np.inf:  # not offered (and all after it)
                break
            if c == first:
                continue
            iv = np.int64(math.floor(cv[c] / cells[2])) * 2 + np.int64(cv[c] < 0.05)  # at rest: a cell of its own
            key = (np.int64(math.floor(cx[c] / cells[0])) * 73856093) ^ (np.int64(math.floor(cy[c] / cells[0])) * 19349663) \
                ^ (np.int64(math.floor(cyaw[c] / cells[1])) * 83492791) ^ (iv * 2654435761) ^ np.int64(cdone[c])
            slot = key & (table_size - 1)
            dup = False
            while table[slot] != -1:
                if table[slot] == key:
                    dup = True
                    break
                slot = (slot + 1) & (table_size - 1)
            if dup:
                continue
            table[slot] = key
            nx_[taken], ny_[taken], nyaw[taken], nv_[taken], nk[taken], ng[taken], nclr[taken], ndone[taken] = \
                cx[c], cy[c], cyaw[c], cv[c], ck[c], cg[c], cclr[c], cdone[c]
            ncy[taken], nsy[taken] = ccy[c], csy[c]
            parent[st, taken], ctrl[st, taken] = c // U, c % U
            taken += 1
        n_beam = taken
        bx[:n_beam], by[:n_beam], byaw[:n_beam], bv[:n_beam], bk[:n_beam] = \
            nx_[:n_beam], ny_[:n_beam], nyaw[:n_beam], nv_[:n_beam], nk[:n_beam]
        bcy[:n_beam], bsy[:n_beam] = ncy[:n_beam], nsy[:n_beam]
        bg[:n_beam], bclr[:n_beam], bdone[:n_beam] = ng[:n_beam], nclr[:n_beam], ndone[:n_beam]
    best, best_f = 0, np.inf
    for b in range(n_beam):
        f = bg[b] + _cost_to_go(bx[b], by[b], byaw[b], bv[b], bdone[b], gx, gy, ax, ay, v_ref, acc_ref, w_prog, w_time,
                                corner, field, grid)
        if f < best_f:
            best, best_f = b, f
    controls = np.empty(K, dtype=np.int64)
    b = best
    for st in range(K - 1, -1, -1):
        controls[st] = ctrl[st, b]
        b = parent[st, b]
    return controls, best_f, bclr[best]


def _warm_index(warm: np.ndarray | None, K: int, stay: int) -> np.ndarray:
    """(K,) the warm lineage's input per stage as child indices of node 0 (-1: none)."""
    out = np.full(K, -1, dtype=np.int64)
    if warm is None:
        return out
    n = min(K, warm.size)
    out[:n] = warm[:n]
    out[n:] = stay
    return out


class KinodynamicPlanner:
    """The search with its warm start: built once per run, ``plan`` once per re-plan (module docstring)."""

    def __init__(self, config: KinodynamicConfig, goal: np.ndarray, axis: np.ndarray, bounds: np.ndarray):
        self.config = config
        self.goal = np.asarray(goal, dtype=np.float64)
        axis = np.asarray(axis, dtype=np.float64)
        self.axis = axis / max(float(np.hypot(*axis)), 1e-12)
        self.normals, self.offsets = geometry.halfplanes(geometry.convex_polygon(bounds))
        c = config
        self.A = np.asarray(c.accelerations_mps2, dtype=np.float64)
        self.Q = np.asarray(c.curvature_rates, dtype=np.float64)
        self.S = int(round(c.stage_s / c.substep_s))
        self.K = max(1, int(round(c.horizon_s / c.stage_s)))
        self.stay = int(np.argmin(np.abs(self.A))) * self.Q.size + int(np.argmin(np.abs(self.Q)))  # a = 0, q = 0
        # the shortest forward ride to the line from every cell and heading (the cost to go's distance): the
        # area and the line are fixed for a run
        corners = np.asarray(bounds, dtype=np.float64).reshape(-1, 2)
        lo, hi = corners.min(axis=0), corners.max(axis=0)
        n = np.maximum(np.ceil((hi - lo) / c.field_cell_m).astype(int), 1)
        self.grid = np.array([lo[0], lo[1], c.field_cell_m])
        self.field = _line_field(self.normals, self.offsets, self.goal[0], self.goal[1], self.axis[0], self.axis[1],
                                 lo[0], lo[1], c.field_cell_m, int(n[0]), int(n[1]), int(c.field_headings),
                                 c.max_curvature, c.wheel_points_m[-1], c.edge_hard_m, c.edge_line_hard_m)
        self._warm: tuple[float, np.ndarray] | None = None  # (run time, input indices) of the last plan

    def limits(self, v_top: float) -> np.ndarray:
        c = self.config
        return np.array([v_top, c.max_curvature, c.curvature_rate_per_m, c.curvature_rate_rest_mps, c.curvature_rate_max,
                         c.lateral_accel_mps2, G * math.tan(c.lean_brake_rad), c.lean_brake_mps2, c.pushoff_speed_mps,
                         c.pushoff_accel_mps2, c.lateral_jerk_mps3])

    def plan(self, position: np.ndarray, yaw: float, speed: float, curvature: float, prediction: np.ndarray,
             v_ref: float, t: float = 0.0) -> tuple[Ride, dict]:
        """The best ride from the scooter's rear axle ``position`` (2,) m, ``yaw`` rad, ``speed`` m/s and
        path ``curvature`` 1/m among ``prediction`` (N, T, 2) m, at most ``v_ref`` m/s; ``t`` s: the run
        time (the warm start shifts by the stages since the last plan). Returns the ride and an info dict."""
        c = self.config
        t0 = time.perf_counter()
        pred = check_prediction(prediction) if np.size(prediction) else np.zeros((0, 1, 2))
        K, S, h = self.K, self.S, c.substep_s
        v_top = min(float(v_ref), SPEED_LIMIT)
        v0 = min(max(float(speed), 0.0), v_top)
        lim = self.limits(v_top)
        k_lim = min(c.max_curvature, c.lateral_accel_mps2 / max(v0 * v0, 1e-9))
        k0 = float(np.clip(curvature, -k_lim, k_lim))
        times = np.arange(K * S + 1) * h
        P = np.ascontiguousarray(predicted_positions(pred, times, c.prediction_dt_s)) if pred.shape[0] \
            else np.zeros((0, K * S + 1, 2))
        warm = None
        if self._warm is not None:
            shift = int(round((t - self._warm[0]) / c.stage_s))
            if 0 <= shift < K:
                warm = self._warm[1][shift:]
        warm_idx = _warm_index(warm, K, self.stay)
        goal = np.array([self.goal[0], self.goal[1], self.axis[0], self.axis[1], max(v_top, 0.5)])
        margin = np.array([c.hard_clearance_m, c.hard_growth_mps, c.soft_clearance_m, c.error_growth_mps, PEDESTRIAN_RADIUS])
        weights = np.array([c.w_progress, c.w_accel, c.w_curvature_rate, c.w_clear, c.w_crawl, c.crawl_speed_mps,
                            c.collision_cost, c.forbidden_decay_s, c.forbidden_depth_weight, c.accel_ref_mps2, c.w_edge,
                            c.edge_soft_m, c.edge_hard_m, c.foot_edge_hard_m, c.wheel_points_m[0], c.wheel_points_m[-1], c.w_time,
                            c.edge_line_hard_m, c.w_lateral, c.corner_cost])
        foot = np.array([c.foot_speed_mps, c.foot_x_m, c.foot_y_m, c.foot_radius_m, c.disc_radius_m])
        controls, cost, clearance = _search(
            float(position[0]), float(position[1]), float(yaw), v0, k0, P, self.normals, self.offsets, self.A, self.Q,
            K, S, h, int(c.beam), warm_idx, lim, np.asarray(c.disc_x_m, dtype=np.float64),
            np.asarray(c.disc_lean_height_m, dtype=np.float64), foot, margin, weights, goal,
            np.array([c.cell_xy_m, c.cell_yaw_rad, c.cell_speed_mps]), self.field, self.grid)
        rows, acc = _rollout(float(position[0]), float(position[1]), float(yaw), v0, k0, controls, self.A, self.Q, S, h, lim)
        self._warm = (float(t), controls.copy())
        ride = Ride(*rows.T, a=acc, controls=controls)
        info = {"cost": float(cost), "clearance_m": float(clearance), "plan_time_ms": (time.perf_counter() - t0) * 1e3,
                "forbidden": bool(clearance < c.hard_clearance_m)}
        return ride, info

    def reset(self) -> None:
        self._warm = None


def ride_reference(ride: Ride, spacing: float, extend_m: float) -> Reference:
    """The tracker's reference of ``ride`` (module docstring)."""
    ds_f = np.concatenate([[0.0], 0.5 * (ride.v[1:] + ride.v[:-1]) * np.diff(ride.t)])
    s_f = np.cumsum(ds_f)
    length = float(s_f[-1])
    s = np.linspace(0.0, length, max(2, int(math.ceil(length / spacing - 1e-9)) + 1)) if length > 1e-6 else np.zeros(1)
    rest = ride.v < 1e-6
    # each wait as two points: where it comes to rest and a hair on (the time jumps between them)
    starts = np.nonzero(rest[1:] & ~rest[:-1])[0] + 1
    extra = np.concatenate([s_f[starts], s_f[starts] + 0.002])
    s = np.unique(np.concatenate([s, extra[(extra > 0) & (extra < length)]]))
    if s.size > 1:
        s = s[np.concatenate([[True], np.diff(s) > 1e-6])]
    # the time the ride first reaches each point (the last sample short of it: a wait's end)
    i = np.clip(np.searchsorted(s_f, s, side="left"), 1, s_f.size - 1)
    span = np.maximum(s_f[i] - s_f[i - 1], 1e-12)
    w = np.clip((s - s_f[i - 1]) / span, 0.0, 1.0)

    def at(values: np.ndarray) -> np.ndarray:
        return values[i - 1] + w * (values[i] - values[i - 1])

    t, x, y, yaw, v, kappa = (at(a) for a in (ride.t, ride.x, ride.y, ride.yaw, ride.v, ride.kappa))
    t[s <= 0.0], v[0] = 0.0, ride.v[0]
    if s.size == 1:  # at rest for the whole horizon: a stub along the heading to hold the pose
        s, t = np.array([0.0, 0.002]), np.array([0.0, float(ride.t[-1])])
        x = ride.x[0] + s * math.cos(ride.yaw[0])
        y = ride.y[0] + s * math.sin(ride.yaw[0])
        yaw, v, kappa = np.full(2, ride.yaw[0]), np.zeros(2), np.zeros(2)
    if ride.v[-1] < 1e-6 and t[-1] < ride.t[-1]:  # it ends at rest: the wait lasts to the horizon's end
        s = np.append(s, s[-1] + 0.002)
        t = np.append(t, ride.t[-1])
        x, y = np.append(x, x[-1] + 0.002 * math.cos(yaw[-1])), np.append(y, y[-1] + 0.002 * math.sin(yaw[-1]))
        yaw, v, kappa = np.append(yaw, yaw[-1]), np.append(v, 0.0), np.append(kappa, kappa[-1])
    if extend_m > 0:
        n = max(1, int(math.ceil(extend_m / spacing)))
        d = np.arange(1, n + 1) * (extend_m / n)
        v_end = float(ride.v[-1])
        x = np.concatenate([x, x[-1] + d * math.cos(yaw[-1])])
        y = np.concatenate([y, y[-1] + d * math.sin(yaw[-1])])
        t = np.concatenate([t, t[-1] + d / max(v_end, 0.5)])
        s = np.concatenate([s, s[-1] + d])
        yaw = np.concatenate([yaw, np.full(n, yaw[-1])])
        v = np.concatenate([v, np.full(n, v_end)])
        kappa = np.concatenate([kappa, np.zeros(n)])
    t = np.maximum.accumulate(t) + 1e-6 * np.arange(t.size)  # strictly increasing for the trackers
    return Reference(xy=np.column_stack([x, y]), yaw=yaw, speed=v, t=t, s=s, curvature=kappa, hold_stops=True)


def plan_result(ride: Ride, info: dict, crossed: bool) -> PlanResult:
    """The PlanResult the loop logs for a ride."""
    path = np.column_stack([ride.x, ride.y])
    return PlanResult(path=path, reached_goal=crossed, iterations=int(ride.controls.size), escapes=0,
                      indirect_points=np.zeros((0, 2)), plan_time_ms=info["plan_time_ms"], info=info)
