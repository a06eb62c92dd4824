"""The MPC tracking controller: a CasADi NLP built once, re-solved warm every control step, with fallback.

The optimal control problem (states and inputs as in ``vehicle_model``), over stages k = 0..N:

    min   sum_k  c_k [ w_lat e_lat,k^2 + w_lon e_lon,k^2 + w_head 2 (1 - cos(yaw_k - yaw_ref,k))
                       + w_speed (v_k - v_ref,k)^2 + w_steer dcmd_k^2 + w_accel acmd_k^2 ]
        + sum_k  c_k [ w_steer_rate u_k,0^2 + w_jerk u_k,1^2 ]          (input smoothness)
    s.t.  z_0 = z_measured,   z_{k+1} = F_k(z_k, u_k)                 (RK4 of the identified model)
          |dcmd_k| <= max_steer, |u_k,0| <= max_steer_rate,  -max_decel <= acmd_k <= max_accel,
          0 <= v_k <= max_speed                                          (k >= 1, hard)

e_lat / e_lon are the lateral / longitudinal offsets of the stage's position from the reference
point the vehicle should have reached at that stage riding the reference speed profile from where
it is now (a contouring-style error: e_lat is the cross-track error, e_lon a weak pull along the
path). c_k = (length of stage k) / dt, the terminal stage weighted by ``terminal_factor``. The first
stage lasts one control period (the command is re-planned then), the others ``dt``.

The problem is written the way fatrop needs it (variables stage by stage, ``X[k+1] == F(X[k],
U[k])``, no cost coupling two stages: the previous demand lives in the state, constant bounds),
so one formulation serves fatrop, IPOPT and the SQP methods alike.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ecas_mj.control.base import ActuationLimits, ControlStatus, checked_command
from ecas_mj.control.progress import horizon_arc_lengths, project, sample
from ecas_mj.control.vehicle_model import (IA, IACMD, IDCMD, IDELTA, IV, IX, IY, IYAW, NU, NX, VehicleParams,
                                           discrete_model)
from ecas_mj.types import Command, EgoState

SOLVERS = ("fatrop", "ipopt", "sqp-qrqp", "sqp-osqp", "sqp-hpipm")
_NREF = 4  # reference values per stage: x, y, yaw, v
_WEIGHTS = ("w_lateral", "w_longitudinal", "w_heading", "w_speed", "w_steer", "w_accel", "w_steer_rate", "w_jerk")


@dataclass(frozen=True)
class MPCConfig:
    """Settings of the MPC tracker (weights are in cost units per squared SI unit of their term)."""

    horizon: int = 20  # stages N
    dt: float = 0.1  # s, length of every stage after the first (the first lasts one control period)
    solver: str = "fatrop"  # one of SOLVERS
    substeps: int = 2  # RK4 sub-steps per stage
    max_iter: int = 50  # optimiser iterations per solve
    tol: float = 1e-6  # optimiser tolerance
    timeout: float = 0.04  # s, a solve longer than this counts as failed (a 20 Hz loop has 0.05 s)
    limits: ActuationLimits = field(default_factory=ActuationLimits)  # hard limits on the demands
    max_jerk: float = 20.0  # m/s^3, |rate of change of the acceleration demand|
    w_lateral: float = 40.0  # 1/m^2, cross-track error
    w_longitudinal: float = 1.0  # 1/m^2, along-track lag behind the reference point
    w_heading: float = 4.0  # 1/rad^2 (of 2(1-cos), ~ heading error^2 for small errors)
    w_speed: float = 1.0  # s^2/m^2, speed error
    w_steer: float = 0.2  # 1/rad^2, steering demand (keeps the plan from needless lean)
    w_accel: float = 0.05  # s^4/m^2, acceleration demand
    w_steer_rate: float = 2.0  # s^2/rad^2, steering-demand rate
    w_jerk: float = 0.05  # s^6/m^2, acceleration-demand rate
    terminal_factor: float = 5.0  # -, extra weight of the last stage's tracking terms
    steer_from_yaw_rate: bool = True  # estimate the effective steering from the measured yaw rate
    max_shift_time: float = 1.0  # s, how long the previous plan may be replayed before a controlled stop
    stop_decel: float = 2.0  # m/s^2, deceleration of the controlled stop (<= limits.max_decel)

    def __post_init__(self) -> None:
        if self.solver not in SOLVERS:
            raise ValueError(f"MPCConfig.solver must be one of {SOLVERS}, got {self.solver!r}")
        if self.horizon < 2:
            raise ValueError(f"MPCConfig.horizon must be >= 2 stages, got {self.horizon}")
        if not self.dt > 0:
            raise ValueError(f"MPCConfig.dt must be > 0 s, got {self.dt}")
        if not 0 < self.stop_decel <= self.limits.max_decel:
            raise ValueError(f"MPCConfig.stop_decel must be in (0, {self.limits.max_decel}] m/s^2, got {self.stop_decel}")
        for name in _WEIGHTS + ("terminal_factor",):
            if not getattr(self, name) >= 0:
                raise ValueError(f"MPCConfig.{name} must be >= 0, got {getattr(self, name)}")

    def weights(self) -> np.ndarray:
        return np.array([getattr(self, n) for n in _WEIGHTS] + [self.terminal_factor], dtype=float)


@dataclass(frozen=True)
class Plan:
    """One solved horizon."""

    t0: float  # s, time of the state it started from
    times: np.ndarray  # (N+1,) s after t0 of the stage boundaries
    z: np.ndarray  # (N+1, NX) predicted states
    u: np.ndarray  # (N, NU) input rates

    def demand_at(self, t: float) -> tuple[float, float]:
        """The (steer rad, accel m/s^2) demand the plan holds at time t [s] (held past its end)."""
        k = int(np.searchsorted(self.times, t - self.t0, side="right")) - 1
        k = min(max(k, 0), len(self.u) - 1)
        return float(self.z[k + 1, IDCMD]), float(self.z[k + 1, IACMD])

    def state_at(self, t: float) -> np.ndarray:
        tau = t - self.t0
        return np.array([np.interp(tau, self.times, self.z[:, i]) for i in range(NX)])


def _ocp_layout(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Indices of X_k (N+1, NX) and U_k (N, NU) in the stage-by-stage decision vector."""
    stride = NX + NU
    xi = np.array([[k * stride + i for i in range(NX)] for k in range(n + 1)])
    ui = np.array([[k * stride + NX + i for i in range(NU)] for k in range(n)])
    return xi, ui


