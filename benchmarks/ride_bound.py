"""How closely the control model can ride a path at best: one optimal control problem over the whole ride.

    python benchmarks/ride_bound.py                    # the audit rides of benchmarks/clairvoyant.py TRACK_RIDES
    python benchmarks/ride_bound.py --paths A.csv ...  # path files (x, y[, speed])

The MPC's own model (``vehicle_model``: the identified steering response with its counter-steer and
lead-lag, ``vehicle_params.json``'s all-speed parameters) under the trackers' limits (ActuationLimits:
steer 0.35 rad, 0.8 rad/s, lateral acceleration 4 m/s^2, accel -3.5..1.5 m/s^2; jerk as MPCConfig.max_jerk),
from the path's start at its first speed, upright and straight. IPOPT minimises the squared distance of
the rear axle from the path at a free progress s_k (so the distance to the closest point at the optimum)
every 0.05 s until s reaches the path's end, which it must by ``--time-factor`` x the path's own duration;
the speed is free inside the limits (the ride may go slower than the path's profile, which helps), so
this is the model's best cross-track at any timing, from a warm start on the path's timing (a local
optimum: a bound as good as IPOPT finds). A path that this rides at more than a tracker's bar cannot be
ridden at that bar by any tracker on a plant that behaves like the model.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import casadi as ca
import numpy as np

from ecas_mj.control.base import ActuationLimits
from ecas_mj.control.mpc import MPCConfig
from ecas_mj.control.paths import read_path_csv
from ecas_mj.control.progress import project
from ecas_mj.control.vehicle_model import (IACMD, IDCMD, IV, IX, IY, IYAW, NU, NX, discrete_model, initial_state,
                                           load_vehicle_params, stable_substeps, steer_theta)

DT = 0.05  # s, the control period the ride is optimised at


def ride_bound(ref, time_factor: float = 1.6, limits: ActuationLimits = ActuationLimits(),
               max_jerk: float = MPCConfig.max_jerk) -> dict:
    """The model's best ride of ``ref`` (a Reference): cross-track RMS / max [m] at the control rate, its
    duration [s], its speed RMS against the path's speed there [m/s], and IPOPT's status."""
    p = load_vehicle_params()
    F = discrete_model(p, DT, stable_substeps([p], DT, 1))
    theta = steer_theta(p)
    s_path = np.asarray(ref.s)
    s_end = float(s_path[-1])
    n = int(math.ceil(time_factor * float(ref.t[-1]) / DT))
    px = ca.interpolant("px", "bspline", [s_path], np.asarray(ref.xy[:, 0]))
    py = ca.interpolant("py", "bspline", [s_path], np.asarray(ref.xy[:, 1]))
    opti = ca.Opti()
    Z, U, S = opti.variable(NX, n + 1), opti.variable(NU, n), opti.variable(n + 1)
    opti.subject_to(Z[:, 0] == initial_state(ref.xy[0, 0], ref.xy[0, 1], ref.yaw[0], float(ref.speed[0])))
    opti.subject_to(S[0] == 0)
    opti.subject_to(opti.bounded(0, S, s_end))
    opti.subject_to(S[n] == s_end)
    cost = 0
    for k in range(n):
        z = Z[:, k + 1]
        opti.subject_to(z == F(Z[:, k], U[:, k], theta))
        opti.subject_to(opti.bounded(-limits.max_steer_rate, U[0, k], limits.max_steer_rate))
        opti.subject_to(opti.bounded(-max_jerk, U[1, k], max_jerk))
        opti.subject_to(opti.bounded(-limits.max_steer, z[IDCMD], limits.max_steer))
        opti.subject_to(opti.bounded(-limits.max_decel, z[IACMD], limits.max_accel))
        opti.subject_to(opti.bounded(0, z[IV], limits.max_speed))
        opti.subject_to(opti.bounded(-limits.max_lateral_accel, z[IV] ** 2 * ca.tan(z[IDCMD]) / limits.wheelbase,
                                     limits.max_lateral_accel))
        opti.subject_to(S[k + 1] >= S[k])
        cost += (z[IX] - px(S[k + 1])) ** 2 + (z[IY] - py(S[k + 1])) ** 2
    opti.minimize(cost + 1e-3 * ca.sumsqr(U))
    s0 = np.interp(np.arange(n + 1) * DT, ref.t, s_path)  # warm start: the path's own timing
    guess = np.zeros((NX, n + 1))
    guess[IX], guess[IY] = np.interp(s0, s_path, ref.xy[:, 0]), np.interp(s0, s_path, ref.xy[:, 1])
    guess[IYAW], guess[IV] = np.interp(s0, s_path, np.unwrap(ref.yaw)), np.interp(s0, s_path, ref.speed)
    opti.set_initial(S, s0)
    opti.set_initial(Z, guess)
    opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "max_iter": 3000, "sb": "yes"})
    try:
        sol, status = opti.solve(), "solved"
    except RuntimeError:
        sol, status = opti.debug, "not converged"
    z = sol.value(Z)
    lateral, hint = [], None
    for k in range(n + 1):
        proj = project(ref, z[[IX, IY], k], s_hint=hint)
        hint = proj.s
        lateral.append(proj.lateral)
        if proj.s >= s_end:
            break
    lat = np.array(lateral)
    v_path = np.interp(sol.value(S)[: len(lat)], s_path, ref.speed)
    return {"cross_track_rms_m": float(np.sqrt(np.mean(lat**2))), "cross_track_max_m": float(np.abs(lat).max()),
            "duration_s": len(lat) * DT, "path_duration_s": float(ref.t[-1]),
            "speed_rms_mps": float(np.sqrt(np.mean((z[IV, : len(lat)] - v_path) ** 2))), "status": status}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--paths", nargs="*", type=Path, default=None, help="path files (default: the audit rides)")
    ap.add_argument("--rides-dir", type=Path, default=Path("runs/audit-rides"),
                    help="where the audit rides are written as path files (with no --paths)")
    ap.add_argument("--time-factor", type=float, default=1.6, help="the ride must end by this x the path's duration")
    args = ap.parse_args(argv)
    paths = args.paths
    if not paths:
        sys.path.insert(0, str(Path(__file__).resolve().parent))
        from clairvoyant import AUDIT_DIR, TRACK_RIDES, audit_files, write_path_file

        audits = audit_files(AUDIT_DIR)
        paths = [write_path_file(audits[name.rsplit(".", 1)[0]][name.rsplit(".", 1)[1]], args.rides_dir / f"{name}.csv")
                 for name in TRACK_RIDES]
    print("| path | model's best cross-track RMS / max [m] | its duration [s] (the path's) | its speed RMS [m/s] | IPOPT |")
    print("| --- | --- | --- | --- | --- |")
    for path in paths:
        r = ride_bound(read_path_csv(path, 3.0), args.time_factor)
        print(f"| {Path(path).stem} | {r['cross_track_rms_m']:.3f} / {r['cross_track_max_m']:.3f} | {r['duration_s']:.2f} "
              f"({r['path_duration_s']:.2f}) | {r['speed_rms_mps']:.2f} | {r['status']} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
