"""Vehicle dynamics of the MuJoCo scooter + rider: acceleration, speed cap, braking, steady turns,
long straight and slalom rides, physics and rendering speed.

Every manoeuvre runs the real model (free-floating scooter on tyre contacts, rider balance by
steering into the lean, foot down below walking pace) through ``LowLevelController`` at 2 ms.
The references beside each number are the kinematic bicycle (yaw rate v tan(delta) / L) and the
steady-turn lean atan(v^2 / (g R)); the physics-speed baseline is raw ``mj_step`` of the same model.

Physics speed is measured in separate processes, alternating this tree with the ``ecas_mj`` of an
earlier revision (``--baseline REV``, extracted with ``git archive``; ``--no-baseline`` to skip), in
``--physics-rounds`` rounds (medians), in wall time and in the process's CPU time, with a table of
where a step's time goes (each part timed alone). ``--physics-only`` runs just those tables.

Run: ``python benchmarks/vehicle_dynamics.py [--data-dir D] [--json out.json] [--quick] [--physics-only]``
(prints the markdown tables of BENCHMARKS.md, section "Vehicle dynamics").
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

from ecas_mj.sim.rider import LowLevelConfig, LowLevelController  # noqa: E402
from ecas_mj.sim.constants import WHEELBASE  # noqa: E402
from ecas_mj.sim.drive import pure_pursuit_curvature  # noqa: E402
from ecas_mj.sim.world import build_world  # noqa: E402
from ecas_mj.types import Command  # noqa: E402

from _table import progress  # noqa: E402
from _table import fmt as _fmt  # noqa: E402  (benchmarks/_table.py; run as python benchmarks/NAME.py)

DT = 0.002  # s
CONTROL_EVERY = 25  # physics steps per 20 Hz control update
G = 9.81
V_MAX = 20 / 3.6
PHYSICS_BASELINE = "634bd49"  # the revision before the physics-speed work (pedestrians with mass, Python-heavy updates)


def _ride(world, ctrl, command_fn, seconds, on_step=None):
    """Run ``seconds``; ``command_fn(ego) -> Command`` is called at 20 Hz; ``on_step(i, world)`` every step."""
    n = int(round(seconds / DT))
    cmd = None
    for i in range(n):
        if i % CONTROL_EVERY == 0:
            cmd = command_fn(world.ego_state())
        ctrl.apply(world, cmd)
        world.step()
        if on_step is not None and on_step(i, world) is False:
            return i + 1
    return n


def acceleration_and_top_speed(world) -> dict:
    """Full throttle from rest (foot down) for 25 s: times to speed marks, the highest speed held."""
    world.reset_scooter(0.0, 0.0, 0.0, speed=0.0)
    ctrl = LowLevelController()
    marks = {10: None, 15: None, 19: None, 20: None}
    speeds = []

    def on_step(i, w):
        v = w.ego_state().speed
        speeds.append(v)
        t = (i + 1) * DT
        for kmh in marks:
            if marks[kmh] is None and v * 3.6 >= kmh:
                marks[kmh] = t

    _ride(world, ctrl, lambda e: Command(accel=3.0, steer=0.0, speed=None), 25.0, on_step)
    s = np.array(speeds)
    return {
        "t_0_10_kmh": marks[10], "t_0_15_kmh": marks[15], "t_0_19_kmh": marks[19], "t_0_20_kmh": marks[20],
        "v_max_kmh": float(s.max() * 3.6), "v_last10s_mean_kmh": float(s[-5000:].mean() * 3.6),
        "cap_kmh": 20.0 * 1.05, "fallen": bool(world.fallen()),
    }


def braking(world, demand: float) -> dict:
    """From 20 km/h, straight, brake demand ``demand`` m/s^2 to a stop."""
    world.reset_scooter(0.0, 0.0, 0.0, speed=V_MAX)
    ctrl = LowLevelController()
    x0 = world.ego_state().x
    state = {"t": None, "max_roll": 0.0, "max_pitch": 0.0, "rear_air": 0.0, "fallen": False, "peak": 0.0}
    prev_v = [V_MAX]
    rear = world.model.geom("scooter/rear_tyre").id

    def on_step(i, w):
        e = w.ego_state()
        state["max_roll"] = max(state["max_roll"], abs(e.roll))
        R = w.data.xmat[w.body_deck].reshape(3, 3)
        state["max_pitch"] = max(state["max_pitch"], abs(math.asin(max(-1.0, min(1.0, -R[2, 0])))))
        touching = any(rear in (int(c.geom1), int(c.geom2)) for c in w.data.contact[: w.data.ncon])
        state["rear_air"] += 0.0 if touching else DT
        if i % 25 == 24:
            state["peak"] = max(state["peak"], (prev_v[0] - e.speed) / (25 * DT))
            prev_v[0] = e.speed
        state["fallen"] = state["fallen"] or w.fallen()
        if e.speed < 0.02 and state["t"] is None:
            state["t"] = (i + 1) * DT
            state["x"] = e.x
            return False
        return True

    _ride(world, ctrl, lambda e: Command(accel=-demand, steer=0.0, speed=0.0), 6.0, on_step)
    # stand on the foot for 2 s after the stop
    _ride(world, ctrl, lambda e: Command(accel=0.0, steer=0.0, speed=0.0), 2.0,
          lambda i, w: state.__setitem__("fallen", state["fallen"] or w.fallen()))
    t = state["t"]
    return {
        "demand": demand, "t_stop": t, "mean_decel": V_MAX / t if t else None,
        "peak_decel_50ms": state["peak"], "stopping_distance": (state["x"] - x0) if t else None,
        "max_roll_deg": math.degrees(state["max_roll"]), "max_pitch_deg": math.degrees(state["max_pitch"]),
        "rear_wheel_airborne_s": state["rear_air"], "fallen": state["fallen"], "foot_down_after": ctrl.foot_down,
    }


def steady_turn(world, speed: float, radius: float) -> dict:
    """Constant curvature demand 1/R at ``speed``: 10 s to settle, averages over the last 4 s."""
    world.reset_scooter(0.0, 0.0, 0.0, speed=speed)
    ctrl = LowLevelController()
    steer_cmd = math.atan(WHEELBASE / radius)
    rec = []

    def on_step(i, w):
        if i * DT >= 6.0:
            e = w.ego_state()
            rec.append((e.yaw_rate, e.steer, e.roll, e.speed))

    _ride(world, ctrl, lambda e: Command(accel=0.0, steer=steer_cmd, speed=speed), 10.0, on_step)
    r, delta, roll, v = np.mean(np.array(rec), axis=0)
    kin = v * math.tan(delta) / WHEELBASE
    r_actual = v / r
    roll_ref = math.atan(v * v / (G * r_actual))
    return {
        "speed": float(v), "radius_cmd": radius, "radius": float(r_actual), "steer_deg": math.degrees(delta),
        "yaw_rate": float(r), "yaw_rate_kinematic": kin, "yaw_rate_err_pct": 100 * (r - kin) / kin,
        "roll_deg": math.degrees(roll), "roll_ref_deg": math.degrees(roll_ref),
        "roll_err_deg": math.degrees(roll - roll_ref), "fallen": bool(world.fallen()),
    }


def path_ride(world, speed: float, seconds: float, path_y, lookahead_time: float, half_width: float,
              pushes: bool, rng: np.random.Generator, lean_rate_limit: float | None = None) -> dict:
    """Ride along y = path_y(x) with pure pursuit at ``speed``; optional random lateral pushes.

    ``lean_rate_limit`` [rad/s]: the tracker's curvature command moves at most as fast as asks the
    steady-turn lean atan(v^2 kappa / g) to change at this rate (kappa rate <= limit g / v^2, v at
    least 1.3 m/s), a rider-like limit on how fast the lean demand changes; None: no limit.
    """
    world.reset_scooter(0.0, path_y(0.0), math.atan2(path_y(0.1) - path_y(0.0), 0.1), speed=speed)
    ctrl = LowLevelController()
    next_push = rng.uniform(1.0, 3.0) if pushes else math.inf
    push_end = -1.0
    st = {"max_err": 0.0, "max_abs_y": 0.0, "max_roll": 0.0, "fallen": False, "n_push": 0, "speeds": []}

    held = {"kappa": None}

    def command(e):
        look = max(2.0, lookahead_time * e.speed)
        kappa = pure_pursuit_curvature(e.x, e.y, e.yaw, e.x + look, path_y(e.x + look))
        if lean_rate_limit is not None:
            prev = kappa if held["kappa"] is None else held["kappa"]
            step = lean_rate_limit * G / max(e.speed, 1.3) ** 2 * CONTROL_EVERY * DT
            kappa = prev + min(max(kappa - prev, -step), step)
            held["kappa"] = kappa
        return Command(accel=0.0, steer=math.atan(WHEELBASE * kappa), speed=speed)

    def on_step(i, w):
        nonlocal next_push, push_end
        t = (i + 1) * DT
        if t >= next_push:
            w.data.xfrc_applied[w.body_rider, 1] = rng.choice([-1.0, 1.0]) * rng.uniform(40.0, 80.0)  # N
            push_end, next_push = t + 0.2, t + rng.uniform(2.0, 4.0)
            st["n_push"] += 1
        elif t >= push_end:
            w.data.xfrc_applied[w.body_rider, 1] = 0.0
        if i % 10 == 0:
            e = w.ego_state()
            if e.t > 2.0:  # past the first path point
                st["max_err"] = max(st["max_err"], abs(e.y - path_y(e.x)))
                st["max_abs_y"] = max(st["max_abs_y"], abs(e.y))
            st["max_roll"] = max(st["max_roll"], abs(e.roll))
            st["speeds"].append(e.speed)
            st["fallen"] = st["fallen"] or w.fallen()

    _ride(world, ctrl, command, seconds, on_step)
    world.data.xfrc_applied[:] = 0.0
    e = world.ego_state()
    return {
        "speed": speed, "seconds": seconds, "distance": e.x, "lookahead_s": lookahead_time,
        "max_path_error": st["max_err"], "max_abs_y": st["max_abs_y"], "half_width": half_width,
        "left_lane": bool(st["max_abs_y"] > half_width), "max_roll_deg": math.degrees(st["max_roll"]),
        "mean_speed": float(np.mean(st["speeds"])), "pushes": st["n_push"], "fallen": st["fallen"],
        "lean_rate_limit": lean_rate_limit,
    }


def coast_down(world, speeds=(2.0, 3.5, 5.5)) -> dict:
    """Motor and brakes off, rider balancing: resistance F(v) = m_eff * decel, fitted as c0 + c2 v^2."""
    m_eff = 87.5 + (0.00576 + 0.0084375) / 0.11**2  # kg, with the wheels' rotational inertia
    rows = []
    for v0 in speeds:
        world.reset_scooter(0.0, 0.0, 0.0, speed=v0)
        ctrl = LowLevelController()
        rec = []
        for i in range(int(1.5 / DT)):
            ctrl.apply(world, Command(accel=0.0, steer=0.0, speed=None))
            world.data.ctrl[[world.act_motor, world.act_front_brake, world.act_rear_brake]] = 0.0
            world.step()
            if i >= int(0.5 / DT):
                rec.append(world.ego_state().speed)
        v = np.array(rec)
        decel = -np.polyfit(np.arange(v.size) * DT, v, 1)[0]
        rows.append((float(v.mean()), float(m_eff * decel)))
    vv, ff = np.array(rows).T
    c2, c0 = np.polyfit(vv**2, ff, 1)
    return {"points": rows, "c0_N": float(c0), "cda_m2": float(c2 / 0.6125)}


def held_handlebar(world, speed: float) -> dict:
    """Baseline: no rider balance (handlebar servo held at zero, no foot): time until the scooter falls."""
    world.reset_scooter(0.0, 0.0, 0.0, speed=speed)
    world.data.qvel[world.vadr_root + 3] = 0.02  # a tiny initial roll rate [rad/s]
    t_fall = None
    for i in range(int(10.0 / DT)):
        world.data.ctrl[:] = 0.0
        world.step()
        if world.fallen():
            t_fall = (i + 1) * DT
            break
    return {"speed": speed, "t_fall": t_fall}


def physics_speed(world_empty, world_peds, replay, seconds: float) -> list[dict]:
    """Steps per second of raw mj_step, with the controller, and with replayed pedestrians."""
    rows = []
    n = int(round(seconds / DT))

    def timed(label, world, body):
        world.reset_scooter(0.0, 0.0, 0.0, speed=4.0)
        ctrl = LowLevelController()
        cmd = Command(0.0, 0.0, 4.0)
        t, c = time.perf_counter(), time.process_time()
        body(world, ctrl, cmd, n)
        wall, cpu = time.perf_counter() - t, time.process_time() - c
        rows.append({"case": label, "steps_per_s": n / wall, "x_real_time": n * DT / wall, "x_real_time_cpu": n * DT / cpu})

    def raw(world, ctrl, cmd, n):
        m, d = world.model, world.data
        for _ in range(n):
            mujoco.mj_step(m, d)

    def with_ctrl(world, ctrl, cmd, n):
        m, d = world.model, world.data
        for _ in range(n):
            ctrl.apply(world, cmd)
            mujoco.mj_step(m, d)

    def with_peds(every):
        def body(world, ctrl, cmd, n):
            m, d = world.model, world.data
            for i in range(n):
                if i % every == 0:
                    world.set_pedestrians(*replay.poses(i * DT))
                ctrl.apply(world, cmd)
                mujoco.mj_step(m, d)
        return body

    timed("raw mj_step, scooter only (baseline)", world_empty, raw)
    timed("mj_step + LowLevelController", world_empty, with_ctrl)
    timed(f"+ {world_peds.n_pedestrians} replayed pedestrians, moved every 10 ms", world_peds, with_peds(5))
    timed(f"+ {world_peds.n_pedestrians} replayed pedestrians, moved every 2 ms", world_peds, with_peds(1))
    return rows


def step_costs(world_empty, world_peds, replay, n: int = 5000) -> list[dict]:
    """Where a step's time goes: CPU microseconds per call of each part, measured alone."""
    rows = []

    def timed(label, world, body):
        world.reset_scooter(2.0, 6.0, 0.0, speed=4.0)  # inside the pedestrians' area
        if world.n_pedestrians:
            world.set_pedestrians(*replay.poses(5.0))  # the crowd of t = 5 s, standing
        c = time.process_time()
        body(world)
        rows.append({"part": label, "us_per_call_cpu": (time.process_time() - c) / n * 1e6})

    def step(world):
        m, d = world.model, world.data
        for _ in range(n):
            mujoco.mj_step(m, d)

    def control(world):
        ctrl, cmd = LowLevelController(), Command(0.0, 0.0, 4.0)
        for _ in range(n):
            ctrl.apply(world, cmd)

    def poses(world):
        for i in range(n):
            replay.poses(i * DT)

    def set_peds(world):
        xy, yaw, visible = replay.poses(5.0)
        for _ in range(n):
            world.set_pedestrians(xy, yaw, visible)

    timed("mj_step, scooter only", world_empty, step)
    timed(f"mj_step, scooter + {world_peds.n_pedestrians} pedestrians (t = 5 s, standing)", world_peds, step)
    # the same world with the mocap bodies given the mass their default-density geoms had before
    # (296 kg each; body_mass is what MuJoCo's air-drag model skips on when zero)
    ped_bodies = [world_peds.model.body(f"ped_{i}").id for i in range(world_peds.n_pedestrians)]
    mass = world_peds.model.body_mass[ped_bodies].copy()
    world_peds.model.body_mass[ped_bodies] = 295.7  # kg
    timed("  the same, pedestrians of 296 kg (before: default-density geoms)", world_peds, step)
    world_peds.model.body_mass[ped_bodies] = mass
    timed("LowLevelController.apply", world_empty, control)
    timed("PedestrianReplay.poses", world_peds, poses)
    timed("World.set_pedestrians", world_peds, set_peds)
    return rows


