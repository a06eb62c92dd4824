"""The metrics of one closed-loop run (metrics.json): outcome, contacts, distances, comfort, timing.

Contacts are scored the way nuPlan scores collisions (``../shared/EVALUATION_NOTES.md``), read for a
sidewalk: every contact event (its first instant) is classed from the contact point on the scooter's
footprint capsule (``types.FOOTPRINT_*``) and both speeds at that instant:

    stopped-scooter      the scooter slower than ``episode.moving_speed``: someone walked into it (not at fault)
    stopped-pedestrian   the pedestrian slower than that: the scooter rode into a standing person (at fault)
    active-front         both moving, the contact on the footprint's front cap (at fault)
    active-rear          both moving, on its rear cap: walked into from behind (not at fault)
    active-lateral       both moving, on its side: at fault while the scooter steers or moves sideways into
                         them (the contact point's own velocity towards them over 0.1 m/s; nuPlan's "while
                         not in one lane" has no lane on a sidewalk)

each with its energy, the relative speed at the contact point. The raw contacts stay beside them.
Time to collision follows nuPlan's bound: every 0.1 s while the scooter moves, its capsule and every
pedestrian projected at constant velocity in 0.1 s steps up to 5 s; the first overlap is the TTC
(pedestrians already touching it are left out); the ride's minimum is within bound at 0.95 s or more.
Comfort uses limits for a standing rider, not nuPlan's for car passengers (COMFORT).
"""

from __future__ import annotations

import math

import numpy as np

from ecas_mj.config import RunConfig
from ecas_mj.control.emergency import time_to_collision
from ecas_mj.types import FOOTPRINT_EXTENT_M, FOOTPRINT_RADIUS_M, PEDESTRIAN_RADIUS

SCOOTER_RADIUS = 0.45  # m, half the scooter's length: the circle the centre-distance check uses


AT_FAULT = ("stopped-pedestrian", "active-front", "active-lateral")  # the classes counted against the scooter
SIDEWAYS_MPS = 0.1  # m/s, the contact point moving towards the pedestrian faster than this: steering into them
TTC_STEP_S, TTC_HORIZON_S, TTC_BOUND_S = 0.1, 5.0, 0.95  # s, nuPlan's projection and bound
# Comfort limits for a standing rider holding a handlebar: longitudinal acceleration and jerk as for standing
# passengers (Hoberock 1977, "A survey of longitudinal acceleration comfort studies in ground transportation
# vehicles", J. Dyn. Sys. Meas. Control 99(2): 0.11-0.15 g and 0.3 g/s; Powell & Palacin 2015, Urban Rail
# Transit 1(2): 95-103); lateral: the planner's own turn limit (planning.reference.lateral_accel_mps2).
COMFORT = {"accel_mps2": 1.5, "decel_mps2": 1.5, "jerk_mps3": 3.0, "lateral_mps2": 1.5}


def classify_contact(point, scooter: dict, pedestrian_velocity, stopped_mps: float) -> dict:
    """The class of one contact event (module docstring): ``point`` (x, y) m where they touch, ``scooter``
    {x, y, yaw, speed, yaw_rate} (rear axle, m, rad, m/s, rad/s), ``pedestrian_velocity`` (vx, vy) m/s.
    Returns {"class", "at_fault", "energy_mps", "where"} ("where": front, rear or side of the footprint)."""
    heading = np.array([math.cos(scooter["yaw"]), math.sin(scooter["yaw"])])
    left = np.array([-heading[1], heading[0]])
    rel = np.asarray(point, float) - np.array([scooter["x"], scooter["y"]])
    along, across = float(rel @ heading), float(rel @ left)
    rear_end, front_end = FOOTPRINT_EXTENT_M
    where = ("front" if along >= front_end - FOOTPRINT_RADIUS_M else
             "rear" if along <= rear_end + FOOTPRINT_RADIUS_M else "side")
    # the scooter's velocity at the contact point: riding along the heading, turning about the rear axle
    v_point = scooter["speed"] * heading + scooter["yaw_rate"] * np.array([-rel[1], rel[0]])
    v_ped = np.asarray(pedestrian_velocity, float)
    energy = float(np.hypot(*(v_point - v_ped)))
    if abs(scooter["speed"]) <= stopped_mps:
        kind = "stopped-scooter"
    elif float(np.hypot(*v_ped)) <= stopped_mps:
        kind = "stopped-pedestrian"
    else:
        kind = {"front": "active-front", "rear": "active-rear", "side": "active-lateral"}[where]
    at_fault = kind in AT_FAULT
    if kind == "active-lateral":  # only while its side moves towards them
        at_fault = float(v_point @ (left if across >= 0 else -left)) > SIDEWAYS_MPS
    return {"class": kind, "at_fault": bool(at_fault), "energy_mps": energy, "where": where}


