"""Walking-pace transitions of the MuJoCo scooter + rider: starts, stops in turns, stop-and-go cycles.

Each manoeuvre drives ``LowLevelController`` on the full model (free-floating scooter on tyre
contacts, feet on real contacts) with scripted 20 Hz commands, as a tracker would:

- start: from standstill on the foot, accel 1.5 m/s^2 to 3 m/s with uniform steering noise of
  +-0.05 rad redrawn at 20 Hz (and once without noise): falls, the largest lateral deviation from
  the start line until 1 s after reaching 3 m/s, the largest handlebar excursion from the demand
  around the foot-up transition (1-2.5 m/s), the heading error at the end;
- stop in a turn: at 3 m/s in a steady turn (steer demand 0, +-0.1, +-0.2, +-0.3 rad), brake at
  3.5 m/s^2 to a stop, stand 3 s, accelerate at 1.5 m/s^2 to 3 m/s in the same turn: falls, stop
  time and distance, the foot stood on, the foot's load, the restart time;
- stop-and-go: 10 cycles of riding at 3 m/s, braking (1-3.5 m/s^2) to a stop (or, every other
  cycle, to a random 0-1.5 m/s), standing 0.5-2 s, accelerating (1-2 m/s^2) to 3 m/s, with
  random steering demands in +-0.2 rad held 0.5-1.5 s: falls, over ``--seeds`` seeds.

The baseline is the same script run on the model and controller of an earlier revision
(``--baseline REV``, default the revision before the two-foot balance), extracted with
``git archive`` into a temporary folder and run there in a subprocess: same manoeuvres, same seeds.

Run: ``python benchmarks/stop_and_go.py [--seeds 20] [--baseline REV | --no-baseline] [--json FILE]``
(prints the markdown tables of BENCHMARKS.md, section "Walking-pace transitions").
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from ecas_mj.sim.rider import LowLevelController  # noqa: E402
from ecas_mj.sim.world import build_world  # noqa: E402
from ecas_mj.types import Command  # noqa: E402

from _table import progress  # noqa: E402
from _table import fmt as _fmt  # noqa: E402  (benchmarks/_table.py; run as python benchmarks/NAME.py)

DT = 0.002  # s, physics step
CONTROL_EVERY = 25  # physics steps per 20 Hz command
DEFAULT_BASELINE = "886150e"  # the last revision with the one-foot balance (before the two-foot stop and go)
ROOT = Path(__file__).resolve().parents[1]


class Fell(Exception):
    """The scooter fell (World.fallen)."""


def _foot_extensions(world) -> tuple[float, float]:
    """(right, left) support-leg extensions [m]; an older model without a left foot gives 0 for it."""
    d = world.data
    left = float(d.qpos[world.q_foot_left]) if hasattr(world, "q_foot_left") else 0.0
    return float(d.qpos[world.q_foot]), left


def start_from_rest(world, rng, noise: float, v_target: float = 3.0, accel: float = 1.5) -> dict:
    """From standstill on the foot: accel to v_target with uniform steering noise +-noise [rad] at 20 Hz."""
    world.reset_scooter(0.0, 0.0, 0.0, speed=0.0)
    ctrl = LowLevelController()
    steer = 0.0
    max_dev, max_jump, t_reach, t = 0.0, 0.0, None, 0.0
    i = 0
    while t < 8.0:
        e = world.ego_state()
        if i % CONTROL_EVERY == 0:
            steer = float(rng.uniform(-noise, noise)) if noise > 0 else 0.0
        a = accel if e.speed < v_target else 0.0
        ctrl.apply(world, Command(accel=a, steer=steer))
        world.step()
        i += 1
        t += DT
        if world.fallen():
            return {"fell": True, "t_fall": t}
        e = world.ego_state()
        max_dev = max(max_dev, abs(e.y))
        if 1.0 <= e.speed <= 2.5:
            max_jump = max(max_jump, abs(e.steer - steer))
        if t_reach is None and e.speed >= v_target:
            t_reach = t
        if t_reach is not None and t >= t_reach + 1.0:
            break
    e = world.ego_state()
    return {"fell": False, "t_reach": t_reach, "max_lateral_m": max_dev, "max_handlebar_excursion_rad": max_jump,
            "final_heading_rad": e.yaw, "foot_up": not ctrl.foot_down}


def stop_in_turn(world, steer: float, v0: float = 3.0, decel: float = 3.5, stand: float = 3.0,
                 accel: float = 1.5) -> dict:
    """Steady turn at v0, brake at decel to a stop, stand, accelerate again to v0 in the same turn."""
    world.reset_scooter(0.0, 0.0, 0.0, speed=v0)
    ctrl = LowLevelController()
    out: dict = {"steer": steer, "fell": False, "max_roll_deg": 0.0}
    state, t, t_mark, i = "cruise", 0.0, 0.0, 0
    cmd = Command(0.0, steer, v0)
    start_xy = (0.0, 0.0)
    while t < 20.0:
        if i % CONTROL_EVERY == 0:
            e = world.ego_state()
            if state == "cruise" and t >= 2.0:
                state, t_mark, start_xy = "brake", t, (e.x, e.y)
                out["roll_before_deg"] = math.degrees(e.roll)
            elif state == "brake" and e.speed < 0.02:
                out["t_stop"] = t - t_mark
                out["stop_distance_m"] = math.hypot(e.x - start_xy[0], e.y - start_xy[1])
                state, t_mark = "stand", t
            elif state == "stand" and t >= t_mark + stand:
                right, left = _foot_extensions(world)
                side = 1 if left > right else -1
                out["foot"] = "left" if side > 0 else "right"
                out["foot_down"] = bool(ctrl.foot_down)
                out["roll_stand_deg"] = math.degrees(e.roll)
                if hasattr(world, "foot_load"):
                    out["foot_load_N"] = world.foot_load(side)
                state, t_mark = "go", t
            elif state == "go" and e.speed >= v0:
                out["t_go"] = t - t_mark
                break
            if state == "cruise":
                cmd = Command(0.0, steer, v0)
            elif state in ("brake", "stand"):
                cmd = Command(-decel, steer)
            else:
                cmd = Command(accel, steer)
        ctrl.apply(world, cmd)
        world.step()
        i += 1
        t += DT
        if state != "cruise":
            out["max_roll_deg"] = max(out["max_roll_deg"], abs(math.degrees(world.ego_state().roll)))
        if world.fallen():
            out.update(fell=True, fell_in=state, t_fall=t)
            break
    return out


def stand_up_time(world, steer: float = 0.3, v0: float = 3.0, lean_to: float = math.radians(6)) -> dict:
    """Steady turn at v0, then a straight demand at the same speed: time until |lean| < lean_to."""
    world.reset_scooter(0.0, 0.0, 0.0, speed=v0)
    ctrl = LowLevelController()
    for _ in range(int(2.0 / DT)):
        ctrl.apply(world, Command(0.0, steer, v0))
        world.step()
    lean0, t, at_stop = world.ego_state().roll, 0.0, 0.0
    while abs(world.ego_state().roll) >= lean_to and t < 3.0:
        ctrl.apply(world, Command(0.0, 0.0, v0))
        world.step()
        t += DT
        at_stop += DT if abs(world.ego_state().steer) > 0.55 else 0.0
    return {"steer": steer, "lean_from_deg": math.degrees(lean0), "lean_to_deg": math.degrees(lean_to),
            "t_s": t, "handlebar_at_stop_s": at_stop, "fell": bool(world.fallen())}


def stop_and_go(world, rng, cycles: int = 10, v_ride: float = 3.0, steer_max: float = 0.2) -> dict:
    """``cycles`` rides at v_ride with stops (or slow-downs) and starts, random steering in +-steer_max."""
    world.reset_scooter(0.0, 0.0, 0.0, speed=v_ride)
    ctrl = LowLevelController()
    clock = {"t": 0.0, "i": 0, "steer": 0.0, "next": 0.0, "cmd": Command(0.0, 0.0, v_ride)}
    feet = {"right": 0, "left": 0}

    def step(accel: float, speed):
        c = clock
        if c["t"] >= c["next"]:
            c["steer"] = float(rng.uniform(-steer_max, steer_max))
            c["next"] = c["t"] + float(rng.uniform(0.5, 1.5))
        if c["i"] % CONTROL_EVERY == 0:
            c["cmd"] = Command(accel, c["steer"], speed)
        ctrl.apply(world, c["cmd"])
        world.step()
        c["i"] += 1
        c["t"] += DT
        if world.fallen():
            raise Fell(c["t"])

    done = 0
    try:
        for k in range(cycles):
            t_end = clock["t"] + float(rng.uniform(1.0, 2.0))
            while clock["t"] < t_end:
                step(0.0, v_ride)
            decel = float(rng.uniform(1.0, 3.5))
            v_min = 0.0 if k % 2 == 0 else float(rng.uniform(0.0, 1.5))
            while world.ego_state().speed > max(v_min, 0.02):
                step(-decel, None)
            if v_min == 0.0:
                t_end = clock["t"] + float(rng.uniform(0.5, 2.0))
                while clock["t"] < t_end:
                    step(-decel, None)
                right, left = _foot_extensions(world)
                feet["left" if left > right else "right"] += 1
            accel = float(rng.uniform(1.0, 2.0))
            t_end = clock["t"] + 8.0
            while world.ego_state().speed < v_ride and clock["t"] < t_end:
                step(accel, None)
            done += 1
    except Fell as fell:
        return {"fell": True, "t_fall": float(fell.args[0]), "cycles_done": done, "feet": feet}
    return {"fell": False, "cycles_done": done, "sim_s": clock["t"], "feet": feet}


def run_all(seeds: int) -> dict:
    """Every manoeuvre of this benchmark on the installed (or PYTHONPATH) ecas_mj."""
    t0 = time.perf_counter()
    open_area = build_world((-150.0, -150.0, 150.0, 150.0))
    res: dict = {}
    res["start"] = {"no_noise": start_from_rest(open_area, np.random.default_rng(0), 0.0),
                    "noise": [start_from_rest(open_area, np.random.default_rng(s), 0.05)
                              for s in progress(range(seeds), "noisy starts")]}
    res["stand_up"] = stand_up_time(open_area)
    res["stop_in_turn"] = [stop_in_turn(open_area, s) for s in (0.3, -0.3, 0.2, -0.2, 0.1, -0.1, 0.0)]
    res["stop_and_go"] = [stop_and_go(open_area, np.random.default_rng(1000 + s)) for s in progress(range(seeds), "stop-and-go cycles")]
    res["wall_s"] = time.perf_counter() - t0
    return res


def run_baseline(rev: str, seeds: int) -> dict:
    """This script's manoeuvres on the model and controller of git revision ``rev`` (a subprocess)."""
    with tempfile.TemporaryDirectory() as tmp:
        archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "ecas_mj"], capture_output=True, check=True)
        subprocess.run(["tar", "-x", "-C", tmp], input=archive.stdout, check=True)
        out = Path(tmp) / "baseline.json"
        env = dict(os.environ, PYTHONPATH=tmp)
        subprocess.run([sys.executable, str(Path(__file__).resolve()), "--only-run", "--seeds", str(seeds),
                        "--json", str(out)], cwd=tmp, env=env, check=True)
        res = json.loads(out.read_text())
    if res.get("_module", "").startswith(str(ROOT)):
        raise RuntimeError(f"baseline run imported {res['_module']}, not revision {rev}")
    return res


