"""Braking in a lean on the MuJoCo scooter: which deceleration the plant survives at which lateral acceleration.

Each ride: the full model (rider's low-level control, 2 ms physics, 20 Hz commands) on an empty square,
at speed V on a steady turn of lateral acceleration A (steering demand atan(A L / V^2)) for 2.5 s, then
a braking demand D held for 3 s with the steering demand kept (what a tracker does that brakes
without standing the scooter up). Reported: fell or not, the lean when the brake began, the peak
deceleration reached, the speed after 1 s of braking.

The lean-aware braking limit (``control.base.ActuationLimits.decel_limit``) is chosen from this table:
the strongest deceleration that no ride at that lateral acceleration fell with, with a margin.

Run: ``MUJOCO_GL=egl python benchmarks/lean_braking.py [--json FILE]`` (about 2 min).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

from ecas_mj.control.base import ActuationLimits
from ecas_mj.sim.plant import ScooterPlant
from ecas_mj.types import Command
from _table import progress  # noqa: E402  (benchmarks/_table.py)

SPEEDS = (3.0, 4.5)  # m/s
LATERAL = (0.0, 1.0, 2.0, 3.0, 4.0)  # m/s^2
DECELS = (1.5, 2.5, 3.5)  # m/s^2
CONTROL_DT = 0.05  # s


def ride(speed: float, lateral: float, decel: float, limited: bool, reverse: bool = False) -> dict:
    limits = ActuationLimits()
    plant = ScooterPlant((-60.0, -60.0, 60.0, 60.0))
    plant.reset(0.0, -20.0, 0.0, speed)
    steer = math.atan(lateral * limits.wheelbase / speed**2)
    every = int(round(CONTROL_DT / plant.physics_dt))
    roll_at_brake, speeds, peak, fell = math.nan, [], 0.0, False
    for k in range(int(round(5.5 / plant.physics_dt))):
        t = k * plant.physics_dt
        if k % every == 0:
            ego = plant.ego_state()
            braking = t >= 2.5
            if braking and math.isnan(roll_at_brake):
                roll_at_brake = ego.roll
            accel = -decel if braking else 0.0
            if braking and limited:
                accel = max(accel, -limits.decel_limit(ego.speed, ego.roll))
            demand = -steer if braking and reverse else steer
            plant.apply(Command(accel=accel, steer=demand, speed=None if not braking else 0.0))
            if braking:
                speeds.append((t, ego.speed))
            if plant.fallen():
                fell = True
                break
        plant.step()
    if len(speeds) > 2:
        ts, vs = np.array(speeds).T
        dv = -np.gradient(vs, ts)
        peak = float(np.max(dv))
        after = float(np.interp(3.5, ts, vs))
    else:
        after = math.nan
    return {"speed": speed, "lateral": lateral, "decel": decel, "limited": limited, "fell": fell,
            "roll_deg": math.degrees(abs(roll_at_brake)), "peak_decel": peak, "speed_after_1s": after}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", type=Path, default=None, help="write every ride here")
    args = ap.parse_args(argv)
    cases = [(v, a, d, lim) for lim in (False, True) for v in SPEEDS for a in LATERAL for d in DECELS]
    rows = []
    with progress("rides", len(cases)) as bar:
        for case in cases:
            rows.append(ride(*case))
            bar()
    print("| braking | V [m/s] | lateral accel [m/s^2] | lean at the brake [deg] | "
          + " | ".join(f"D = {d:g}: fell / peak decel" for d in DECELS) + " |")
    print("|---|---|---|---|" + "---|" * len(DECELS))
    for lim in (False, True):
        for v in SPEEDS:
            for a in LATERAL:
                cells = [r for r in rows if r["speed"] == v and r["lateral"] == a and r["limited"] == lim]
                txt = [f"{'FELL' if r['fell'] else 'ok'} / {r['peak_decel']:.1f}" for r in cells]
                print(f"| {'lean-limited' if lim else 'as asked'} | {v:g} | {a:g} | {cells[0]['roll_deg']:.1f} | "
                      + " | ".join(txt) + " |")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
