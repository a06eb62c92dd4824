"""How fast the trackers follow a timed stop: brake when the plan brakes, wait, move off when it does.

The closed loop's speed plan (``ecas_mj.planning.speed``) decides to stop for a pedestrian with
the scooter's braking in its model (up to 3 m/s^2 from the next step on). A tracker that eases into
the braking rides metres further than the plan meant, and every re-plan starts from a speed
higher than the last one expected. This rides the MuJoCo scooter (full model, real contacts) on a
straight timed reference like the speed plan's, by the clock as in the closed loop:

    ride at V m/s, brake at D m/s^2 to rest at a stop point, wait 2 s there, move off at 1 m/s^2
    back to V, ride on 10 m

for (V, D) in {(3, 2), (3, 3), (4.5, 3)} (m/s, m/s^2), for each tracker configuration given
(default: the MPC as shipped; with a lighter acceleration-rate and heavier speed weight; pure
pursuit). Per run: the
braking lag (how much later than the plan the speed passes half of V), the overshoot (how far past
the stop point it comes to rest; negative: short of it), the distance still rolled when the plan
stands, the moving-off lag, the hardest deceleration reached, the acceleration-demand rate (jerk)
RMS, and falls.

    MUJOCO_GL=egl python benchmarks/braking.py [--mpc w_jerk=0.2 ...] [--json FILE]

Each ``--mpc`` adds an MPC row with those fields set (``FIELD=VALUE``, comma separated; they replace
the default rows).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import platform
import sys
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402

from ecas_mj.control.registry import load_tracker  # noqa: E402
from ecas_mj.control.mpc import MPCConfig  # noqa: E402
from ecas_mj.testbench.tracking import make_plant  # noqa: E402
from ecas_mj.planning.speed import time_stamps  # noqa: E402
from ecas_mj.types import Reference  # noqa: E402
from ecas_mj.planning.speed import WAIT_STEP_M  # noqa: E402
from _table import progress  # noqa: E402  (benchmarks/_table.py; run as python benchmarks/NAME.py)

LEAD_S = 3.0  # s of riding at V before the braking starts
WAIT_S = 2.0  # s at rest at the stop point
RESTART_ACCEL = 1.0  # m/s^2, moving off
RUN_OUT_M = 10.0  # m ridden at V after the restart
CONTROL_DT = 0.05  # s
DEFAULT_ROWS = ["w_jerk=0.5,w_speed=15", "w_jerk=0.2"]
REST_MPS = 0.1  # m/s, "at rest" (the wheels roll a little while the rider stands on a foot)


def stop_reference(v: float, decel: float, spacing: float = 0.05) -> tuple[Reference, dict]:
    """A straight timed reference along +x: V for LEAD_S, braking at ``decel`` to rest, a wait, a restart."""
    s_brake = v * LEAD_S
    s_stop = s_brake + v * v / (2 * decel)
    s_up = s_stop + v * v / (2 * RESTART_ACCEL)
    s_end = s_up + RUN_OUT_M
    s = np.arange(0.0, s_end + 1e-9, spacing)
    s_go = s_stop + WAIT_STEP_M  # a wait as the speed plan's references hold one: two points at rest
    s = np.unique(np.concatenate([s, [s_brake, s_stop, s_go, s_up]]))
    speed = np.where(s <= s_brake, v, 0.0)
    brake = (s > s_brake) & (s <= s_stop)
    speed[brake] = np.sqrt(np.maximum(v * v - 2 * decel * (s[brake] - s_brake), 0.0))
    up = s > s_go
    speed[up] = np.minimum(np.sqrt(np.maximum(2 * RESTART_ACCEL * (s[up] - s_go), 0.0)), v)
    speed[s >= s_up] = v
    # time stamps: constant acceleration between points, the wait between the two stop points
    dt = np.diff(time_stamps(s, speed))
    dt[np.isclose(s[:-1], s_stop, rtol=0.0, atol=1e-9)] = WAIT_S
    t = np.concatenate([[0.0], np.cumsum(dt)])
    xy = np.column_stack([s, np.zeros_like(s)])
    ref = Reference(xy=xy, yaw=np.zeros_like(s), speed=speed, t=t, s=s, curvature=np.zeros_like(s))
    events = {"t_brake": LEAD_S, "t_half_down": LEAD_S + 0.5 * v / decel, "t_stop": LEAD_S + v / decel,
              "t_go": LEAD_S + v / decel + WAIT_S, "s_stop": s_stop, "t_end": float(t[-1])}
    events["t_half_up"] = events["t_go"] + 0.5 * v / RESTART_ACCEL
    return ref, events


def ride(tracker_name: str, config, v: float, decel: float) -> dict:
    ref, ev = stop_reference(v, decel)
    plant = make_plant("mujoco")
    plant.reset(0.0, 0.0, 0.0, v)
    tracker = load_tracker(tracker_name, None, config, control_dt=CONTROL_DT)
    tracker.reset()
    t0 = plant.ego_state().t
    ref = dataclasses.replace(ref, start_time=t0)  # followed by the clock, as in the closed loop
    per = int(round(CONTROL_DT / plant.physics_dt))
    rows, accels = [], []
    fell = False
    while True:
        ego = plant.ego_state()
        t = ego.t - t0
        if t > ev["t_end"] + 3.0 or ego.x > float(ref.s[-1]):
            break
        if plant.fallen():
            fell = True
            break
        command = tracker.step(ego, ref)
        rows.append((t, ego.x, ego.y, ego.speed))
        accels.append(command.accel)
        plant.apply(command)
        for _ in range(per):
            plant.step()
    r = np.array(rows)
    tt, x, y, sp = r.T

    def first(cond, after):
        idx = np.nonzero(cond & (tt >= after))[0]
        return float(tt[idx[0]]) if idx.size else math.nan

    half_down = first(sp < 0.5 * v, ev["t_brake"])
    rest = first(sp < REST_MPS, ev["t_brake"])
    x_rest = float(np.interp(rest, tt, x)) if math.isfinite(rest) else math.nan
    x_at_stop = float(np.interp(ev["t_stop"], tt, x))
    half_up = first(sp > 0.5 * v, ev["t_go"])
    k = 5  # 0.25 s moving average against wheel-contact chatter
    v_s = np.convolve(sp, np.ones(k) / k, mode="same")
    decel_reached = float(-np.gradient(v_s, CONTROL_DT)[(tt > ev["t_brake"]) & (tt < ev["t_stop"] + 1.0)].min())
    jerk = np.diff(accels) / CONTROL_DT
    return {"v": v, "decel": decel, "fell": fell,
            "brake_lag_s": half_down - ev["t_half_down"],
            "overshoot_m": x_rest - ev["s_stop"],
            "rolled_after_plan_stop_m": float(x[-1] if not math.isfinite(rest) else x_rest) - x_at_stop,
            "restart_lag_s": half_up - ev["t_half_up"],
            "decel_reached_mps2": decel_reached,
            "slowest_in_wait_mps": float(sp[(tt >= ev["t_stop"]) & (tt <= ev["t_go"])].min()),
            "jerk_rms": float(np.sqrt(np.mean(jerk ** 2))),
            "lateral_max_m": float(np.abs(y).max())}


def _signed(x: float) -> str:
    return f"{x:+.2f}" if math.isfinite(x) else "never at rest"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--mpc", action="append", default=None, metavar="FIELD=VALUE[,...]",
                    help="an MPC row with these MPCConfig fields set (repeatable; true/false for a flag); "
                         f"default rows: {', '.join(DEFAULT_ROWS)}")
    ap.add_argument("--no-pure-pursuit", action="store_true")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    variants = [("mpc", "shipped", MPCConfig())]
    for spec in (args.mpc if args.mpc is not None else DEFAULT_ROWS):
        fields = {}
        for part in spec.split(","):
            name, _, value = part.partition("=")
            if not hasattr(MPCConfig(), name.strip()):
                ap.error(f"--mpc {spec!r}: MPCConfig has no field {name.strip()!r}")
            value = value.strip()
            fields[name.strip()] = value.lower() == "true" if value.lower() in ("true", "false") else float(value)
        variants.append(("mpc", spec, MPCConfig(**fields)))
    if not args.no_pure_pursuit:
        variants.append(("pure-pursuit", "shipped", None))
    cases = [(3.0, 2.0), (3.0, 3.0), (4.5, 3.0)]
    print(f"# braking benchmark, {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, {platform.processor() or platform.machine()}, "
          f"python {sys.version.split()[0]}", flush=True)
    print("| tracker | V [m/s] | plan decel [m/s^2] | braking lag [s] | overshoot [m] | rolled after the plan stands [m] "
          "| slowest in the wait [m/s] | moving-off lag [s] | decel reached [m/s^2] | jerk RMS [m/s^3] | falls |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    out = []
    for name, label, cfg in progress(variants, "tracker variants"):
        for v, decel in cases:
            m = ride(name, cfg, v, decel)
            m.update({"tracker": name, "variant": label})
            out.append(m)
            lag = f"{m['brake_lag_s']:.2f}" if math.isfinite(m["brake_lag_s"]) else "never below V/2"
            print(f"| {name} ({label}) | {v:g} | {decel:g} | {lag} | {_signed(m['overshoot_m'])} | "
                  f"{m['rolled_after_plan_stop_m']:.2f} | {m['slowest_in_wait_mps']:.2f} | {m['restart_lag_s']:.2f} | {m['decel_reached_mps2']:.2f} | "
                  f"{m['jerk_rms']:.1f} | {int(m['fell'])} |", flush=True)
    if args.json:
        with open(args.json, "w") as handle:
            json.dump(out, handle, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
