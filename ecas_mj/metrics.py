"""The metrics of one closed-loop run (metrics.json): outcome, contacts, distances, comfort, timing."""

from __future__ import annotations

import math

import numpy as np

from ecas_mj.config import RunConfig
from ecas_mj.types import PEDESTRIAN_RADIUS

SCOOTER_RADIUS = 0.45  # m, half the scooter's length: the circle the centre-distance check uses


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
    v_s = _smooth(speed, 5)  # 0.25 s moving average against wheel-contact chatter
    accel = np.gradient(v_s, dt) if len(v_s) > 2 else np.zeros_like(v_s)
    jerk = np.gradient(_smooth(accel, 5), dt) if len(accel) > 2 else np.zeros_like(accel)
    body = np.asarray(r["min_distance"], float)
    finite_body = body[np.isfinite(body)]
    collisions = result.contacts
    crowd = result.setup.crowd
    yielding = cfg.world.crowd == "yielding"
    collided = len(collisions) > 0
    reached = result.outcome == "goal"
    ct = np.asarray(r["cross_track"], float)
    ct = ct[np.isfinite(ct)]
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
        "n_centre_overlaps": int(len(onsets)),
        # pedestrians who do not walk into the scooter (RunConfig.yielding): how many stepped off their path
        # for it, how many waited for it, and the time they lost together (None: a pure replay, in which
        # nobody reacts)
        "pedestrians_stepped_aside": len(crowd.stepped_aside) if yielding else None,
        "pedestrians_waited": len(crowd.waited) if yielding else None,
        "pedestrian_delay_s": crowd.delay_s() if yielding else None,
        "n_kerb_contacts": len(result.kerb_contacts),  # the scooter touched the area's edge
        "kerb_contacts": list(result.kerb_contacts),
        "centre_overlaps": [{"t": float(r["t"][i]), "speed_mps": float(speed[i]),
                             "moving": bool(abs(speed[i]) > cfg.episode.moving_speed)} for i in onsets],
        "min_distance_m": float(finite_body.min()) if finite_body.size else None,
        "intrusion_s": float(np.sum(body < cfg.episode.intrusion_distance) * dt),
        "time_to_goal_s": float(r["t"][-1]) if reached else None,
        "path_length_ratio": driven / straight if straight > 0 else None,
        "cross_track_rms_m": float(np.sqrt(np.mean(ct**2))) if ct.size else None,
        "max_decel_mps2": float(max(0.0, -accel.min())) if accel.size else 0.0,
        "jerk_rms": float(np.sqrt(np.mean(jerk**2))) if jerk.size else 0.0,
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