def fingerprints() -> dict:
    """Hashes of two scripted rides, to show that the speed work left the dynamics bit-identical:
    the controls of LowLevelController at every step of 72 s through every phase (speed changes,
    turns, braking to a stop in a turn, standing on either foot, starting again, lateral pushes), and
    the trajectory of a ride in which a pedestrian walks into the scooter (real contacts)."""
    import hashlib

    flat = build_world((-10.0, -40.0, 400.0, 40.0))
    rng = np.random.default_rng(3)
    h = hashlib.sha256()
    for case in range(3):
        flat.reset_scooter(0.0, 0.0, 0.0, speed=(0.0, 4.0, 2.0)[case])
        ctrl = LowLevelController()
        cmd = Command(0.0, 0.0, 0.0)
        for i in range(int(24.0 / DT)):
            t = i * DT
            if i % CONTROL_EVERY == 0:
                phase = t % 12.0
                steer = 0.25 * math.sin(0.7 * t) + rng.uniform(-0.05, 0.05)
                if phase < 5.0:
                    cmd = Command(accel=1.5, steer=steer, speed=4.0 + case)
                elif phase < 8.0:
                    cmd = Command(accel=-3.5, steer=0.3 * (1 if case % 2 else -1), speed=0.0)
                else:
                    cmd = Command(accel=0.0, steer=steer, speed=0.0)
                if case == 2 and i % 500 == 0:
                    flat.data.xfrc_applied[flat.body_rider, 1] = rng.uniform(-60.0, 60.0)  # N
                elif case == 2 and i % 500 == 100:
                    flat.data.xfrc_applied[flat.body_rider, 1] = 0.0
            ctrl.apply(flat, cmd)
            h.update(flat.data.ctrl.tobytes())
            mujoco.mj_step(flat.model, flat.data)
        h.update(flat.data.qpos.tobytes())
        flat.data.xfrc_applied[:] = 0.0
    controls = h.hexdigest()[:16]

    world = build_world((-5.0, -4.0, 40.0, 4.0), n_pedestrians=4)
    world.reset_scooter(0.0, 0.0, 0.0, speed=3.0)
    ctrl = LowLevelController()
    h = hashlib.sha256()
    contact_steps = 0
    visible = np.array([False, False, True, False])
    for i in range(3000):
        t = i * DT
        xy = np.array([[30.0, 30.0], [30.0, 30.0], [6.0 - 0.6 * t, 0.25], [30.0, 30.0]])  # walks at the scooter
        world.set_pedestrians(xy, np.full(4, math.pi), visible)
        ctrl.apply(world, Command(0.0, 0.0, 3.0))
        mujoco.mj_step(world.model, world.data)
        h.update(world.data.qpos.tobytes())
        contact_steps += int(world.pedestrian_contacts().size > 0)
    return {"controls_72s": controls, "pedestrian_collision": h.hexdigest()[:16], "pedestrian_contact_steps": contact_steps}


