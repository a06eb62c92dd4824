"""Braking in a lean on the MuJoCo scooter: which braking the plant survives, and what the lean limit changes.

Full model (the rider's low-level control, 2 ms physics, 20 Hz commands), on an empty square:

- **steady turns**: at speed V on a turn of lateral acceleration A (steering demand atan(A L / V^2)) for
  2.5 s, then a braking demand D for 3 s, the steering demand held or reversed at the brake (a re-plan
  to the other side); fell or not, the lean at the brake, the peak deceleration reached;
- **a recorded fall**: the 20 Hz commands of a closed-loop ride that fell with nobody near (the crossing
  scenario with occlusions and 0.3 s of latency, ``--set perception.occlusion_prob=0.1
  perception.latency_s=0.3`` before the lean limit; ``tests/data/lean_braking_replay.npz``), replayed
  open loop from its start, as asked and through ``ActuationLimits.in_lean`` (the braking a lean allows,
  applied after every layer in the loop), then the last steering held and a stop for 2 s.

Run: ``MUJOCO_GL=egl python benchmarks/lean_braking.py [--json FILE]`` (about 1 min).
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
LATERAL = (0.0, 1.0, 2.0, 3.0)  # m/s^2 (4 m/s^2 at 3 m/s needs more than the steering limit)
DECELS = (1.5, 2.5, 3.5)  # m/s^2
CONTROL_DT = 0.05  # s
REPLAY = Path(__file__).resolve().parents[1] / "tests" / "data" / "lean_braking_replay.npz"


def steady(speed: float, lateral: float, decel: float, reverse: bool) -> dict:
    limits = ActuationLimits()
    plant = ScooterPlant((-60.0, -60.0, 60.0, 60.0))
    plant.reset(0.0, -20.0, 0.0, speed)
    steer = math.atan(lateral * limits.wheelbase / speed**2)
    every = int(round(CONTROL_DT / plant.physics_dt))
    roll_at_brake, speeds, fell = math.nan, [], False
    for k in range(int(round(5.5 / plant.physics_dt))):
        t = k * plant.physics_dt
        if k % every == 0:
            ego = plant.ego_state()
            braking = t >= 2.5
            if braking and math.isnan(roll_at_brake):
                roll_at_brake = ego.roll
            if braking:
                speeds.append((t, ego.speed))
                plant.apply(Command(accel=-decel, steer=-steer if reverse else steer, speed=0.0))
            else:
                plant.apply(Command(accel=0.0, steer=steer))
            if plant.fallen():
                fell = True
                break
        plant.step()
    peak = 0.0
    if len(speeds) > 2:
        ts, vs = np.array(speeds).T
        peak = float(np.max(-np.gradient(vs, ts)))
    return {"speed": speed, "lateral": lateral, "decel": decel, "reverse": reverse, "fell": fell,
            "roll_deg": math.degrees(abs(roll_at_brake)), "peak_decel": peak}


def replay(limited: bool) -> dict:
    rec = np.load(REPLAY)
    limits = ActuationLimits()
    plant = ScooterPlant((-60.0, -60.0, 60.0, 60.0))
    x, y, yaw, v = rec["start"]
    plant.reset(x, y, yaw, v)
    every = int(round(CONTROL_DT / plant.physics_dt))
    n = len(rec["t"])
    fell_at, max_roll, limited_steps = None, 0.0, 0
    for k in range(int(round((rec["t"][-1] + 2.0 + CONTROL_DT) / plant.physics_dt))):
        if k % every == 0:
            ego = plant.ego_state()
            j = k // every
            if j < n:
                cmd = Command(accel=float(rec["accel"][j]), steer=float(rec["steer"][j]))
            else:  # after the recording: the steering held, a stop
                cmd = Command(accel=-2.0 if ego.speed > 0.05 else 0.0, steer=float(rec["steer"][-1]), speed=0.0)
            if limited:
                out = limits.in_lean(cmd, ego.roll)
                limited_steps += out.accel != cmd.accel
                cmd = out
            plant.apply(cmd)
            max_roll = max(max_roll, abs(ego.roll))
            if plant.fallen():
                fell_at = float(ego.t)
                break
        plant.step()
    return {"limited": limited, "fell_at_s": fell_at, "max_roll_deg": math.degrees(max_roll),
            "limited_steps": int(limited_steps)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", type=Path, default=None, help="write every ride here")
    args = ap.parse_args(argv)
    cases = [(v, a, d, rev) for rev in (False, True) for v in SPEEDS for a in LATERAL for d in DECELS]
    rows = [steady(*case) for case in progress(cases, "steady turns")]
    print("Steady turns, then braking D (fell / peak deceleration reached [m/s^2]):\n")
    print("| steering at the brake | V [m/s] | lateral accel [m/s^2] | lean at the brake [deg] | "
          + " | ".join(f"D = {d:g} m/s^2" for d in DECELS) + " |")
    print("|---|---|---|---|" + "---|" * len(DECELS))
    for rev in (False, True):
        for v in SPEEDS:
            for a in LATERAL:
                cells = [r for r in rows if r["speed"] == v and r["lateral"] == a and r["reverse"] == rev]
                txt = [f"{'FELL' if r['fell'] else 'ok'} / {r['peak_decel']:.1f}" for r in cells]
                print(f"| {'reversed' if rev else 'held'} | {v:g} | {a:g} | {cells[0]['roll_deg']:.1f} | "
                      + " | ".join(txt) + " |")
    replays = [replay(lim) for lim in (False, True)]
    print("\nThe recorded fall, replayed (1.6 s of commands, then a stop):\n")
    print("| braking | fell at [s] | largest lean [deg] | control steps the lean limited |\n|---|---|---|---|")
    for r in replays:
        print(f"| {'lean-limited' if r['limited'] else 'as asked'} | "
              f"{'-' if r['fell_at_s'] is None else format(r['fell_at_s'], '.2f')} | {r['max_roll_deg']:.1f} | "
              f"{r['limited_steps']} |")
    if args.json:
        args.json.write_text(json.dumps({"steady": rows, "replays": replays}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