def _velocity(crowd, pid: int, t: float, h: float = 0.05) -> np.ndarray:
    """m/s, a pedestrian's velocity at t (central difference of the crowd's true positions; one-sided at an end)."""
    def at(tt):
        ids, xy = crowd.observe(tt)
        hit = np.nonzero(ids == pid)[0]
        return xy[hit[0]] if hit.size else None

    before, after = at(t - h), at(t + h)
    if before is not None and after is not None:
        return (after - before) / (2 * h)
    now = at(t)
    if now is not None and after is not None:
        return (after - now) / h
    if now is not None and before is not None:
        return (now - before) / h
    return np.zeros(2)


def contact_classes(contacts: list[dict], crowd, stopped_mps: float) -> list[dict]:
    """Each contact event with its class (``classify_contact``)."""
    out = []
    for c in contacts:
        v_ped = _velocity(crowd, c["pedestrian"], c["t"]) if c.get("pedestrian", -1) >= 0 else np.zeros(2)
        out.append({**c, "pedestrian_velocity_mps": [float(v) for v in v_ped],
                    **classify_contact(c["point"], c["scooter"], v_ped, stopped_mps)})
    return out


def min_time_to_collision(records: dict, crowd, stopped_mps: float) -> float:
    """s, the ride's least time to collision (module docstring; ``control.emergency.time_to_collision`` every
    0.1 s, the pedestrians at the velocity of their true positions over the last 0.1 s); inf: never."""
    t_rec = np.asarray(records["t"], float)
    best = math.inf
    for t in (np.arange(t_rec[0], t_rec[-1] + 1e-9, TTC_STEP_S) if t_rec.size else []):
        k = min(int(np.searchsorted(t_rec, t - 1e-9)), t_rec.size - 1)
        v = float(records["speed"][k])
        if abs(v) <= stopped_mps:
            continue
        ids, xy = crowd.observe(float(t))
        if not len(ids):
            continue
        ids0, xy0 = crowd.observe(float(t) - TTC_STEP_S)
        vel = _velocities(ids, xy, ids0, xy0)
        rear = np.array([records["x"][k], records["y"][k]])
        best = min(best, time_to_collision(rear, float(records["yaw"][k]), v, xy, vel, TTC_HORIZON_S, TTC_STEP_S))
    return best


def _velocities(ids: np.ndarray, xy: np.ndarray, ids0: np.ndarray, xy0: np.ndarray) -> np.ndarray:
    """(n, 2) m/s: each of ``ids`` from where the same id was ``TTC_STEP_S`` before (``ids0``, ``xy0``; the last
    row of an id seen twice), at rest where it was not there."""
    ids, ids0 = np.asarray(ids).astype(np.int64), np.asarray(ids0).astype(np.int64)
    vel = np.zeros((len(ids), 2))
    if len(ids0):
        order = np.argsort(ids0, kind="stable")
        j = np.searchsorted(ids0[order], ids, side="right") - 1  # the last of equal ids, in their order
        found = (j >= 0) & (ids0[order][np.maximum(j, 0)] == ids)
        vel[found] = (np.asarray(xy, float)[found] - np.asarray(xy0, float)[order[j[found]]]) / TTC_STEP_S
    return vel


def comfort(speed: np.ndarray, yaw: np.ndarray, dt: float) -> dict:
    """The largest longitudinal acceleration and deceleration [m/s^2], jerk [m/s^3] and lateral acceleration
    [m/s^2] of a ride (0.25 s moving averages against wheel-contact chatter), and the time [s] any of them
    is over its COMFORT limit."""
    if len(speed) < 3:
        return {"max_accel_mps2": 0.0, "max_decel_mps2": 0.0, "max_jerk_mps3": 0.0, "jerk_rms": 0.0,
                "max_lateral_mps2": 0.0, "uncomfortable_s": 0.0}
    v = _smooth(np.asarray(speed, float), 5)
    accel = np.gradient(v, dt)
    jerk = np.gradient(_smooth(accel, 5), dt)
    lateral = np.abs(v * np.gradient(_smooth(np.unwrap(np.asarray(yaw, float)), 5), dt))
    over = ((accel > COMFORT["accel_mps2"]) | (-accel > COMFORT["decel_mps2"]) | (np.abs(jerk) > COMFORT["jerk_mps3"])
            | (lateral > COMFORT["lateral_mps2"]))
    return {"max_accel_mps2": float(max(0.0, accel.max())), "max_decel_mps2": float(max(0.0, -accel.min())),
            "max_jerk_mps3": float(np.abs(jerk).max()), "jerk_rms": float(np.sqrt(np.mean(jerk ** 2))),
            "max_lateral_mps2": float(lateral.max()),
            "uncomfortable_s": float(over.sum() * dt)}