def physics_only(data_dir, seconds: float, with_fingerprints: bool = False) -> dict:
    """The physics-speed and step-cost tables alone (what ``--physics-json`` runs in a subprocess)."""
    from ecas_mj.sim import rider as low_level
    from ecas_mj.sim.replay import load_replay

    flat = build_world((-10.0, -40.0, 400.0, 40.0))
    replay = load_replay("zara1", 0.0, 60.0, data_dir)
    peds = build_world((-1.0, 1.0, 16.5, 12.0), replay.n_slots)
    for world in (flat, peds):  # warm-up (first calls, caches): 2 s of each world, not timed
        world.reset_scooter(0.0, 0.0, 0.0, speed=4.0)
        ctrl = LowLevelController()
        for i in range(1000):
            if i % 5 == 0 and world.n_pedestrians:
                world.set_pedestrians(*replay.poses(i * DT))
            ctrl.apply(world, Command(0.0, 0.0, 4.0))
            mujoco.mj_step(world.model, world.data)
    load0 = os.getloadavg()[0]
    res = {"physics": physics_speed(flat, peds, replay, seconds), "costs": step_costs(flat, peds, replay),
           "load_1min": [load0, os.getloadavg()[0]], "_module": low_level.__file__}
    if with_fingerprints:
        res["fingerprints"] = fingerprints()
    return res


