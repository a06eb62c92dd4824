"""Crawl speed on the support foot with large steering demands (issue #7), beside an earlier revision.

Two parts, both on the full model driven by ``LowLevelController`` at 2 ms with 20 Hz commands:

- replays: the recorded 20 Hz commands of three closed-loop runs that fell at 0.2-1.0 m/s on the
  foot with |steer| up to 0.35 rad (``tests/data/low_speed_steering_replays.npz``), open loop on
  the scene's area with its kerbs and no pedestrians, then a stop with the last steering held and
  2 s standing;
- full steering: reach 0.3-0.8 m/s (from rest, or slowing from 2.5 m/s), then the full steering
  demand (0.35 rad) one way for 2 s and the other way for 2 s, as steps or at the trackers' 0.8 rad/s.

Per ride: fallen (and when), the largest roll on the foot below 1 m/s, the foot's largest load,
how long a tyre was off the ground (under 1 N) while on the foot below 1.6 m/s, and the roll and
roll rate at the worst touch-down of a support foot (largest lean, among those under 20 deg: not
the feet put down on the way over in a fall). The baseline is the same script on the
``ecas_mj`` of git revision ``--baseline`` (extracted with ``git archive``, run in a subprocess).

Run: ``python benchmarks/low_speed_steering.py [--baseline REV | --no-baseline] [--straight-below V] [--json FILE]``
(about 1 min; prints the markdown tables of BENCHMARKS.md, "Crawl speed on the foot with full steering").
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import mujoco
import numpy as np

from ecas_mj.sim.rider import LowLevelController
from ecas_mj.sim.world import build_world
from ecas_mj.types import Command
from _table import progress  # noqa: E402  (benchmarks/_table.py; run as python benchmarks/NAME.py)

DT = 0.002  # s, physics step
EVERY = 25  # physics steps per 20 Hz command
FULL_STEER = 0.35  # rad, ControlLimits.max_steer
STEER_RATE = 0.8  # rad/s, ControlLimits.max_steer_rate
DEFAULT_BASELINE = "2acf582"  # the revision before the crawl-speed foot change
ROOT = Path(__file__).resolve().parents[1]
REPLAYS = ROOT / "tests" / "data" / "low_speed_steering_replays.npz"


class Probe:
    """Per-step measurements of one ride: roll on the foot, foot load, tyres off the ground, touch-downs."""

    def __init__(self, world):
        m = world.model
        self.world = world
        wheel = {"rear": m.body("scooter/rear_wheel").id, "front": m.body("scooter/front_wheel").id}
        self.rear = {g for g in range(m.ngeom) if m.geom_bodyid[g] == wheel["rear"]}
        self.front = {g for g in range(m.ngeom) if m.geom_bodyid[g] == wheel["front"]}
        self.feet = (world.geom_support_foot, world.geom_support_foot_left)
        self.force = np.zeros(6)
        self.max_roll_foot = 0.0  # rad
        self.max_foot_load = 0.0  # N
        self.tyre_off_s = 0.0  # s
        self.touchdowns: list[tuple[float, float]] = []  # (roll, roll rate) [deg, deg/s] at each new foot's touch-down
        self._touching = [False, False]

    def sample(self, ctrl, every: int) -> None:
        """Measure now; ``every`` is the number of physics steps this sample stands for."""
        w, m, d = self.world, self.world.model, self.world.data
        e = w.ego_state()
        if not ctrl.foot_down:
            self._touching = [False, False]
            return
        if e.speed < 1.0:
            self.max_roll_foot = max(self.max_roll_foot, abs(e.roll))
        loads = {"rear": 0.0, "front": 0.0, 0: 0.0, 1: 0.0}
        for i in range(d.ncon):
            c = d.contact[i]
            if w.geom_floor not in (c.geom1, c.geom2):
                continue
            g = c.geom2 if c.geom1 == w.geom_floor else c.geom1
            key = "rear" if g in self.rear else "front" if g in self.front else self.feet.index(g) if g in self.feet else None
            if key is not None:
                mujoco.mj_contactForce(m, d, i, self.force)
                loads[key] += float(self.force[0])
        self.max_foot_load = max(self.max_foot_load, loads[0], loads[1])
        if e.speed < 1.6 and min(loads["rear"], loads["front"]) < 1.0:
            self.tyre_off_s += every * DT
        roll_rate = -float(d.qvel[w.vadr_root + 3])
        for k in (0, 1):
            touching = loads[k] > 1.0
            if touching and not self._touching[k] and ctrl.side == (1 if k else -1) and abs(e.roll) < math.radians(20):
                self.touchdowns.append((math.degrees(e.roll), math.degrees(roll_rate)))
            self._touching[k] = touching

    def result(self, fell_at) -> dict:
        worst = max(self.touchdowns, key=lambda r: abs(r[0]), default=None)
        return {"fell": fell_at is not None, "t_fall": fell_at, "max_roll_on_foot_deg": math.degrees(self.max_roll_foot),
                "max_foot_load_n": self.max_foot_load, "tyre_off_on_foot_s": self.tyre_off_s,
                "touchdowns": len(self.touchdowns), "worst_touchdown": worst}


def replay(name: str, data, straight_below: float = 0.0) -> dict:
    """The recorded commands of ``name``, then a stop with the last steering held and 2 s standing;
    below ``straight_below`` [m/s] the steering demand is replaced by 0 (to see what the handlebar does)."""
    x, y, yaw, v0 = (float(a) for a in data[name + "_start"])
    world = build_world(tuple(float(a) for a in data[name + "_area"]))
    world.reset_scooter(x, y, yaw, speed=v0)
    ctrl, probe = LowLevelController(), Probe(world)
    commands = data[name + "_commands"]
    seq = [Command(accel=float(a), steer=float(s)) for a, s in commands]
    seq += [Command(accel=-1.0, steer=float(commands[-1, 1]), speed=0.0)] * int(4.0 / (EVERY * DT))
    fell, i = None, 0
    for cmd in seq:
        if world.ego_state().speed < straight_below:
            cmd = Command(accel=cmd.accel, steer=0.0, speed=cmd.speed)
        for k in range(EVERY):
            ctrl.apply(world, cmd)
            mujoco.mj_step(world.model, world.data)
            i += 1
            if k % 5 == 0:
                probe.sample(ctrl, 5)
        if world.fallen():
            fell = i * DT
            break
    return {"name": name, **probe.result(fell)}


def full_steering(world, v: float, sign: float, v_start: float, rate: float | None) -> dict:
    """Reach v, then +-FULL_STEER (steps, or at ``rate`` [rad/s]) for 2 s each way."""
    world.reset_scooter(0.0, 0.0, 0.0, speed=v_start)
    ctrl, probe = LowLevelController(), Probe(world)
    t_hold, steer, fell = None, 0.0, None
    for i in range(int(15.0 / DT)):
        t = i * DT
        if i % EVERY == 0:
            e = world.ego_state()
            if t_hold is None and t > 0.5 and abs(e.speed - v) < 0.03:
                t_hold = t
            target = 0.0 if t_hold is None else (sign if t < t_hold + 2.0 else -sign) * FULL_STEER
            step = math.inf if rate is None else rate * EVERY * DT
            steer += min(max(target - steer, -step), step)
            cmd = Command(accel=0.5 if v_start < v else 1.0, steer=steer, speed=v)
        ctrl.apply(world, cmd)
        mujoco.mj_step(world.model, world.data)
        if t_hold is not None and i % 5 == 0:
            probe.sample(ctrl, 5)
        if world.fallen():
            fell = t
            break
        if t_hold is not None and t > t_hold + 4.0:
            break
    return {"v": v, "sign": sign, "v_start": v_start, "rate": rate, **probe.result(fell)}


def run_all(straight_below: float = 0.0) -> dict:
    t0 = time.perf_counter()
    with np.load(REPLAYS) as data:
        replays = [replay(str(n), data, straight_below) for n in progress(list(data["names"]), "replays")]
    world = build_world((-150.0, -150.0, 150.0, 150.0))
    cases = [(v, s, vs, r) for vs in (0.0, 2.5) for v in (0.3, 0.5, 0.8) for s in (1.0, -1.0) for r in (None, STEER_RATE)]
    grid = [full_steering(world, v, s, vs, r) for v, s, vs, r in progress(cases, "full-steering grid")]
    import ecas_mj
    return {"replays": replays, "grid": grid, "wall_s": time.perf_counter() - t0, "_module": ecas_mj.__file__}


def run_baseline(rev: str, straight_below: float = 0.0) -> dict:
    """This script on the ``ecas_mj`` of git revision ``rev`` (a subprocess)."""
    with tempfile.TemporaryDirectory() as tmp:
        archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "ecas_mj"], capture_output=True, check=True)
        subprocess.run(["tar", "-x", "-C", tmp], input=archive.stdout, check=True)
        out = Path(tmp) / "baseline.json"
        subprocess.run([sys.executable, str(Path(__file__).resolve()), "--only-run", "--json", str(out),
                        "--straight-below", str(straight_below)],
                       cwd=tmp, env=dict(os.environ, PYTHONPATH=tmp), check=True)
        res = json.loads(out.read_text())
    if res["_module"].startswith(str(ROOT)):
        raise RuntimeError(f"baseline run imported {res['_module']}, not revision {rev}")
    return res


def _fell(r: dict) -> str:
    return f"yes (t={r['t_fall']:.2f} s)" if r["fell"] else "no"


def _touch(r: dict) -> str:
    w = r["worst_touchdown"]
    return "-" if w is None else f"{w[0]:+.1f} / {w[1]:+.0f}"


def print_tables(res: dict, base: dict | None, rev: str) -> None:
    runs = [("this change", res)] + ([(f"baseline {rev}", base)] if base else [])
    print("| replay (recorded 20 Hz commands, then stop, steer held) | revision | fallen | max roll on the foot < 1 m/s [deg]"
          " | max foot load [N] | tyre off the ground on the foot [s] | foot touch-downs | worst touch-down roll [deg] / rate [deg/s] |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for i, r in enumerate(res["replays"]):
        for label, rr in runs:
            x = rr["replays"][i]
            print(f"| {r['name']} | {label} | {_fell(x)} | {x['max_roll_on_foot_deg']:.1f} | {x['max_foot_load_n']:.0f} | "
                  f"{x['tyre_off_on_foot_s']:.2f} | {x['touchdowns']} | {_touch(x)} |")
    print()
    print("| full steering 0.35 rad, 2 s each way, on the foot | revision | rides | falls | max roll on the foot, worst ride [deg]"
          " | mean [deg] | max foot load, worst [N] | tyre off the ground, worst ride [s] | worst touch-down roll [deg] |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    groups = [("from rest, steps", 0.0, None), ("from rest, 0.8 rad/s", 0.0, STEER_RATE),
              ("slowing from 2.5 m/s, steps", 2.5, None), ("slowing from 2.5 m/s, 0.8 rad/s", 2.5, STEER_RATE)]
    for title, vs, rate in groups:
        for label, rr in runs:
            g = [x for x in rr["grid"] if x["v_start"] == vs and x["rate"] == rate]
            falls = [x for x in g if x["fell"]]
            worst_td = max((abs(x["worst_touchdown"][0]) for x in g if x["worst_touchdown"]), default=float("nan"))
            fall_txt = f"{len(falls)}" + (" (" + ", ".join(f"{x['v']} m/s {x['sign'] * FULL_STEER:+.2f} rad first" for x in falls) + ")" if falls else "")
            print(f"| {title} (0.3/0.5/0.8 m/s, either way first) | {label} | {len(g)} | {fall_txt} | "
                  f"{max(x['max_roll_on_foot_deg'] for x in g):.1f} | {np.mean([x['max_roll_on_foot_deg'] for x in g]):.1f} | "
                  f"{max(x['max_foot_load_n'] for x in g):.0f} | {max(x['tyre_off_on_foot_s'] for x in g):.2f} | {worst_td:.1f} |")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--baseline", default=DEFAULT_BASELINE, help="git revision to compare with")
    ap.add_argument("--no-baseline", action="store_true")
    ap.add_argument("--json", default=None)
    ap.add_argument("--straight-below", type=float, default=0.0,
                    help="m/s; in the replays, a straight steering demand below this speed (default: as recorded)")
    ap.add_argument("--only-run", action="store_true", help=argparse.SUPPRESS)  # the baseline subprocess
    args = ap.parse_args(argv)
    res = run_all(args.straight_below)
    if args.only_run:
        Path(args.json).write_text(json.dumps(res))
        return
    base = None if args.no_baseline else run_baseline(args.baseline, args.straight_below)
    date = subprocess.run(["date"], capture_output=True, text=True).stdout.strip()
    print(f"date: {date}; this tree {res['wall_s']:.0f} s" + (f", baseline {base['wall_s']:.0f} s" if base else "")
          + (f"; replays with a straight steering demand below {args.straight_below} m/s" if args.straight_below else ""))
    print()
    print_tables(res, base, args.baseline)
    if args.json:
        Path(args.json).write_text(json.dumps({"date": date, "this": res, "baseline": base, "baseline_rev": args.baseline}, indent=1))


if __name__ == "__main__":
    main()