def _start_summary(res: dict) -> dict:
    runs = res["start"]["noise"]
    ok = [r for r in runs if not r["fell"]]
    return {"n": len(runs), "falls": sum(r["fell"] for r in runs),
            "max_lateral": max((r["max_lateral_m"] for r in ok), default=None),
            "mean_lateral": float(np.mean([r["max_lateral_m"] for r in ok])) if ok else None,
            "max_jump": max((r["max_handlebar_excursion_rad"] for r in ok), default=None),
            "max_heading": max((abs(r["final_heading_rad"]) for r in ok), default=None)}


def print_tables(new: dict, base: dict | None, rev: str | None) -> None:
    cols = [("this change", new)] + ([(f"baseline {rev}", base)] if base else [])
    print("| start from rest, 1.5 m/s^2 to 3 m/s | " + " | ".join(c for c, _ in cols) + " |")
    print("| --- |" + " --- |" * len(cols))
    rows = [("no steering noise: fallen", lambda r: _fmt(r["start"]["no_noise"]["fell"])),
            ("no noise: max lateral deviation [m]", lambda r: _fmt(r["start"]["no_noise"].get("max_lateral_m"), 3)),
            ("no noise: max handlebar - demand at 1-2.5 m/s [rad]",
             lambda r: _fmt(r["start"]["no_noise"].get("max_handlebar_excursion_rad"), 3)),
            ("no noise: heading at the end [rad]", lambda r: _fmt(r["start"]["no_noise"].get("final_heading_rad"), 3))]
    for label, f in rows:
        print(f"| {label} | " + " | ".join(f(r) for _, r in cols) + " |")
    for key, label, nd in (("falls", "+-0.05 rad noise at 20 Hz: falls / runs", None),
                           ("max_lateral", "noise: max lateral deviation, worst run [m]", 3),
                           ("mean_lateral", "noise: max lateral deviation, mean over runs [m]", 3),
                           ("max_jump", "noise: max handlebar - demand at 1-2.5 m/s, worst run [rad]", 3),
                           ("max_heading", "noise: heading error at the end, worst run [rad]", 3)):
        vals = []
        for _, r in cols:
            s = _start_summary(r)
            vals.append(f"{s['falls']} / {s['n']}" if key == "falls" else _fmt(s[key], nd))
        print(f"| {label} | " + " | ".join(vals) + " |")
    print()
    print("| standing up at 3 m/s from the 0.3 rad turn (straight demand) | " + " | ".join(c for c, _ in cols) + " |")
    print("| --- |" + " --- |" * len(cols))
    print("| lean from / to [deg] | " + " | ".join(f"{r['stand_up']['lean_from_deg']:.1f} / {r['stand_up']['lean_to_deg']:.0f}" for _, r in cols) + " |")
    print("| time [s] | " + " | ".join(_fmt(r["stand_up"]["t_s"]) for _, r in cols) + " |")
    print("| of it with the handlebar at its stop (> 0.55 rad) [s] | " + " | ".join(_fmt(r["stand_up"]["handlebar_at_stop_s"]) for _, r in cols) + " |")
    print()
    print("| stop in a turn at 3 m/s, brake 3.5 m/s^2, stand 3 s, go to 3 m/s | steer [rad] | lean before [deg] "
          "| fallen | stop [s] | stop distance [m] | max lean [deg] | stands on | lean standing [deg] | foot load [N] | restart to 3 m/s [s] |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for name, r in cols:
        for s in r["stop_in_turn"]:
            fell = f"yes ({s.get('fell_in')}, t={s.get('t_fall', 0):.2f} s)" if s["fell"] else "no"
            print(f"| {name} | {s['steer']:+.1f} | {_fmt(s.get('roll_before_deg'), 1)} | {fell} | {_fmt(s.get('t_stop'))} | "
                  f"{_fmt(s.get('stop_distance_m'))} | {_fmt(s.get('max_roll_deg'), 1)} | {s.get('foot', '-')} | "
                  f"{_fmt(s.get('roll_stand_deg'), 1)} | {_fmt(s.get('foot_load_N'), 0)} | {_fmt(s.get('t_go'))} |")
    print()
    print("| 10 stop-and-go cycles, random steering +-0.2 rad | runs | falls | cycles completed (of 10 per run) "
          "| stops on the right / left foot | simulated [s] |")
    print("| --- | --- | --- | --- | --- | --- |")
    for name, r in cols:
        runs = r["stop_and_go"]
        falls = sum(x["fell"] for x in runs)
        done = sum(x["cycles_done"] for x in runs)
        right = sum(x["feet"]["right"] for x in runs)
        left = sum(x["feet"]["left"] for x in runs)
        sim = sum(x.get("sim_s", x.get("t_fall", 0.0)) for x in runs)
        print(f"| {name} | {len(runs)} | {falls} | {done} / {10 * len(runs)} | {right} / {left} | {sim:.0f} |")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=20, help="runs of the noisy start and of the stop-and-go cycles")
    ap.add_argument("--baseline", default=DEFAULT_BASELINE, help="git revision to compare with")
    ap.add_argument("--no-baseline", action="store_true")
    ap.add_argument("--json", default=None)
    ap.add_argument("--only-run", action="store_true", help=argparse.SUPPRESS)  # the baseline subprocess
    args = ap.parse_args(argv)
    import ecas_mj.sim.rider as low_level

    if args.only_run:
        res = run_all(args.seeds)
        res["_module"] = low_level.__file__
        Path(args.json).write_text(json.dumps(res, default=float))
        return 0
    t0 = time.perf_counter()
    new = run_all(args.seeds)
    base = None if args.no_baseline else run_baseline(args.baseline, args.seeds)
    meta = {"date": subprocess.run(["date"], capture_output=True, text=True).stdout.strip(),
            "python": platform.python_version(), "mujoco": mujoco.__version__, "load_avg": os.getloadavg(),
            "wall_s": time.perf_counter() - t0,
            "command": "python benchmarks/stop_and_go.py " + " ".join(argv if argv is not None else sys.argv[1:])}
    print(f"Date: {meta['date']}; mujoco {meta['mujoco']}; load average {', '.join(f'{x:.1f}' for x in meta['load_avg'])}\n")
    print_tables(new, base, None if args.no_baseline else args.baseline)
    print(f"\n(benchmark wall time {meta['wall_s']:.0f} s)")
    if args.json:
        Path(args.json).write_text(json.dumps({"new": new, "baseline": base, "meta": meta}, indent=2, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