def physics_rounds(rev: str | None, rounds: int, data_dir, seconds: float) -> dict:
    """``rounds`` alternating subprocess runs of ``physics_only`` on this tree and (if ``rev``) on git
    revision ``rev`` (its ``ecas_mj`` extracted with ``git archive``); the median of each number."""
    root = Path(__file__).resolve().parents[1]
    script = str(Path(__file__).resolve())
    runs: dict = {"new": [], "baseline": []}
    with tempfile.TemporaryDirectory() as tmp:
        if rev:
            archive = subprocess.run(["git", "-C", str(root), "archive", rev, "ecas_mj"], capture_output=True, check=True)
            subprocess.run(["tar", "-x", "-C", tmp], input=archive.stdout, check=True)
        for r in range(rounds):
            for which in (("new", "baseline") if rev else ("new",)):
                out = Path(tmp) / f"{which}_{r}.json"
                cmd = [sys.executable, script, "--physics-json", str(out), "--physics-seconds", str(seconds)]
                if r == rounds - 1:
                    cmd.append("--fingerprints")  # after the timed part, in the last round only
                if data_dir:
                    cmd += ["--data-dir", os.path.abspath(data_dir)]
                env = dict(os.environ, PYTHONPATH=tmp) if which == "baseline" else dict(os.environ)
                subprocess.run(cmd, cwd=tmp if which == "baseline" else str(root), env=env, check=True)
                res = json.loads(out.read_text())
                from_tree = res["_module"].startswith(str(root))
                if from_tree != (which == "new"):
                    raise RuntimeError(f"{which} physics run imported {res['_module']}")
                runs[which].append(res)

    def median(rs):
        if not rs:
            return None
        phys = [{"case": row["case"], **{k: float(np.median([r["physics"][i][k] for r in rs]))
                                         for k in ("steps_per_s", "x_real_time", "x_real_time_cpu")}}
                for i, row in enumerate(rs[0]["physics"])]
        costs = [{"part": row["part"], "us_per_call_cpu": float(np.median([r["costs"][i]["us_per_call_cpu"] for r in rs]))}
                 for i, row in enumerate(rs[0]["costs"])]
        loads = [x for r in rs for x in r["load_1min"]]
        return {"physics": phys, "costs": costs, "load_1min_range": [min(loads), max(loads)], "rounds": len(rs),
                "fingerprints": rs[-1].get("fingerprints")}

    return {"new": median(runs["new"]), "baseline": median(runs["baseline"]), "baseline_rev": rev, "runs": runs}