class MPCController:
    """Nonlinear MPC path tracker (see the module docstring for the problem).

    ``step(ego, reference) -> Command``; ``status`` says whether it solved, replayed the previous
    plan or is stopping; ``plan`` is the last successful horizon (for plotting and warm starts).
    """

    name = "mpc"

    def __init__(self, params: VehicleParams, config: MPCConfig = MPCConfig(), control_dt: float = 0.05):
        if not 0 < control_dt <= config.dt:
            raise ValueError(f"MPCController: control_dt must be in (0, dt={config.dt}] s, got {control_dt}")
        self.params = params
        self.config = config
        self.control_dt = control_dt  # s
        n = config.horizon
        self.stage_dt = np.array([control_dt] + [config.dt] * (n - 1))  # s, (N,)
        self.stage_times = np.concatenate([[0.0], np.cumsum(self.stage_dt)])  # s, (N+1,)
        self._xi, self._ui = _ocp_layout(n)
        self._build()
        self.reset()

    # ------------------------------------------------------------------ build once
    def _build(self) -> None:
        cfg, n, p = self.config, self.config.horizon, self.params
        F_first = discrete_model(p, self.control_dt, cfg.substeps)
        F_rest = discrete_model(p, cfg.dt, cfg.substeps)
        w = ca.SX.sym("w", (n + 1) * NX + n * NU)
        z0 = ca.SX.sym("z0", NX)
        ref = ca.SX.sym("ref", _NREF, n + 1)
        wts = ca.SX.sym("weights", len(_WEIGHTS) + 1)
        w_lat, w_lon, w_head, w_speed, w_steer, w_accel, w_rate, w_jerk, w_term = ca.vertsplit(wts)
        X = [w[self._xi[k]] for k in range(n + 1)]
        U = [w[self._ui[k]] for k in range(n)]

        cost = 0
        g = []
        for k in range(n + 1):
            xr, yr, th, vr = ref[0, k], ref[1, k], ref[2, k], ref[3, k]
            c = self.stage_dt[min(k, n - 1)] / cfg.dt
            dx, dy = X[k][IX] - xr, X[k][IY] - yr
            e_lat = -ca.sin(th) * dx + ca.cos(th) * dy
            e_lon = ca.cos(th) * dx + ca.sin(th) * dy
            track = (w_lat * e_lat**2 + w_lon * e_lon**2 + w_head * 2 * (1 - ca.cos(X[k][IYAW] - th))
                     + w_speed * (X[k][IV] - vr) ** 2)
            if k > 0:
                cost += c * (1 + (w_term if k == n else 0)) * track
                cost += c * (w_steer * X[k][IDCMD] ** 2 + w_accel * X[k][IACMD] ** 2)
            if k < n:
                cost += c * (w_rate * U[k][0] ** 2 + w_jerk * U[k][1] ** 2)
                F = F_first if k == 0 else F_rest
                g.append(X[k + 1] - F(X[k], U[k]))
                if k == 0:  # the initial-state constraint after the first gap: the order hpipm needs
                    g.append(X[0] - z0)
        params = ca.vertcat(z0, ca.vec(ref), wts)
        nlp = {"x": w, "p": params, "f": cost, "g": ca.vertcat(*g)}
        self._nlp = nlp  # kept to build other solvers of the same problem (benchmarks)
        self._nw, self._ng = w.shape[0], nlp["g"].shape[0]

        lim = cfg.limits
        lbw = -np.inf * np.ones(self._nw)
        ubw = np.inf * np.ones(self._nw)
        for k in range(1, n + 1):  # X_0 is fixed by the measurement, never bounded
            xi = self._xi[k]
            lbw[xi[IV]], ubw[xi[IV]] = 0.0, lim.max_speed
            lbw[xi[IDCMD]], ubw[xi[IDCMD]] = -lim.max_steer, lim.max_steer
            lbw[xi[IACMD]], ubw[xi[IACMD]] = -lim.max_decel, lim.max_accel
        for k in range(n):
            ui = self._ui[k]
            lbw[ui[0]], ubw[ui[0]] = -lim.max_steer_rate, lim.max_steer_rate
            lbw[ui[1]], ubw[ui[1]] = -cfg.max_jerk, cfg.max_jerk
        self._lbw, self._ubw = lbw, ubw
        self._solver = self._make_solver(nlp)
        self._residual = ca.Function("residual", [w, params], [nlp["g"]])

    def _make_solver(self, nlp: dict) -> ca.Function:
        cfg = self.config
        common = {"expand": True, "print_time": False, "error_on_fail": False}
        if cfg.solver == "fatrop":
            opts = {**common, "structure_detection": "auto", "debug": False, "equality": [True] * self._ng,
                    "fatrop": {"print_level": 0, "max_iter": cfg.max_iter, "tol": cfg.tol}}
            return ca.nlpsol("mpc", "fatrop", nlp, opts)
        if cfg.solver == "ipopt":
            opts = {**common, "ipopt": {"print_level": 0, "max_iter": cfg.max_iter, "tol": cfg.tol,
                                        "max_wall_time": cfg.timeout, "sb": "yes"}}
            return ca.nlpsol("mpc", "ipopt", nlp, opts)
        qp = cfg.solver.split("-", 1)[1]
        qp_opts = {"error_on_fail": False}
        if qp == "qrqp":
            qp_opts["print_iter"] = False
            qp_opts["print_header"] = False
        elif qp == "osqp":
            qp_opts["osqp"] = {"verbose": False, "eps_abs": 1e-6, "eps_rel": 1e-6, "max_iter": 4000}
        elif qp == "hpipm":
            n = cfg.horizon
            qp_opts.update({"N": n, "nx": [NX] * (n + 1), "nu": [NU] * n + [0], "ng": [NX] + [0] * n,
                            "hpipm": {"iter_max": 100}})
        opts = {**common, "qpsol": qp, "qpsol_options": qp_opts, "max_iter": cfg.max_iter,
                "print_header": False, "print_iteration": False, "print_status": False,
                "tol_pr": cfg.tol, "tol_du": cfg.tol, "convexify_strategy": "eigen-clip"}
        return ca.nlpsol("mpc", "sqpmethod", nlp, opts)

    # ------------------------------------------------------------------ step many
    def reset(self) -> None:
        self.plan: Plan | None = None  # last successful horizon
        self._guess: np.ndarray | None = None  # last solver output, successful or not (warm start)
        self._guess_t0 = 0.0
        self._lam_x: np.ndarray | None = None
        self._lam_g: np.ndarray | None = None
        self._ref_id: int | None = None
        self._s = 0.0  # m, progress along the current reference
        self._last = Command(accel=0.0, steer=0.0)
        self._failures = 0
        self._failed_since: float | None = None
        self.status = ControlStatus(mode="ok")
        self.last_window: np.ndarray | None = None  # (4, N+1) reference used by the last solve

    def _measured_state(self, ego: EgoState) -> np.ndarray:
        """The model state from the measurement, the last command and (for the lags) the last plan."""
        p = self.params
        z = np.zeros(NX)
        z[IX], z[IY], z[IV] = ego.x, ego.y, max(ego.speed, 0.0)
        yaw = ego.yaw
        pred = self.plan.state_at(ego.t) if self.plan is not None else None
        if pred is not None:  # keep yaw continuous with the plan (the measurement wraps at +-pi)
            yaw = pred[IYAW] + math.remainder(yaw - pred[IYAW], 2 * math.pi)
        z[IYAW] = yaw
        z[IDCMD], z[IACMD] = self._last.steer, self._last.accel
        if self.config.steer_from_yaw_rate and ego.speed > 1.0:
            z[IDELTA] = math.atan(ego.yaw_rate * p.wheelbase / ego.speed)
        elif pred is not None:
            z[IDELTA] = pred[IDELTA]
        else:
            z[IDELTA] = p.steer_gain * self._last.steer
        z[IA] = pred[IA] if pred is not None else p.accel_gain * self._last.accel
        return z

    def _reference_window(self, ego: EgoState, reference, yaw0: float) -> np.ndarray:
        if self._ref_id != id(reference):
            self._ref_id = id(reference)
            proj = project(reference, ego.position())
        else:
            proj = project(reference, ego.position(), s_hint=self._s)
        self._s = proj.s
        s_k = horizon_arc_lengths(reference, proj.s, self.stage_dt)
        x, y, th, v = sample(reference, s_k)
        th = th + 2 * math.pi * round((yaw0 - th[0]) / (2 * math.pi))
        return np.vstack([x, y, th, v])

    def _initial_guess(self, z0: np.ndarray, window: np.ndarray, t: float) -> np.ndarray:
        n = self.config.horizon
        guess = np.zeros(self._nw)
        if self._guess is not None:
            tau = self.stage_times + (t - self._guess_t0)
            zp = self._guess[self._xi]
            up = self._guess[self._ui]
            for i in range(NX):
                guess[self._xi[:, i]] = np.interp(tau, self.stage_times, zp[:, i])
            k = np.clip(np.searchsorted(self.stage_times, tau[:-1], side="right") - 1, 0, n - 1)
            guess[self._ui] = up[k]
            # keep the guessed yaw on the same branch as the measured one
            guess[self._xi[:, IYAW]] += 2 * math.pi * round((z0[IYAW] - guess[self._xi[0, IYAW]]) / (2 * math.pi))
        else:
            zs = np.tile(z0, (n + 1, 1))
            zs[:, IX], zs[:, IY], zs[:, IYAW], zs[:, IV] = window
            guess[self._xi] = zs
        guess[self._xi[0]] = z0
        return np.clip(guess, self._lbw, self._ubw)

    def step(self, ego: EgoState, reference) -> Command:
        cfg = self.config
        z0 = self._measured_state(ego)
        if not np.isfinite(z0).all():
            return self._fallback(ego, "non-finite measured state", "", 0, float("nan"))
        window = self._reference_window(ego, reference, z0[IYAW])
        self.last_window = window
        p = np.concatenate([z0, window.T.ravel(), cfg.weights()])
        x0 = self._initial_guess(z0, window, ego.t)
        args = {"x0": x0, "p": p, "lbx": self._lbw, "ubx": self._ubw, "lbg": 0.0, "ubg": 0.0}
        if cfg.solver == "ipopt" and self._lam_g is not None:
            args["lam_x0"], args["lam_g0"] = self._lam_x, self._lam_g
        start = time.perf_counter()
        try:
            sol = self._solver(**args)
            error = ""
        except RuntimeError as err:  # a solver that throws (evaluation error, bad QP) is a failed solve
            sol, error = None, f"solver raised: {err}"
        solve_ms = (time.perf_counter() - start) * 1e3
        stats = self._solver.stats()
        solver_status = str(stats.get("return_status", ""))
        iters = int(stats.get("iter_count", 0) or 0)
        if sol is None:
            return self._fallback(ego, error, solver_status, iters, solve_ms)
        w = np.asarray(sol["x"]).ravel()
        self._guess, self._guess_t0 = w, ego.t
        reason = self._check_solution(w, p, bool(stats.get("success", False)), solver_status, solve_ms)
        if reason:
            return self._fallback(ego, reason, solver_status, iters, solve_ms)
        self._lam_x = np.asarray(sol["lam_x"]).ravel()
        self._lam_g = np.asarray(sol["lam_g"]).ravel()
        self.plan = Plan(t0=ego.t, times=self.stage_times, z=w[self._xi].copy(), u=w[self._ui].copy())
        z1 = self.plan.z[1]
        cmd = Command(accel=float(z1[IACMD]), steer=float(z1[IDCMD]), speed=float(z1[IV]))
        self._failures, self._failed_since = 0, None
        self.status = ControlStatus("ok", solve_ms, solver_status, iters, 0, "")
        return self._emit(cmd)

    def _check_solution(self, w: np.ndarray, p: np.ndarray, success: bool, solver_status: str, solve_ms: float) -> str:
        """Empty when the solution may be used; otherwise why not."""
        if not success:
            return f"solver failed ({solver_status or 'no status'})"
        if solve_ms > self.config.timeout * 1e3:
            return f"solve took {solve_ms:.1f} ms > timeout {self.config.timeout * 1e3:.0f} ms"
        if not np.isfinite(w).all():
            return "solution holds a non-finite value"
        residual = float(np.max(np.abs(np.asarray(self._residual(w, p)))))
        if residual > 1e-4:
            return f"dynamics residual {residual:.2e} > 1e-4"
        tol = 1e-6
        if np.any(w < self._lbw - tol) or np.any(w > self._ubw + tol):
            return "solution violates a bound"
        return ""

    def _fallback(self, ego: EgoState, reason: str, solver_status: str, iters: int, solve_ms: float) -> Command:
        cfg = self.config
        self._failures += 1
        if self._failed_since is None:
            self._failed_since = ego.t
        plan = self.plan
        if plan is not None and ego.t - plan.t0 <= cfg.max_shift_time + 1e-9 and ego.t - plan.t0 < plan.times[-1]:
            steer, accel = plan.demand_at(ego.t)
            speed = float(plan.state_at(ego.t + self.control_dt)[IV])
            mode, cmd = "shifted", Command(accel=accel, steer=steer, speed=speed)
        else:
            # controlled stop: brake at stop_decel to standstill, steering held where it was
            accel = -cfg.stop_decel if ego.speed > 0.05 else 0.0
            mode, cmd = "stop", Command(accel=accel, steer=self._last.steer, speed=0.0)
        self.status = ControlStatus(mode, solve_ms, solver_status, iters, self._failures, reason)
        return self._emit(cmd)

    def _emit(self, cmd: Command) -> Command:
        cmd = checked_command(cmd, self._last.steer, self.config.limits, self.control_dt)
        self._last = cmd
        return cmd