def _stats(values) -> dict:
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return {"median": None, "p95": None}
    return {"median": float(np.median(v)), "p95": float(np.percentile(v, 95))}


def _smooth(x: np.ndarray, n: int) -> np.ndarray:
    if len(x) < n or n <= 1:
        return x
    kernel = np.ones(n) / n
    pad = n // 2
    xp = np.pad(x, (pad, n - 1 - pad), mode="edge")
    return np.convolve(xp, kernel, mode="valid")


def side_flips(log: list, start: np.ndarray, goal: np.ndarray, ahead_m: float = 3.0, min_m: float = 0.3) -> int:
    """Re-plans whose chosen path turns to the other side of the ride's axis than the plan before:
    the side is the sign of the path's sideways move over its first ``ahead_m`` m, where it moves at
    least ``min_m``; plans that go straight on do not count either way."""
    axis = (goal - start) / max(float(np.hypot(*(goal - start))), 1e-9)
    normal = np.array([-axis[1], axis[0]])
    flips, last = 0, 0
    for entry in log:
        path = entry.get("path")
        if path is None or len(path) < 2:
            continue
        path = np.asarray(path, float)
        s = np.r_[0.0, np.cumsum(np.hypot(*np.diff(path, axis=0).T))]
        p = np.array([np.interp(min(ahead_m, s[-1]), s, path[:, 0]), np.interp(min(ahead_m, s[-1]), s, path[:, 1])])
        move = float((p - path[0]) @ normal)
        side = 0 if abs(move) < min_m else (1 if move > 0 else -1)
        if side and last and side != last:
            flips += 1
        last = side or last
    return flips


def _counts(keys) -> dict:
    out: dict = {}
    for key in keys:
        out[key] = out.get(key, 0) + 1
    return out