def print_physics(ph: dict) -> None:
    new, base, rev = ph["new"], ph["baseline"], ph["baseline_rev"]
    head = "| physics speed (2 ms step, no rendering) | steps/s (wall) | x real time (wall) | x real time (process CPU time) |"
    sep = "| --- | --- | --- | --- |"
    if base:
        head += f" baseline {rev}: x real time (wall) | baseline {rev}: x real time (CPU) |"
        sep += " --- | --- |"
    print(head + "\n" + sep)
    for i, p in enumerate(new["physics"]):
        line = f"| {p['case']} | {p['steps_per_s']:.0f} | {p['x_real_time']:.1f} | {p['x_real_time_cpu']:.1f} |"
        if base:
            b = base["physics"][i]
            line += f" {b['x_real_time']:.1f} | {b['x_real_time_cpu']:.1f} |"
        print(line)
    head = "\n| where a step's time goes (each part alone) | CPU time per call [us] |"
    sep = "| --- | --- |"
    if base:
        head += f" baseline {rev} [us] |"
        sep += " --- |"
    print(head + "\n" + sep)
    for i, c in enumerate(new["costs"]):
        line = f"| {c['part']} | {c['us_per_call_cpu']:.1f} |"
        if base:
            line += f" {base['costs'][i]['us_per_call_cpu']:.1f} |"
        print(line)
    loads = new["load_1min_range"] + (base["load_1min_range"] if base else [])
    print(f"\n(median of {new['rounds']} alternating rounds; 1-min load average during them {min(loads):.2f}-{max(loads):.2f})")
    if base and new.get("fingerprints") and base.get("fingerprints"):
        fn, fb = new["fingerprints"], base["fingerprints"]
        print(f"\n| same dynamics as baseline {rev}? | this tree | baseline {rev} | identical |\n| --- | --- | --- | --- |")
        for key, label in (("controls_72s", "LowLevelController's controls, every step of 72 s through every phase (sha256)"),
                           ("pedestrian_collision", "trajectory of a pedestrian walking into the scooter, 6 s (sha256)"),
                           ("pedestrian_contact_steps", "steps with a real pedestrian contact in that ride")):
            print(f"| {label} | {fn[key]} | {fb[key]} | {_fmt(fn[key] == fb[key])} |")


