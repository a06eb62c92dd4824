"""System identification of the control model from the MuJoCo scooter, and its open-loop check.

Experiments run the real closed low-level loop (speed loop, balance) with the tracker's 20 Hz
zero-order hold; only the tracker is replaced by a prescribed demand sequence:

* steering: random steps of the steering demand (held 0.4-1.5 s) at a constant speed; the
  measured effective steering is delta = atan(L * yaw_rate / v). The second-order part of the
  response of ``vehicle_model`` is fitted by a grid over (wn, zeta) with linear least squares for
  (gain, gain*b1, gain*b2), then a finer grid around the best; from there CasADi/IPOPT fits all
  coefficients with the lead-lag stage on the model's own discrete dynamics;
* acceleration: steps of the acceleration demand; first-order lag (gain, tau) fitted likewise;
* wheelbase: the distance between the wheel centres of the compiled model.

``open_loop_check`` drives random 2 s demand sequences from settled states and compares the
model's predicted positions with MuJoCo's.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from ecas_mj.control.vehicle_model import (IDCMD, IX, IY, IYAW, NX, OperatingSchedule, VehicleParams, discrete_model,
                                           initial_state, settled_filters, simulate, steer_output)
from ecas_mj.sim import constants as C
from ecas_mj.sim.plant import ScooterPlant
from ecas_mj.types import Command

CONTROL_DT = 0.05  # s, the tracker's period: demands are held this long
IDENT_AREA = (-400.0, -400.0, 400.0, 400.0)  # m, an open floor for the experiments


def _plant():
    return ScooterPlant(IDENT_AREA)


def model_wheelbase() -> float:
    """Distance [m] between the rear and front wheel centres of the compiled scooter, upright and straight."""
    plant = _plant()
    plant.reset(0.0, 0.0, 0.0, 0.0)
    d, m = plant.world.data, plant.world.model
    rear = d.xpos[m.body(C.SCOOTER_PREFIX + C.REAR_WHEEL).id]
    front = d.xpos[m.body(C.SCOOTER_PREFIX + C.FRONT_WHEEL).id]
    return float(np.hypot(*(front - rear)[:2]))


def random_steps(rng: np.random.Generator, n: int, amplitude: float, hold: tuple[float, float], start: int = 0) -> np.ndarray:
    """A (n,) sequence of steps uniform in [-amplitude, amplitude], each held hold[0]..hold[1] s (at CONTROL_DT)."""
    out = np.zeros(n)
    k = start
    while k < n:
        h = int(rng.uniform(*hold) / CONTROL_DT)
        out[k:k + max(h, 1)] = rng.uniform(-amplitude, amplitude)
        k += max(h, 1)
    return out


def drive(plant, speed: float, steer: np.ndarray, accel: np.ndarray, settle: float = 0.0,
          settle_steer: float = 0.0) -> dict:
    """Reset at ``speed`` [m/s], hold (settle_steer, 0) for ``settle`` s, then apply the demands (each CONTROL_DT).

    Returns t, x, y, yaw, speed, yaw_rate, roll (n+1,) sampled at each demand's start and after the
    last one, and the demands steer_cmd, accel_cmd (n,).
    """
    per = int(round(CONTROL_DT / plant.physics_dt))
    plant.reset(0.0, 0.0, 0.0, speed)
    for _ in range(int(round(settle / CONTROL_DT))):
        plant.apply(Command(accel=0.0, steer=settle_steer))
        for _ in range(per):
            plant.step()
    rows = []
    for s, a in zip(steer, accel):
        e = plant.ego_state()
        rows.append((e.t, e.x, e.y, e.yaw, e.speed, e.yaw_rate, e.roll))
        plant.apply(Command(accel=float(a), steer=float(s)))
        for _ in range(per):
            plant.step()
    e = plant.ego_state()
    rows.append((e.t, e.x, e.y, e.yaw, e.speed, e.yaw_rate, e.roll))
    rows = np.array(rows)
    names = ("t", "x", "y", "yaw", "speed", "yaw_rate", "roll")
    out = {n: rows[:, i] for i, n in enumerate(names)}
    out["steer_cmd"], out["accel_cmd"] = np.asarray(steer, float), np.asarray(accel, float)
    return out


def _second_order_batch(u: np.ndarray, wn: np.ndarray, zeta: np.ndarray, dt: float = CONTROL_DT, sub: int = 10):
    """Filter states of xi'' + 2 zeta wn xi' + wn^2 xi = wn^2 u for many (wn, zeta) at once.

    u (T,) held over each dt; returns xi, xid, xidd (C, T) at the start of each interval, the
    acceleration taken with the previous interval's input (the left limit the measurement sees).
    """
    wn, zeta = np.asarray(wn, float), np.asarray(zeta, float)
    xi = np.zeros_like(wn)
    xid = np.zeros_like(wn)
    h = dt / sub
    T = len(u)
    out = np.zeros((3, wn.size, T))
    u_prev = 0.0
    for k in range(T):
        out[0, :, k], out[1, :, k] = xi, xid
        out[2, :, k] = wn * wn * (u_prev - xi) - 2 * zeta * wn * xid
        for _ in range(sub):  # RK2 (midpoint) on a 5 ms step: exact enough for wn < 15 rad/s
            a1 = wn * wn * (u[k] - xi) - 2 * zeta * wn * xid
            xim, xidm = xi + 0.5 * h * xid, xid + 0.5 * h * a1
            a2 = wn * wn * (u[k] - xim) - 2 * zeta * wn * xidm
            xi, xid = xi + h * xidm, xid + h * a2
        u_prev = u[k]
    return out


@dataclass(frozen=True)
class SteerFit:
    gain: float  # -
    wn: float  # rad/s
    zeta: float  # -
    b1: float  # s
    b2: float  # s^2
    T: float  # s, lead-lag time constant (0: none)
    c: float  # s, lead-lag numerator time constant
    rms_rad: float  # rad, residual of the fitted effective steering
    signal_rms_rad: float  # rad, RMS of the measured effective steering


def fit_steering(runs: list[dict], wheelbase: float, skip: float = 1.0) -> SteerFit:
    """Fit the steering response to the measured effective steering of ``runs`` (ignoring the first ``skip`` s)."""
    ys, us = [], []
    for r in runs:
        n = len(r["steer_cmd"])
        ys.append(np.arctan(wheelbase * r["yaw_rate"][:n] / np.maximum(r["speed"][:n], 0.5)))
        us.append(r["steer_cmd"])
    k0 = int(round(skip / CONTROL_DT))

    def solve(wn_grid, zeta_grid):
        W, Z = np.meshgrid(wn_grid, zeta_grid, indexing="ij")
        W, Z = W.ravel(), Z.ravel()
        blocks = [_second_order_batch(u, W, Z) for u in us]  # each (3, C, T)
        A = np.concatenate([b[:, :, k0:] for b in blocks], axis=2)  # (3, C, sumT)
        y = np.concatenate([y[k0:] for y in ys])
        best = None
        for c in range(W.size):
            M = A[:, c, :].T
            coef, *_ = np.linalg.lstsq(M, y, rcond=None)
            rms = float(np.sqrt(np.mean((M @ coef - y) ** 2)))
            if best is None or rms < best[0]:
                best = (rms, W[c], Z[c], coef)
        return best, float(np.sqrt(np.mean(y**2)))

    (rms, wn, zeta, coef), sig = solve(np.arange(1.0, 12.01, 0.5), np.arange(0.3, 3.01, 0.1))
    (rms, wn, zeta, coef), sig = solve(np.arange(max(wn - 0.5, 0.5), wn + 0.51, 0.05), np.arange(max(zeta - 0.1, 0.1), zeta + 0.101, 0.01))
    gain = float(coef[0])
    return SteerFit(gain, float(wn), float(zeta), float(coef[1] / gain), float(coef[2] / gain), 0.0, 0.0, rms, sig)


def fit_steering_full(runs: list[dict], wheelbase: float) -> SteerFit:
    """The grid fit of the second-order response, refined with the lead-lag by least squares."""
    grid = fit_steering(runs, wheelbase)
    coef, rms = fit_steering_nls(runs, wheelbase, grid)
    if rms >= grid.rms_rad:
        # the least squares found nothing better: the grid fit with a neutral lead-lag (c = T), so
        # that every operating point has the same model structure
        return SteerFit(grid.gain, grid.wn, grid.zeta, grid.b1, grid.b2, 0.1, 0.1, grid.rms_rad, grid.signal_rms_rad)
    return SteerFit(coef["gain"], coef["wn"], coef["zeta"], coef["b1"], coef["b2"], coef["T"], coef["c"], rms, grid.signal_rms_rad)


def fit_steering_nls(runs: list[dict], wheelbase: float, start: SteerFit, skip: float = 1.0,
                     starts_T: tuple[float, ...] = (0.1, 0.3, 1.0)) -> tuple[dict, float]:
    """Least-squares fit of the full steering response (second order and lead-lag) with CasADi/IPOPT.

    Simulates the model's own discrete dynamics (``vehicle_model.discrete_model``) over each run's
    demand sequence, from the second-order grid fit ``start`` and lead-lag time constants
    ``starts_T``; returns the best coefficients {gain, wn, zeta, b1, b2, T, c} and the residual RMS [rad].
    """
    import casadi as ca

    tmpl = VehicleParams(wheelbase=wheelbase, steer_wn=1.0, steer_T=1.0, steer_c=1.0)
    F = discrete_model(tmpl, CONTROL_DT, substeps=2)
    th = ca.MX.sym("theta", 7)
    theta = ca.vertcat(th, 0.0)  # no bias in the fit
    k0 = int(round(skip / CONTROL_DT))
    residuals, n_total = [], 0
    for r in runs:
        u = r["steer_cmd"]
        n = len(u)
        y = np.arctan(wheelbase * r["yaw_rate"][:n] / np.maximum(r["speed"][:n], 0.5))
        z = ca.MX(np.r_[0.0, 0.0, 0.0, float(r["speed"][0]), np.zeros(NX - 4)])
        prev = 0.0
        for k in range(n):
            if k >= k0:
                residuals.append(steer_output(z, z[IDCMD], tmpl, theta) - float(y[k]))
            z = F(z, ca.DM([(float(u[k]) - prev) / CONTROL_DT, 0.0]), theta)
            prev = float(u[k])
        n_total += n - k0
    e = ca.vertcat(*residuals)
    nlp = {"x": th, "f": ca.sumsqr(e) / n_total}
    solver = ca.nlpsol("steer_fit", "ipopt", nlp, {"print_time": False, "ipopt": {
        "print_level": 0, "sb": "yes", "max_iter": 300, "hessian_approximation": "limited-memory", "tol": 1e-10}})
    lo = [0.5, 1.0, 0.2, -1.0, -0.1, 0.05, 0.0]
    hi = [2.0, 20.0, 3.0, 1.0, 0.1, 5.0, 10.0]
    best = None
    for T0 in starts_T:
        x0 = [start.gain, start.wn, start.zeta, start.b1, start.b2, T0, T0]
        sol = solver(x0=x0, lbx=lo, ubx=hi)
        rms = float(np.sqrt(float(sol["f"])))
        if best is None or rms < best[1]:
            best = (np.asarray(sol["x"]).ravel(), rms)
    x, rms = best
    names = ("gain", "wn", "zeta", "b1", "b2", "T", "c")
    return {n: float(v) for n, v in zip(names, x)}, rms


@dataclass(frozen=True)
class AccelFit:
    gain: float  # -
    tau: float  # s
    rms_mps: float  # m/s, residual of the fitted speed


def fit_acceleration(runs: list[dict]) -> AccelFit:
    """Fit v' = a, a' = (gain u - a) / tau to the measured speed of ``runs`` (tau on a grid, gain by least squares)."""
    best = None
    for tau in np.arange(0.0, 0.501, 0.005):
        xs, ys = [], []
        for r in runs:
            u = r["accel_cmd"]
            # integral of the lagged input, at the sample times (exact for a first-order lag with ZOH)
            a, dv, feat = 0.0, 0.0, [0.0]
            for uk in u:
                if tau > 0:
                    e = math.exp(-CONTROL_DT / tau)
                    dv += uk * CONTROL_DT + (a - uk) * tau * (1 - e)
                    a = uk + (a - uk) * e
                else:
                    dv += uk * CONTROL_DT
                feat.append(dv)
            n = min(len(feat), len(r["speed"]))
            xs.append(np.array(feat[:n]))
            ys.append(r["speed"][:n] - r["speed"][0])
        x, y = np.concatenate(xs), np.concatenate(ys)
        gain = float(x @ y / (x @ x))
        rms = float(np.sqrt(np.mean((gain * x - y) ** 2)))
        if best is None or rms < best[2]:
            best = (gain, float(tau), rms)
    return AccelFit(*best)


def identify(rng: np.random.Generator, speeds=(2.0, 3.0, 4.0, 5.0), lateral_accels=(0.0,),
             duration: float = 24.0, steer_amplitude: float = 0.08, turn_amplitude: float = 0.03,
             max_turn_steer: float = 0.25, log=print) -> tuple[VehicleParams, OperatingSchedule, dict]:
    """Run the experiments and fit; returns the all-point parameters, the operating-point schedule
    and a JSON-ready record of the fits (the acceleration response and wheelbase are shared).

    At lateral acceleration 0 the steering demand steps by +-``steer_amplitude`` around straight
    ahead; at a > 0 by +-``turn_amplitude`` around the steady turn of that lateral acceleration
    (demand atan(a L / v^2)), a left turn (the scooter is symmetric). A point whose turn would
    need more than ``max_turn_steer`` takes the parameters of the last feasible one at that speed.
    """
    L = model_wheelbase()
    log(f"wheelbase (wheel centres of the compiled model): {L:.4f} m")
    plant = _plant()
    n = int(round(duration / CONTROL_DT))
    straight_runs = []
    per_point = {}
    grid: list[list[SteerFit]] = []
    for v in speeds:
        row: list[SteerFit] = []
        for a in lateral_accels:
            d0 = math.atan(a * L / v**2)
            if d0 > max_turn_steer:
                row.append(row[-1])
                log(f"steering at {v:g} m/s, {a:g} m/s^2: needs {d0:.2f} rad > {max_turn_steer}; using {lateral_accels[len(row) - 2]:g} m/s^2")
                continue
            amp = steer_amplitude if a == 0 else turn_amplitude
            steer = d0 + random_steps(rng, n, amp, (0.4, 1.5), start=int(1.0 / CONTROL_DT))
            run = drive(plant, v, steer, np.zeros(n), settle=3.0 if a > 0 else 0.0, settle_steer=d0)
            if a == 0:
                straight_runs.append(run)
            fit = fit_steering_full([_around(run, d0)], L) if a > 0 else fit_steering_full([run], L)
            row.append(fit)
            per_point[f"{v:g} m/s, {a:g} m/s^2"] = asdict(fit)
            log(f"steering at {v:g} m/s, {a:g} m/s^2: gain {fit.gain:.3f}, wn {fit.wn:.2f} rad/s, zeta {fit.zeta:.2f}, "
                f"b1 {fit.b1:.3f} s, b2 {fit.b2:.4f} s^2, T {fit.T:.3f} s, c {fit.c:.3f} s, "
                f"residual {fit.rms_rad:.4f} of {fit.signal_rms_rad:.4f} rad (roll {np.mean(run['roll']):.2f} rad)", flush=True)
        grid.append(row)
    steer_fit = fit_steering_full(straight_runs, L)
    log(f"steering, all speeds, straight: gain {steer_fit.gain:.3f}, wn {steer_fit.wn:.2f}, zeta {steer_fit.zeta:.2f}, "
        f"b1 {steer_fit.b1:.3f}, b2 {steer_fit.b2:.4f}, T {steer_fit.T:.3f}, c {steer_fit.c:.3f}, residual {steer_fit.rms_rad:.4f} of {steer_fit.signal_rms_rad:.4f} rad")
    accel_runs = []
    pattern = np.repeat([0.0, 1.0, 0.0, -1.5, 0.0, 0.5, -0.5, -1.0, 1.0, 0.0], int(1.0 / CONTROL_DT))
    for v in (2.5, 3.5):
        accel_runs.append(drive(plant, v, np.zeros(len(pattern)), pattern))
    accel_fit = fit_acceleration(accel_runs)
    log(f"acceleration: gain {accel_fit.gain:.3f}, tau {accel_fit.tau:.3f} s, residual {accel_fit.rms_mps:.4f} m/s")

    def params_of(f: SteerFit) -> VehicleParams:
        return VehicleParams(wheelbase=L, steer_gain=f.gain, steer_wn=f.wn, steer_zeta=f.zeta, steer_b1=f.b1,
                             steer_b2=f.b2, steer_T=f.T, steer_c=f.c, accel_gain=accel_fit.gain, accel_tau=accel_fit.tau)

    params = params_of(steer_fit)
    schedule = OperatingSchedule(tuple(float(v) for v in speeds), tuple(float(a) for a in lateral_accels),
                                 tuple(tuple(params_of(f) for f in row) for row in grid))
    record = {"fit": {"steering_all_speeds_straight": asdict(steer_fit), "steering_per_operating_point": per_point,
                      "acceleration": asdict(accel_fit), "speeds_mps": list(speeds), "lateral_accels_mps2": list(lateral_accels),
                      "duration_s": duration, "steer_amplitude_rad": steer_amplitude, "turn_amplitude_rad": turn_amplitude}}
    return params, schedule, record


def _around(run: dict, d0: float) -> dict:
    """A run about its operating point: demand and measured effective steering relative to the steady turn.

    The measured steering becomes atan(L r / v) - d_ss with d_ss the steady effective steering of
    the first second (the settled turn), so the fit sees the small-signal response.
    """
    out = dict(run)
    n = len(run["steer_cmd"])
    k = int(round(1.0 / CONTROL_DT))
    v = np.maximum(run["speed"], 0.5)
    r_ss = float(np.mean(run["yaw_rate"][:k]))
    v_ss = float(np.mean(v[:k]))
    out["steer_cmd"] = run["steer_cmd"] - d0
    # yaw rate of the steady turn at the current speed, removed: the small-signal part remains
    out["yaw_rate"] = run["yaw_rate"] - r_ss * v / v_ss
    out["steer_cmd"] = out["steer_cmd"][:n]
    return out


def open_loop_check(params_list: dict[str, VehicleParams | OperatingSchedule], rng: np.random.Generator, segments: int = 30,
                    horizon: float = 2.0) -> dict:
    """Position error [m] after ``horizon`` s of open-loop prediction, per model, over random segments.

    An OperatingSchedule model predicts with its parameters at the segment's starting speed and
    lateral acceleration.
    Each segment: a random speed in [2, 5] m/s and steering demand in [-0.06, 0.06] rad held 3 s (so
    the scooter and the model's filters are settled), then random steering steps (+-0.1 rad, held
    0.25-1 s) and acceleration steps ([-1.5, 1] m/s^2, held 0.5-1 s) for ``horizon`` s.
    """
    plant = _plant()
    n = int(round(horizon / CONTROL_DT))
    errors = {name: [] for name in params_list}
    max_errors = {name: [] for name in params_list}
    heading = {name: [] for name in params_list}
    for _ in range(segments):
        v = float(rng.uniform(2.0, 5.0))
        d0 = float(rng.uniform(-0.06, 0.06))
        steer = random_steps(rng, n, 0.1, (0.25, 1.0))
        accel = np.clip(random_steps(rng, n, 1.25, (0.5, 1.0)) - 0.25, -1.5, 1.0)
        if v + accel.sum() * CONTROL_DT < 1.8:  # stay above walking pace (no foot down)
            accel = np.abs(accel)
        r = drive(plant, v, steer, accel, settle=3.0, settle_steer=d0)
        for name, model in params_list.items():
            v0 = float(r["speed"][0])
            p = model.at(v0, v0**2 * math.tan(abs(d0)) / 0.87) if isinstance(model, OperatingSchedule) else model
            z0 = settled_filters(initial_state(r["x"][0], r["y"][0], r["yaw"][0], r["speed"][0]), d0, p)
            traj = simulate(p, z0, np.c_[steer, accel], CONTROL_DT)
            err = np.hypot(traj[:, IX] - r["x"], traj[:, IY] - r["y"])
            errors[name].append(float(err[-1]))
            max_errors[name].append(float(err.max()))
            heading[name].append(abs(math.remainder(float(traj[-1, IYAW] - r["yaw"][-1]), 2 * math.pi)))
    out = {}
    for name in params_list:
        e = np.array(errors[name])
        out[name] = {"final_mean_m": float(e.mean()), "final_median_m": float(np.median(e)), "final_p95_m": float(np.percentile(e, 95)),
                     "final_max_m": float(e.max()), "window_max_m": float(np.max(max_errors[name])),
                     "heading_final_mean_rad": float(np.mean(heading[name])), "segments": segments, "horizon_s": horizon}
    return out