def compute_metrics(result) -> dict:
    """Every metric of a run (metrics.json) from its records (control rate) and contact events."""
    cfg: RunConfig = result.config
    r = result.records
    dt = cfg.rates.control_dt
    start, goal = result.setup.start, result.setup.goal
    straight = float(np.hypot(*(goal - start)))
    xy = np.c_[r["x"], r["y"]] if len(r["t"]) else np.zeros((0, 2))
    driven = float(np.hypot(*np.diff(xy, axis=0).T).sum()) if len(xy) > 1 else 0.0
    # centre-distance overlaps: onsets of the nearest centre distance under the sum of radii
    overlap = np.asarray(r["nearest_centre"]) < SCOOTER_RADIUS + PEDESTRIAN_RADIUS
    onsets = np.nonzero(overlap & ~np.r_[False, overlap[:-1]])[0] if len(overlap) else np.zeros(0, int)
    speed = np.asarray(r["speed"], float)
    body = np.asarray(r["min_distance"], float)
    finite_body = body[np.isfinite(body)]
    crowd = result.setup.crowd
    collisions = contact_classes(result.contacts, crowd, cfg.episode.moving_speed)
    at_fault = [c for c in collisions if c["at_fault"]]
    ttc = min_time_to_collision(r, crowd, cfg.episode.moving_speed)
    ride_comfort = comfort(speed, r["yaw"], dt)
    yielding = cfg.world.crowd == "yielding"
    reactive = cfg.world.crowd in ("orca", "social-force")
    deviation = crowd.deviations() if reactive else np.zeros(0)
    collided = len(collisions) > 0
    reached = result.outcome == "goal"
    ct = np.asarray(r["cross_track"], float)
    ct = ct[np.isfinite(ct)]
    plan_err = np.array([e["error_m"] for e in result.plan_errors], float)
    plan_along = np.array([e["along_m"] for e in result.plan_errors], float)
    return {
        "scenario": result.setup.label,
        "predictor": cfg.prediction.model,
        "planner": cfg.planning.planner,
        "controller": cfg.control.tracker,
        "seed": cfg.seed,
        "outcome": result.outcome,
        "success": bool(reached and not collided),
        "collision": collided,
        "n_collisions": len(collisions),
        "collisions": collisions,
        "n_collisions_moving": int(sum(c["moving"] for c in collisions)),
        "n_collisions_standing": int(sum(not c["moving"] for c in collisions)),
        # nuPlan's classes (module docstring): the raw contacts above stay beside them
        "n_at_fault": len(at_fault),
        "at_fault": bool(at_fault),
        "contact_classes": {k: sum(c["class"] == k for c in collisions) for k in
                            ("stopped-scooter", "stopped-pedestrian", "active-front", "active-lateral", "active-rear")},
        "success_no_at_fault": bool(reached and not at_fault),
        "min_ttc_s": ttc if math.isfinite(ttc) else None,  # None: no projection ever overlapped
        "ttc_within_bound": bool(ttc >= TTC_BOUND_S),
        "n_centre_overlaps": int(len(onsets)),
        "side_flips": side_flips(result.perception, np.asarray(start, float), np.asarray(goal, float)),  # re-plans
        # that turn to the other side than the one before (noise makes a planner waver)
        # pedestrians who do not walk into the scooter (RunConfig.yielding): how many stepped off their path
        # for it, how many waited for it, and the time they lost together (None: a pure replay, in which
        # nobody reacts)
        "pedestrians_stepped_aside": len(crowd.stepped_aside) if yielding else None,
        "pedestrians_waited": len(crowd.waited) if yielding else None,
        "pedestrian_delay_s": crowd.delay_s() if yielding else None,
        # pedestrians who follow their recording and react (world.crowd "orca", "social-force"): how far from it
        # they were, over every pedestrian at every crowd step [m] (None: not such a crowd)
        "pedestrian_deviation_mean_m": float(deviation.mean()) if deviation.size else None,
        "pedestrian_deviation_max_m": float(deviation.max()) if deviation.size else None,
        "emergency_brakes": len(result.emergency),  # onsets of the emergency brake (control.emergency)
        "emergency": list(result.emergency),
        # stage failures (injected, benchmarks/faults.py, or their own) and the loop's responses (ecas_mj.faults)
        "n_faults": len(result.faults),
        "fault_responses": _counts(f"{f['stage']}:{f['response']}" for f in result.faults),
        "faults": list(result.faults),
        "n_kerb_contacts": len(result.kerb_contacts),  # the scooter touched the area's edge
        "kerb_contacts": list(result.kerb_contacts),
        "centre_overlaps": [{"t": float(r["t"][i]), "speed_mps": float(speed[i]),
                             "moving": bool(abs(speed[i]) > cfg.episode.moving_speed)} for i in onsets],
        "min_distance_m": float(finite_body.min()) if finite_body.size else None,
        "intrusion_s": float(np.sum(body < cfg.episode.intrusion_distance) * dt),  # the near-miss time: s within
        # episode.intrusion_distance (0.5 m) body to body
        "time_to_goal_s": float(r["t"][-1]) if reached else None,
        "path_length_ratio": driven / straight if straight > 0 else None,
        "cross_track_rms_m": float(np.sqrt(np.mean(ct**2))) if ct.size else None,
        # the ride against the timed plan it followed, at every re-plan (loop.plan_error; None: no timed plan)
        "plan_error_mean_m": float(np.mean(plan_err)) if plan_err.size else None,
        "plan_error_p95_m": float(np.percentile(plan_err, 95)) if plan_err.size else None,
        "plan_error_max_m": float(plan_err.max()) if plan_err.size else None,
        "plan_along_mean_m": float(np.mean(plan_along)) if plan_along.size else None,
        "max_decel_mps2": ride_comfort["max_decel_mps2"],
        "jerk_rms": ride_comfort["jerk_rms"],
        "comfort": ride_comfort,  # maxima and the time over the COMFORT limits of a standing rider
        "predict_ms": _stats(result.timings["predict_ms"]),
        "plan_ms": _stats(result.timings["plan_ms"]),
        "speed_plan_ms": _stats(result.timings["speed_ms"]),
        "speed_mode": cfg.planning.reference.speed_mode,
        "fallen": result.outcome == "fallen",
        "solve_ms": _stats(result.timings["solve_ms"]),
        "solve_cpu_ms": _stats(result.timings["solve_cpu_ms"]),
        # solves past the MPC's 40 ms deadline (the simulation waited: solver_clock "none")
        "solves_over_deadline_cpu": int(np.sum(np.asarray(result.timings["solve_cpu_ms"], float) > 40.0)),
        "solves": len(result.timings["solve_ms"]),
        "solve_iterations_mean": (float(np.mean(result.timings["solve_iterations"]))
                                  if result.timings["solve_iterations"] else None),  # the optimiser's, a solve
        "control_ms": _stats(result.timings["control_ms"]),
        "fallbacks": int(sum(m != "ok" for m in r["tracker_mode"])),
        "sim_time_s": result.sim_time,
        "wall_time_s": result.wall_time,
        "realtime_factor": result.sim_time / result.wall_time if result.wall_time > 0 else None,
        # simulated time per CPU second of the process: the real-time factor on a core of its own
        "realtime_factor_cpu": (result.sim_time / result.cpu_time
                                if math.isfinite(result.cpu_time) and result.cpu_time > 0 else None),
        "video_time_s": result.video_time,
    }