def render_speed(world_peds, replay, frames: int) -> list[dict]:
    from ecas_mj.sim.render import RenderConfig, SceneRenderer, VideoWriter

    rows = []
    world_peds.reset_scooter(2.0, 6.0, 0.0, speed=3.0)
    world_peds.set_pedestrians(*replay.poses(5.0))
    mujoco.mj_forward(world_peds.model, world_peds.data)
    with SceneRenderer(world_peds.model, RenderConfig(width=640, height=480)) as r:
        for cam in ("chase", "top"):
            r.render(world_peds.data, cam)
            t = time.perf_counter()
            for _ in range(frames):
                r.render(world_peds.data, cam)
            rows.append({"case": f"render 640x480, camera {cam}", "fps": frames / (time.perf_counter() - t)})
        import tempfile

        with tempfile.TemporaryDirectory() as tmp:
            t = time.perf_counter()
            with VideoWriter(os.path.join(tmp, "v.mp4"), 640, 480, 30) as out:
                for _ in range(frames):
                    out.add(r.render(world_peds.data, "chase"))
            rows.append({"case": "render 640x480 + H.264 encode (chase)", "fps": frames / (time.perf_counter() - t)})
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data-dir", default=os.environ.get("ECAS_MJ_DATA"), help="ETH/UCY (for the pedestrian rows)")
    ap.add_argument("--json", default=None)
    ap.add_argument("--quick", action="store_true", help="shorter timing runs")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--physics-only", action="store_true", help="only the physics-speed tables (about 1 min)")
    ap.add_argument("--physics-rounds", type=int, default=5, help="alternating rounds of the physics-speed runs")
    ap.add_argument("--physics-seconds", type=float, default=None, help="simulated seconds per physics-speed row")
    ap.add_argument("--baseline", default=PHYSICS_BASELINE, help="git revision whose physics speed is shown beside")
    ap.add_argument("--no-baseline", action="store_true")
    ap.add_argument("--physics-json", default=None, help=argparse.SUPPRESS)  # one physics run (a subprocess)
    ap.add_argument("--fingerprints", action="store_true", help=argparse.SUPPRESS)  # with --physics-json
    args = ap.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    seconds = args.physics_seconds or (6.0 if args.quick else 20.0)
    if args.physics_json:
        with open(args.physics_json, "w") as f:
            json.dump(physics_only(args.data_dir, seconds, args.fingerprints), f, default=float)
        return 0
    rev = None if args.no_baseline else args.baseline
    if args.physics_only:
        load = os.getloadavg()
        date = subprocess.run(["date"], capture_output=True, text=True).stdout.strip()
        ph = physics_rounds(rev, args.physics_rounds, args.data_dir, seconds)
        print(f"Date: {date}; mujoco {mujoco.__version__}; load average at start {', '.join(f'{x:.2f}' for x in load)}\n")
        print_physics(ph)
        if args.json:
            with open(args.json, "w") as f:
                json.dump({"physics": ph, "load_avg_start": load, "date": date}, f, indent=2, default=float)
        return 0
    from ecas_mj.sim.replay import load_replay

    t_start = time.perf_counter()
    flat = build_world((-10.0, -40.0, 400.0, 40.0))
    res: dict = {}
    res["accel"] = acceleration_and_top_speed(flat)
    res["brake"] = [braking(flat, d) for d in (3.5, LowLevelConfig().max_decel)]
    res["turns"] = [steady_turn(flat, v, R) for v, R in progress(((2.0, 4.0), (2.0, 8.0), (4.0, 8.0), (4.0, 16.0), (5.5, 12.0),
                                                                   (5.5, 24.0)), "steady turns")]
    res["held"] = [held_handlebar(flat, v) for v in (2.0, 4.0, 5.5)]
    res["coast"] = coast_down(flat)
    lane = build_world((-10.0, -0.75, 260.0, 0.75))  # a 1.5 m lane between kerbs
    res["straight"] = [path_ride(lane, 4.0, 60.0, lambda x: 0.0, 2.0, 0.75, pushes, rng) for pushes in (False, True)]
    slalom_y = lambda x: 1.0 * math.sin(2 * math.pi * x / 20.0)  # noqa: E731  cones 10 m apart, +-1 m
    corridor = build_world((-10.0, -2.5, 260.0, 2.5))
    # 1.0 s: a tracker-gain demonstration (too fast for the rider's roll loop), also with a
    # rider-like 1 or 0.5 rad/s limit on the lean demand's rate; 1.25 s: near the stability edge
    res["slalom"] = [path_ride(corridor, 4.0, 40.0, slalom_y, lt, 2.0, False, rng, limit)
                     for lt, limit in progress(((1.0, None), (1.0, 1.0), (1.0, 0.5), (1.25, None), (1.5, None), (2.0, None)),
                                               "slaloms")]
    replay = load_replay("zara1", 0.0, 60.0, args.data_dir)
    peds = build_world((-1.0, 1.0, 16.5, 12.0), replay.n_slots)
    res["physics"] = physics_rounds(rev, args.physics_rounds, args.data_dir, seconds)
    res["render"] = render_speed(peds, replay, 30 if args.quick else 90)
    res["meta"] = {
        "date": subprocess.run(["date"], capture_output=True, text=True).stdout.strip(),
        "python": platform.python_version(), "mujoco": mujoco.__version__,
        "cpu": platform.processor() or platform.machine(), "load_avg": os.getloadavg(),
        "wall_s": time.perf_counter() - t_start, "command": "python benchmarks/vehicle_dynamics.py " + " ".join(argv or sys.argv[1:]),
    }

    a = res["accel"]
    print(f"Date: {res['meta']['date']}; mujoco {res['meta']['mujoco']}; load average {', '.join(f'{x:.1f}' for x in res['meta']['load_avg'])}\n")
    print("| acceleration (full throttle from rest, foot down) | value | requirement |\n| --- | --- | --- |")
    print(f"| 0-10 / 0-15 / 0-19 / 0-20 km/h [s] | {_fmt(a['t_0_10_kmh'])} / {_fmt(a['t_0_15_kmh'])} / {_fmt(a['t_0_19_kmh'])} / {_fmt(a['t_0_20_kmh'])} | |")
    print(f"| highest speed in 25 s [km/h] | {a['v_max_kmh']:.2f} | <= {a['cap_kmh']:.1f} (20 km/h + 5%) |")
    print(f"| mean speed, last 10 s [km/h] | {a['v_last10s_mean_kmh']:.2f} | |")
    print(f"| fallen | {_fmt(a['fallen'])} | no |\n")
    print("| braking from 20 km/h, demand [m/s^2] | mean decel [m/s^2] | peak (50 ms) | stop [s] | distance [m] | max roll [deg] | max pitch [deg] | rear wheel airborne [s] | fallen | foot down after |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for b in res["brake"]:
        print(f"| {b['demand']:.1f} | {_fmt(b['mean_decel'])} | {b['peak_decel_50ms']:.2f} | {_fmt(b['t_stop'])} | {_fmt(b['stopping_distance'])} | "
              f"{b['max_roll_deg']:.2f} | {b['max_pitch_deg']:.2f} | {b['rear_wheel_airborne_s']:.3f} | {_fmt(b['fallen'])} | {_fmt(b['foot_down_after'])} |")
    print("\n| steady turn: v [m/s] | R cmd [m] | R [m] | handlebar [deg] | yaw rate [rad/s] | kinematic v tan(d)/L | error [%] | roll [deg] | atan(v^2/gR) [deg] | roll error [deg] | fallen |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for t in res["turns"]:
        print(f"| {t['speed']:.2f} | {t['radius_cmd']:.0f} | {t['radius']:.2f} | {t['steer_deg']:.2f} | {t['yaw_rate']:.3f} | {t['yaw_rate_kinematic']:.3f} | "
              f"{t['yaw_rate_err_pct']:+.1f} | {t['roll_deg']:.2f} | {t['roll_ref_deg']:.2f} | {t['roll_err_deg']:+.2f} | {_fmt(t['fallen'])} |")
    print("\n| ride (pure pursuit, 4 m/s) | look-ahead [s] | duration [s] | distance [m] | max path error [m] | max abs y [m] | lane half-width [m] | left lane | max roll [deg] | pushes | fallen |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for name, rows in (("straight, 1.5 m lane", res["straight"]), ("slalom +-1 m, cones 10 m apart", res["slalom"])):
        for r in rows:
            note = " + random 40-80 N pushes" if r["pushes"] else ""
            if r["lean_rate_limit"] is not None:
                note += f", command rate-limited (lean demand <= {r['lean_rate_limit']:g} rad/s)"
            if name.startswith("slalom") and r["lookahead_s"] < 1.1:
                note += " (tracker-gain demonstration)"
            print(f"| {name}{note} | {r['lookahead_s']:g} | {r['seconds']:.0f} | {r['distance']:.1f} | {r['max_path_error']:.3f} | "
                  f"{r['max_abs_y']:.3f} | {r['half_width']:.2f} | {_fmt(r['left_lane'])} | {r['max_roll_deg']:.2f} | {r['pushes']} | {_fmt(r['fallen'])} |")
    c = res["coast"]
    pts = ", ".join(f"{f:.1f} N at {v:.2f} m/s" for v, f in c["points"])
    print(f"\nCoast-down (motor and brakes off): {pts}; fit F = {c['c0_N']:.1f} N + 0.5 rho CdA v^2 with CdA = {c['cda_m2']:.2f} m^2.")
    print("\n| baseline: handlebar held straight, no rider balance | time to fall [s] |\n| --- | --- |")
    for h in res["held"]:
        print(f"| {h['speed']:.1f} m/s | {_fmt(h['t_fall'])} |")
    print()
    print_physics(res["physics"])
    print("\n| rendering (EGL, llvmpipe, no shadows/reflections/multisampling) | frames/s |\n| --- | --- |")
    for r in res["render"]:
        print(f"| {r['case']} | {r['fps']:.1f} |")
    print(f"\n(benchmark wall time {res['meta']['wall_s']:.0f} s)")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(res, f, indent=2, default=float)
    return 0


if __name__ == "__main__":
    sys.exit(main())
