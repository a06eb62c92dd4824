"""The MPC tracking controller: a CasADi NLP built once, re-solved warm every control step, with fallback.

The optimal control problem (states and inputs as in ``vehicle_model``), over stages k = 0..N:

    min   sum_k  c_k [ w_lat e_lat,k^2 + w_lon e_lon,k^2 + w_head 2 (1 - cos(yaw_k - yaw_ref,k - kappa_k d_k))
                       + w_speed (v_k - v_here,k)^2 + w_underspeed min(0, v_k - v_here,k)^2
                       + w_overrun [v_ref,k < overrun_speed] max(0, e_lon,k)^2   (a reference that holds its stops)
                       + w_steer s_k dcmd_k^2 + w_accel acmd_k^2 ]
        + sum_k  c_k [ w_steer_rate s_k u_k,0^2 + w_jerk u_k,1^2 ]          (input smoothness)
    s.t.  z_0 = z_measured,   z_{k+1} = F_k(z_k, u_k)                 (RK4 of the identified model)
          |dcmd_k| <= max_steer, |u_k,0| <= max_steer_rate,  -max_decel <= acmd_k <= max_accel,
          0 <= v_k <= max_speed                                          (k >= 1, hard)

e_lat / e_lon are the lateral / longitudinal offsets of the stage's position from its reference
point (a contouring-style error: e_lat is the cross-track error, e_lon a weak pull along the path).
The points: for a timed plan (``Reference.start_time`` finite: the closed loop's) where the vehicle
should be at that stage by the plan's clock, riding its speed profile from where it is now; for an
untimed path (a path file, the built-in paths) where the last plan puts the vehicle at that stage,
projected onto the path: the reference by place (``progress.along_prediction``). For an untimed
path the cost also follows the path from the point to where the stage is, to first order in
d_k = e_lon saturated at ``contour_reach``: heading yaw_ref + kappa d, speed v_here = v_ref + (dv/ds) d,
and e_lat less kappa d^2 / 2 (kappa = dv/ds = 0 for a timed plan: v_here = v_ref). Without it a
stage ahead of its point was judged against the point's heading, and where the steering is at its
limit the cheapest way to that heading was to ride faster than the profile (yaw rate grows with
speed): on the audit's slow rides (benchmarks/clairvoyant.py --track-rides) the MPC raced through
the slow parts and cut the turns. s_k = (v_ref,k^2 / L)^2 turns the steering terms into the lateral acceleration and jerk of
the demand (the same weight rides alike at 3 and 5 m/s).
c_k = (length of stage k) / dt, the terminal stage weighted by ``terminal_factor``. The first
stage lasts one control period (the command is re-planned then), the others ``dt``.

The problem is written the way fatrop needs it (variables stage by stage, ``X[k+1] == F(X[k],
U[k])``, no cost coupling two stages: the previous demand lives in the state, constant bounds),
so one formulation serves fatrop, IPOPT and the SQP methods alike.
"""

from __future__ import annotations

import atexit
import json
import math
import os
import shutil
import tempfile
import time
from dataclasses import dataclass, field, fields
from pathlib import Path

import casadi as ca
import numpy as np

from ecas_mj.control import jit_cache
from ecas_mj.control.base import ActuationLimits, ControlStatus, checked_command
from ecas_mj.control.progress import along_prediction, horizon, project, sample
from ecas_mj.control.vehicle_model import (IACMD, IDCMD, IV, IX, IY, IYAW, NU, NX, VehicleParams,
                                           NTHETA, OperatingSchedule, discrete_model, settled_filters, stable_substeps, steer_output,
                                           steer_theta)
from ecas_mj.types import Command, EgoState

SOLVERS = ("fatrop", "ipopt", "sqp-qrqp", "sqp-osqp", "sqp-hpipm")
_NREF = 6  # reference values per stage: x, y, yaw, v, and the curvature [1/m] and speed slope dv/ds [1/s] there
_WEIGHTS = ("w_lateral", "w_longitudinal", "w_heading", "w_speed", "w_steer", "w_accel", "w_steer_rate", "w_jerk",
            "w_underspeed", "w_overrun")


_BUILT: dict[str, dict] = {}  # the problems built in this process, by what they depend on (MPCController._build)
_JIT_DIR: list[str] = []


def _jit_workdir() -> str:
    """This process's directory for CasADi's generated C source (removed at exit)."""
    if not _JIT_DIR:
        _JIT_DIR.append(tempfile.mkdtemp(prefix="ecas_mj_jit_"))
        atexit.register(shutil.rmtree, _JIT_DIR[0], True)
    return _JIT_DIR[0]


@dataclass(frozen=True)
class MPCConfig:
    """Settings of the MPC tracker (weights are in cost units per squared SI unit of their term)."""

    horizon: int = 20  # stages N
    dt: float = 0.1  # s, length of every stage after the first (the first lasts one control period)
    solver: str = "fatrop"  # one of SOLVERS
    jit: bool = False  # compile the problem's functions to C (gcc; about a minute the first time on a 2-core CPU,
    # then taken from the cache, control/jit_cache.py; without a compiler: interpreted); a run's MPC is compiled
    substeps: int = 1  # RK4 sub-steps per stage, at least (more when the model's filters need them to stay stable)
    max_iter: int = 100  # optimiser iterations per solve (warm solves take 3-15; the timeout guards real time)
    tol: float = 1e-4  # optimiser tolerance
    barrier_init: float = 1e-3  # fatrop's initial barrier parameter (its mu_init; fatrop's own default is 0.1): a
    # warm solve starts next to the last solution, and a small barrier does not push it back into the interior
    # first (3-4 iterations instead of 4-6 on the tracking paths, the same cross-track errors to 0.1 mm; in the
    # closed loop about 8% fewer of its 7-8 a solve; BENCHMARKS "Path tracking", "Where the loop's time goes")
    timeout: float = 0.04  # s, a solve longer than this counts as failed (a 20 Hz loop has 0.05 s)
    timeout_clock: str = "none"  # what the timeout measures: "none" (no deadline: max_iter alone bounds a
    # solve; the simulation waits, and its decisions do not depend on how loaded the machine is), "wall"
    # time, or the solving thread's "cpu" time (a core of its own): on a vehicle, a real-time deadline
    limits: ActuationLimits = field(default_factory=ActuationLimits)  # hard limits on the demands
    # the weights below are the best of `python scripts/tune_mpc.py --controller mpc --suite medium --trials 60
    # --minutes 20` on the MuJoCo scooter (rounded; the full record is ecas_mj/control/mpc_tuned.json)
    max_jerk: float = 20.0  # m/s^3, |rate of change of the acceleration demand|
    w_lateral: float = 375.0  # 1/m^2, cross-track error
    w_longitudinal: float = 0.137  # 1/m^2, along-track lag behind the reference point
    w_heading: float = 1.15  # 1/rad^2 (of 2(1-cos), ~ heading error^2 for small errors)
    w_speed: float = 4.8  # s^2/m^2, speed error
    w_steer: float = 4.6e-05  # steering demand (keeps the plan from needless lean): s^4/m^2 of lateral accel
    w_accel: float = 0.05  # s^4/m^2, acceleration demand
    w_steer_rate: float = 0.063  # steering-demand rate: s^6/m^2 of lateral jerk
    w_jerk: float = 1.66  # s^6/m^2, acceleration-demand rate
    w_underspeed: float = 300.0  # s^2/m^2, extra weight of riding slower than the reference (one-sided): the
    # speed plan owns the decision to slow down. Without it, a scooter leaning into one turn when a new plan
    # turns the other way is cheapest stopped (the lateral weight dwarfs the speed's): the MPC braked to a
    # stop where the plan rode on (benchmarks/closed_loop.py, temporal+sr-lstm+mpc: 81% success without, 85%
    # with; circle at 5 m/s in benchmarks/tracking.py: cross-track RMS 0.029 -> 0.046 m, it slows less there)
    w_overrun: float = 500.0  # 1/m^2, extra weight of being past a stage's reference point where the reference is
    # at rest (slower than overrun_speed) and holds its stops (Reference.hold_stops): the plan's stop is a line not to
    # cross. Issue #22: the along-track weight is
    # weak (w_longitudinal), and against w_jerk the MPC braked at 0.1-0.3 m/s^2 for a stop planned 0.1 m ahead at
    # 0.5 m/s, ran 0.3 m past it into the kerb's margin, and the re-plans from there went along the kerb (a fall).
    # 2000 kept the stops closer but stopped more rides short of the line (BENCHMARKS "Tried and not kept")
    overrun_speed: float = 0.1  # m/s, a reference slower than this is at rest (w_overrun)
    terminal_factor: float = 0.30  # -, extra weight of the last stage's tracking terms
    contour_reach: float = 1.0  # m, how far along an untimed path from a stage's reference point (its e_lon,
    # smoothly saturated) the cost follows the path's bend and speed profile to first order: a stage ahead of
    # its point is judged by the heading and speed of the path where it is (the module docstring)
    smoothness_min_speed: float = 1.0  # m/s, floor of v_ref in the steering terms' (v_ref^2 / L)^2 weighting
    bias_rate: float = 0.088  # 1/s, how fast the steering-bias estimate follows the measured-minus-predicted steering (0: no bias estimate)
    max_bias: float = 0.03  # rad, bound of the steering-bias estimate
    max_shift_time: float = 1.0  # s, how long the previous plan may be replayed before a controlled stop
    stop_decel: float = 2.0  # m/s^2, deceleration of the controlled stop (<= limits.max_decel)

    def __post_init__(self) -> None:
        if self.solver not in SOLVERS:
            raise ValueError(f"MPCConfig.solver must be one of {SOLVERS}, got {self.solver!r}")
        if self.timeout_clock not in ("wall", "cpu", "none"):
            raise ValueError(f"MPCConfig.timeout_clock must be 'wall', 'cpu' or 'none', got {self.timeout_clock!r}")
        if self.horizon < 2:
            raise ValueError(f"MPCConfig.horizon must be >= 2 stages, got {self.horizon}")
        if not self.dt > 0:
            raise ValueError(f"MPCConfig.dt must be > 0 s, got {self.dt}")
        if not 0 < self.stop_decel <= self.limits.max_decel:
            raise ValueError(f"MPCConfig.stop_decel must be in (0, {self.limits.max_decel}] m/s^2, got {self.stop_decel}")
        if not self.contour_reach > 0:
            raise ValueError(f"MPCConfig.contour_reach must be > 0 m, got {self.contour_reach}")
        if not 0 < self.barrier_init <= 1:
            raise ValueError(f"MPCConfig.barrier_init must be in (0, 1], got {self.barrier_init}")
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


class _Numeric:
    """A CasADi Function of dense inputs and outputs evaluated on numbers through its FunctionBuffer: it reads
    its inputs from numpy arrays (``args``, by name) and writes its outputs into others (``outs``), without
    the conversion of every argument to a DM and back of a plain call (about 40 us a call of the model, 0.2 ms
    a solve); the same evaluation, the same numbers. ``f(*args)`` returns the first output as a new (n,) array,
    as ``np.asarray(f(*args)).ravel()`` does."""

    def __init__(self, f: ca.Function):
        if not (all(f.sparsity_in(i).is_dense() for i in range(f.n_in()))
                and all(f.sparsity_out(i).is_dense() for i in range(f.n_out()))):
            raise ValueError(f"_Numeric: {f.name()} has a sparse input or output")
        self.function = f
        self.args = {f.name_in(i): np.zeros(f.nnz_in(i)) for i in range(f.n_in())}
        self.outs = {f.name_out(i): np.zeros(f.nnz_out(i)) for i in range(f.n_out())}
        self._first = next(iter(self.outs.values()))
        self._buffer, self._eval = f.buffer()
        for i, arg in enumerate(self.args.values()):
            self._buffer.set_arg(i, memoryview(arg))
        for i, out in enumerate(self.outs.values()):
            self._buffer.set_res(i, memoryview(out))

    def __call__(self, *args) -> np.ndarray:
        for buffer, value in zip(self.args.values(), args):
            buffer[:] = value
        self._eval()
        return self._first.copy()

    def evaluate(self) -> bool:
        """One evaluation on what ``args`` hold now; False where it failed (a plain call would have raised)."""
        try:
            self._eval()
        except RuntimeError:
            return False
        return self._buffer.ret() == 0

    def stats(self) -> dict:
        """The statistics of the last evaluation (as ``Function.stats`` after a plain call)."""
        return self._buffer.stats()


def _below(v, v_ref, eps: float = 0.05):
    """About max(0, v_ref - v) [m/s], smooth (the kink of max made the solves a third slower): zero
    with zero slope at v = v_ref, so its square adds no speed bias; -eps/2 at most above it."""
    d = v_ref - v
    return 0.5 * (d + ca.sqrt(d * d + eps * eps) - eps)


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

    def __init__(self, params: VehicleParams, config: MPCConfig = MPCConfig(), control_dt: float = 0.05,
                 schedule: OperatingSchedule | None = None):
        if not 0 < control_dt <= config.dt:
            raise ValueError(f"MPCController: control_dt must be in (0, dt={config.dt}] s, got {control_dt}")
        self.params = params
        self.schedule = schedule  # steering coefficients by operating point (else params' own everywhere)
        self.config = config
        self.control_dt = control_dt  # s
        n = config.horizon
        self.stage_dt = np.array([control_dt] + [config.dt] * (n - 1))  # s, (N,)
        self.stage_times = np.concatenate([[0.0], np.cumsum(self.stage_dt)])  # s, (N+1,)
        self._xi, self._ui = _ocp_layout(n)
        every = [params] + ([q for row in schedule.params for q in row] if schedule is not None else [])
        self.substeps = stable_substeps(every, config.dt, config.substeps)  # RK4 sub-steps per stage actually used
        self._F_control = discrete_model(params, control_dt, self.substeps)  # the first stage; propagates the filters
        self._F_stage = discrete_model(params, config.dt, self.substeps)  # every later stage
        self._build()
        # the model and the constraints evaluated on numbers (the filters, the guesses, the solution's check)
        self._model_first, self._model_stage = _Numeric(self._F_control), _Numeric(self._F_stage)
        self._constraints = _Numeric(self._residual)
        self._solver_numeric = _Numeric(self._solver)
        bounds = self._solver_numeric.args
        bounds["lbx"][:], bounds["ubx"][:], bounds["lbg"][:], bounds["ubg"][:] = self._lbw, self._ubw, self._lbg, self._ubg
        self._weights = config.weights()  # (the config is frozen)
        self._weights_no_hold = self._weights.copy()  # for a reference whose stops may be run through (hold_stops)
        self._weights_no_hold[_WEIGHTS.index("w_overrun")] = 0.0
        self._soon = self.stage_times <= 1.0  # the stages of the next second (the operating point's lateral acceleration)
        self._xi_speed = self._xi[:, IV]  # the speed of every stage in w
        self._tolerated = (self._lbw - 1e-6, self._ubw + 1e-6, self._lbg - 1e-4, self._ubg + 1e-4)  # (_check_solution)
        self.reset()

    # ------------------------------------------------------------------ build once
    _BUILT_FIELDS = ("_nlp", "_nw", "_ng", "_lbg", "_ubg", "_equality", "_lbw", "_ubw", "_solver", "_residual")

    def _build(self) -> None:
        """The NLP and its solver, once per process for one problem: a later controller of the same
        config, model and control period reuses them (the solver keeps no state between solves)."""
        key = repr((self.config, self.params, self.stage_dt.tolist(), self.substeps))
        built = _BUILT.get(key)
        if built is None:
            self._build_problem()
            built = _BUILT[key] = {name: getattr(self, name) for name in self._BUILT_FIELDS}
        for name, value in built.items():
            setattr(self, name, value)

    def _build_problem(self) -> None:
        cfg, n, p = self.config, self.config.horizon, self.params
        F_first, F_rest = self._F_control, self._F_stage
        w = ca.SX.sym("w", (n + 1) * NX + n * NU)
        z0 = ca.SX.sym("z0", NX)
        ref = ca.SX.sym("ref", _NREF, n + 1)
        wts = ca.SX.sym("weights", len(_WEIGHTS) + 1)
        theta = ca.SX.sym("theta", NTHETA)  # steering coefficients at the current speed
        w_lat, w_lon, w_head, w_speed, w_steer, w_accel, w_rate, w_jerk, w_under, w_over, w_term = ca.vertsplit(wts)
        X = [w[self._xi[k]] for k in range(n + 1)]
        U = [w[self._ui[k]] for k in range(n)]

        cost = 0
        g, g_lo, g_hi = [], [], []
        lim = cfg.limits

        def add(expr, lo, hi):
            g.append(expr)
            g_lo.append(np.broadcast_to(lo, (expr.shape[0],)))
            g_hi.append(np.broadcast_to(hi, (expr.shape[0],)))

        def lat_scale(k):
            # steering terms as lateral acceleration (jerk) of the demand: (v^2 / L)^2 at the
            # reference speed, so one weight means the same ride at every speed
            v2 = ca.fmax(ref[3, k], cfg.smoothness_min_speed) ** 2
            return (v2 / p.wheelbase) ** 2

        for k in range(n + 1):
            xr, yr, th, vr, kr, dvr = (ref[i, k] for i in range(_NREF))
            c = self.stage_dt[min(k, n - 1)] / cfg.dt
            dx, dy = X[k][IX] - xr, X[k][IY] - yr
            e_lat = -ca.sin(th) * dx + ca.cos(th) * dy
            e_lon = ca.cos(th) * dx + ca.sin(th) * dy
            # the path where the stage is, to first order in how far along it is from its point
            d = e_lon * cfg.contour_reach / ca.sqrt(cfg.contour_reach**2 + e_lon**2)  # (smoothly no farther than the reach)
            e_lat = e_lat - 0.5 * kr * d * d
            th, vr_here = th + kr * d, vr + dvr * d
            track = (w_lat * e_lat**2 + w_lon * e_lon**2 + w_head * 2 * (1 - ca.cos(X[k][IYAW] - th))
                     + w_speed * (X[k][IV] - vr_here) ** 2 + w_under * _below(X[k][IV], vr_here) ** 2)
            # a stage whose reference is at rest: past its point is past where the plan stops (one-sided)
            track += ca.if_else(vr < cfg.overrun_speed, w_over, 0.0) * _below(0.0, e_lon) ** 2
            if k > 0:
                cost += c * (1 + (w_term if k == n else 0)) * track
                cost += c * (w_steer * lat_scale(k) * X[k][IDCMD] ** 2 + w_accel * X[k][IACMD] ** 2)
            if k < n:
                cost += c * (w_rate * lat_scale(k) * U[k][0] ** 2 + w_jerk * U[k][1] ** 2)
                F = F_first if k == 0 else F_rest
                add(X[k + 1] - F(X[k], U[k], theta), 0.0, 0.0)
                # stage k's own constraints follow its gap (the order hpipm needs)
                if k == 0:
                    add(X[0] - z0, 0.0, 0.0)
                # lateral acceleration of the demand held over interval k at the speed it starts with
                held = X[k][IDCMD] + self.stage_dt[k] * U[k][0]
                add(X[k][IV] ** 2 * ca.tan(held) / lim.wheelbase, -lim.max_lateral_accel, lim.max_lateral_accel)
        params = ca.vertcat(z0, ca.vec(ref), wts, theta)
        nlp = {"x": w, "p": params, "f": cost, "g": ca.vertcat(*g)}
        self._nlp = nlp  # kept to build other solvers of the same problem (benchmarks)
        self._nw, self._ng = w.shape[0], nlp["g"].shape[0]
        self._lbg, self._ubg = np.concatenate(g_lo).astype(float), np.concatenate(g_hi).astype(float)
        self._equality = (self._lbg == self._ubg)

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
        if cfg.jit and jit_cache.available():  # compiled once per machine (control/jit_cache.py)
            common.update({"jit": True, "compiler": "shell", "jit_temp_suffix": False, "jit_name": "ecas_mj_mpc",
                           "jit_cleanup": False,  # (the directory goes at exit)
                           "jit_options": {"flags": ["-O2"], "verbose": False, "cleanup": False,
                                           "compiler": jit_cache.compiler_command(), "directory": _jit_workdir()}})
        if common.get("jit"):  # CasADi writes the generated source into the working directory: this process's own
            here = os.getcwd()
            os.chdir(_jit_workdir())
            try:
                return self._solver_for(nlp, common)
            finally:
                os.chdir(here)
        return self._solver_for(nlp, common)

    def _solver_for(self, nlp: dict, common: dict) -> ca.Function:
        cfg = self.config
        if cfg.solver == "fatrop":
            opts = {**common, "structure_detection": "auto", "debug": False, "equality": [bool(e) for e in self._equality],
                    "fatrop": {"print_level": 0, "max_iter": cfg.max_iter, "tol": cfg.tol, "mu_init": cfg.barrier_init}}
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
            qp_opts.update({"N": n, "nx": [NX] * (n + 1), "nu": [NU] * n + [0], "ng": [NX + 1] + [1] * (n - 1) + [0],
                            "hpipm": {"iter_max": 100}})
        opts = {**common, "qpsol": qp, "qpsol_options": qp_opts, "max_iter": cfg.max_iter,
                "print_header": False, "print_iteration": False, "print_status": False,
                "tol_pr": cfg.tol, "tol_du": cfg.tol, "convexify_strategy": "eigen-clip"}
        return ca.nlpsol("mpc", "sqpmethod", nlp, opts)

    # ------------------------------------------------------------------ step many
    def reset(self) -> None:
        self.plan: Plan | None = None  # last successful horizon
        self._plan_ref: int | None = None  # id of the reference it was solved for
        self._guess: np.ndarray | None = None  # last solver output, successful or not (warm start)
        self._guess_t0 = 0.0
        self._lam_x: np.ndarray | None = None
        self._lam_g: np.ndarray | None = None
        self._ref_id: int | None = None
        self._s = 0.0  # m, progress along the current reference
        self._last = Command(accel=0.0, steer=0.0)
        self._failures = 0
        self.injected_failure = ""  # non-empty: the next solves count as failed for this reason (ecas_mj.faults)
        self._failed_since: float | None = None
        self.status = ControlStatus(mode="ok")
        self.last_window: np.ndarray | None = None  # (4, N+1) reference used by the last solve
        self._filt: np.ndarray | None = None  # model state holding the filter states at _filt_t
        self._filt_t = 0.0
        self._bias = 0.0  # rad, the steering-bias estimate
        self._solve_cpu_ms = float("nan")
        self._cpu_ms = 0.0
        self._theta = steer_theta(self.params)
        self._slope_of, self._slope = None, None  # the reference whose speed slope dv/ds (M,) [1/s] is _slope

    def _filter_state(self, ego: EgoState) -> np.ndarray:
        """The steering and acceleration filter states now, from the commands actually sent.

        The filters are driven by the demands only, so running the model on the sent commands
        tracks them exactly up to model error; the measured steering (from the yaw rate) feeds the bias estimate.
        """
        p, z = self.params, self._filt
        if z is None or abs(ego.t - self._filt_t - self.control_dt) > 1e-6:
            # first call, or a gap in the calls: assume the filters settled at the last demands
            z = settled_filters(np.zeros(NX), self._last.steer, p, self._theta, self._last.accel)
        else:
            u = np.array([(self._last.steer - z[IDCMD]) / self.control_dt, (self._last.accel - z[IACMD]) / self.control_dt])
            z = self._model_first(z, u, self._theta)
        z[IDCMD], z[IACMD] = self._last.steer, self._last.accel
        cfg = self.config
        if ego.speed > 1.5 and cfg.bias_rate > 0:
            measured = math.atan(ego.yaw_rate * p.wheelbase / ego.speed)
            innovation = measured - float(steer_output(z, z[IDCMD], p, self._theta))
            # offset-free tracking: integrate what the model keeps getting wrong into the bias
            self._bias = float(np.clip(self._bias + cfg.bias_rate * self.control_dt * innovation, -cfg.max_bias, cfg.max_bias))
            self._theta[NTHETA - 1] = self._bias  # the bias is the last coefficient
        return z

    def _measured_state(self, ego: EgoState) -> np.ndarray:
        """The model state: pose and speed measured, filters from the sent commands, demands the last sent."""
        filt = self._filter_state(ego)
        self._filt, self._filt_t = filt, ego.t
        z = filt.copy()
        z[IX], z[IY], z[IV] = ego.x, ego.y, max(ego.speed, 0.0)
        yaw = ego.yaw
        if self.plan is not None:  # keep yaw continuous with the plan (the measurement wraps at +-pi)
            ref_yaw = np.interp(ego.t - self.plan.t0, self.plan.times, self.plan.z[:, IYAW])  # (state_at's yaw alone)
            yaw = ref_yaw + math.remainder(yaw - ref_yaw, 2 * math.pi)
        z[IYAW] = yaw
        return z

    def _reference_window(self, ego: EgoState, reference, yaw0: float) -> tuple[np.ndarray, np.ndarray]:
        """The (_NREF, N+1) reference at the stages and its curvature (N+1,) [1/m]."""
        if self._ref_id != id(reference):
            self._ref_id = id(reference)
            proj = project(reference, ego.position())
        else:
            proj = project(reference, ego.position(), s_hint=self._s)
        self._s = proj.s
        plan = self.plan
        if (not math.isfinite(reference.start_time) and plan is not None and self._plan_ref == id(reference)
                and 0.0 <= ego.t - plan.t0 <= self.config.max_shift_time):
            # the reference by place: where the last plan puts the vehicle at each stage
            tau = self.stage_times + (ego.t - plan.t0)
            xy = np.c_[np.interp(tau, plan.times, plan.z[:, IX]), np.interp(tau, plan.times, plan.z[:, IY])]
            s_k, v = along_prediction(reference, proj.s, xy, float(plan.z[-1, IV]), float(self.stage_dt[-1]))
        else:
            s_k, v = horizon(reference, proj.s, self.stage_dt, t_now=ego.t)
        x, y, th, _ = sample(reference, s_k)
        th = th + 2 * math.pi * round((yaw0 - th[0]) / (2 * math.pi))
        curvature = np.interp(s_k, reference.s, reference.curvature)  # 0 past the ends' straight continuation
        curvature[(s_k < reference.s[0]) | (s_k > reference.s[-1])] = 0.0
        if math.isfinite(reference.start_time):  # a timed plan: each stage's point is where to be then
            bend = slope = np.zeros_like(s_k)
        else:
            bend = curvature
            if self._slope_of is not reference:  # dv/ds along the path, once per reference
                self._slope_of, self._slope = reference, np.gradient(reference.speed, reference.s)
            slope = np.interp(s_k, reference.s, self._slope)
            slope[(s_k < reference.s[0]) | (s_k > reference.s[-1])] = 0.0
        return np.vstack([x, y, th, v, bend, slope]), curvature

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
            # cold start: the model rolled out from the measured state holding the current demands
            # (dynamically feasible, unlike the reference itself)
            z = z0.copy()
            guess[self._xi[0]] = z
            for k in range(n):
                F = self._model_first if k == 0 else self._model_stage
                z = F(z, np.zeros(NU), self._theta)
                guess[self._xi[k + 1]] = z
        guess[self._xi[0]] = z0
        return np.clip(guess, self._lbw, self._ubw)

    def step(self, ego: EgoState, reference) -> Command:
        cfg = self.config
        if self.injected_failure:  # a failure the fault injection asks for (ecas_mj.faults): as a failed solve
            return self._fallback(ego, self.injected_failure, "injected", 0, float("nan"))
        if not all(math.isfinite(v) for v in (ego.x, ego.y, ego.yaw, ego.speed, ego.yaw_rate)):
            return self._fallback(ego, "non-finite measured state", "", 0, float("nan"))
        window, curvature = self._reference_window(ego, reference, ego.yaw)
        if self.schedule is not None:
            # the operating point: this speed, and the lateral acceleration the next second of the path asks
            a_lat = ego.speed**2 * float(np.mean(np.abs(curvature[self._soon])))
            self._theta = self.schedule.steer_theta_at(ego.speed, a_lat, self._bias)
        else:
            self._theta = steer_theta(self.params, self._bias)
        z0 = self._measured_state(ego)
        if not np.isfinite(z0).all():
            return self._fallback(ego, "non-finite model state", "", 0, float("nan"))
        window[2] += 2 * math.pi * round((z0[IYAW] - window[2, 0]) / (2 * math.pi))
        self.last_window = window
        weights = self._weights if reference.hold_stops else self._weights_no_hold
        p = np.concatenate([z0, window.T.ravel(), weights, self._theta])
        x0 = self._initial_guess(z0, window, ego.t)
        sol, error, stats, solve_ms = self._solve(x0, p, warm=True)
        solver_status = str(stats.get("return_status", ""))
        iters = int(stats.get("iter_count", 0) or 0)
        w = np.asarray(sol["x"]).ravel() if sol is not None else None  # (the solution as numbers, converted once)
        if sol is not None and self._stalls(w, window):
            # the plan brakes to a standstill the reference does not ask for: a local minimum the
            # warm start (or the straight-ahead cold start) led into; try from a pursuit of the path
            sol2, error2, stats2, ms2 = self._solve(self._pursuit_guess(z0, window), p, warm=False)
            solve_ms += ms2
            if sol2 is not None and stats2.get("success", False) and float(sol2["f"]) < float(sol["f"]):
                sol, error, stats = sol2, error2, stats2
                solver_status, iters = str(stats.get("return_status", "")), iters + int(stats.get("iter_count", 0) or 0)
                w = np.asarray(sol["x"]).ravel()
        self._solve_cpu_ms = self._cpu_ms
        if sol is None:
            return self._fallback(ego, error, solver_status, iters, solve_ms)
        self._guess, self._guess_t0 = w, ego.t
        timed = {"cpu": self._solve_cpu_ms, "wall": solve_ms, "none": 0.0}[cfg.timeout_clock]
        reason = self._check_solution(w, p, bool(stats.get("success", False)), solver_status, timed)
        if reason:
            return self._fallback(ego, reason, solver_status, iters, solve_ms)
        self._lam_x = np.asarray(sol["lam_x"]).ravel()
        self._lam_g = np.asarray(sol["lam_g"]).ravel()
        self.plan = Plan(t0=ego.t, times=self.stage_times, z=w[self._xi].copy(), u=w[self._ui].copy())
        self._plan_ref = id(reference)
        z1 = self.plan.z[1]
        cmd = Command(accel=float(z1[IACMD]), steer=float(z1[IDCMD]))  # an acceleration demand; the speed loop integrates it
        self._failures, self._failed_since = 0, None
        self.status = ControlStatus("ok", solve_ms, self._solve_cpu_ms, solver_status, iters, 0, "")
        return self._emit(cmd, ego.speed)

    def _solve(self, x0: np.ndarray, p: np.ndarray, warm: bool):
        """One solver call: (solution or None, error text, stats, wall ms); CPU ms accumulate in _cpu_ms.

        Through the solver's FunctionBuffer (``_Numeric``; the bounds written into it once); a call that fails
        there is made again the plain way, whose exception names what went wrong (the same evaluation). A
        solver put in place of the built one (a test's, to fail on purpose) is called the plain way."""
        buffered = self._solver_numeric
        args = buffered.args
        args["x0"][:], args["p"][:] = x0, p
        if warm and self.config.solver == "ipopt" and self._lam_g is not None:
            args["lam_x0"][:], args["lam_g0"][:] = self._lam_x, self._lam_g
        else:  # (the solver's defaults)
            args["lam_x0"][:], args["lam_g0"][:] = 0.0, 0.0
        if warm:
            self._cpu_ms = 0.0
        start, cpu_start = time.perf_counter(), time.thread_time()
        solver, sol, error = buffered, None, ""
        if self._solver is buffered.function and buffered.evaluate():
            out = buffered.outs
            sol = {"x": out["x"].copy(), "f": float(out["f"][0]), "lam_x": out["lam_x"].copy(), "lam_g": out["lam_g"].copy()}
        else:
            solver = self._solver
            try:
                sol = self._solver(**{name: value.copy() for name, value in args.items()})
            except RuntimeError as err:  # a solver that throws (evaluation error, bad QP) is a failed solve
                sol, error = None, f"solver raised: {err}"
        ms = (time.perf_counter() - start) * 1e3
        self._cpu_ms += (time.thread_time() - cpu_start) * 1e3
        try:
            stats = solver.stats()
        except RuntimeError:  # some plugins have no stats after a failed call
            stats = {}
        return sol, error, stats, ms

    def _stalls(self, w: np.ndarray, window: np.ndarray) -> bool:
        """Does the solution ``w`` stop (v < 0.2 m/s) where the reference keeps moving (> 1 m/s)?"""
        v = w[self._xi_speed]
        return bool(((v < 0.2) & (window[3] > 1.0)).any())

    def _pursuit_guess(self, z0: np.ndarray, window: np.ndarray) -> np.ndarray:
        """A dynamically feasible guess: the model driven by pure pursuit of the window, within the rate limits."""
        cfg, lim, n = self.config, self.config.limits, self.config.horizon
        guess = np.zeros(self._nw)
        z = z0.copy()
        guess[self._xi[0]] = z
        L = self.params.wheelbase
        for k in range(n):
            j = min(k + 10, n)  # about a second ahead
            dx, dy = window[0, j] - z[IX], window[1, j] - z[IY]
            dist = max(math.hypot(dx, dy), 0.5)
            alpha = math.atan2(dy, dx) - z[IYAW]
            steer = float(np.clip(math.atan(2 * L * math.sin(alpha) / dist), -lim.max_steer, lim.max_steer))
            accel = float(np.clip(window[3, k] - z[IV], -lim.max_decel, lim.max_accel))
            dt = self.stage_dt[k]
            u = np.array([np.clip((steer - z[IDCMD]) / dt, -lim.max_steer_rate, lim.max_steer_rate),
                          np.clip((accel - z[IACMD]) / dt, -cfg.max_jerk, cfg.max_jerk)])
            guess[self._ui[k]] = u
            F = self._model_first if k == 0 else self._model_stage
            z = F(z, u, self._theta)
            z[IV] = max(z[IV], 0.0)
            guess[self._xi[k + 1]] = z
        return np.clip(guess, self._lbw, self._ubw)

    def _check_solution(self, w: np.ndarray, p: np.ndarray, success: bool, solver_status: str, solve_ms: float) -> str:
        """Empty when the solution may be used; otherwise why not."""
        if not success:
            return f"solver failed ({solver_status or 'no status'})"
        if solve_ms > self.config.timeout * 1e3:
            return f"solve took {solve_ms:.1f} ms > timeout {self.config.timeout * 1e3:.0f} ms"
        if not np.isfinite(w).all():
            return "solution holds a non-finite value"
        gv = self._constraints(w, p)
        residual = float(np.max(np.abs(gv[self._equality])))
        if residual > 1e-4:
            return f"dynamics residual {residual:.2e} > 1e-4"
        lbw, ubw, lbg, ubg = self._tolerated  # the bounds less / plus 1e-6 (variables) and 1e-4 (constraints)
        if (w < lbw).any() or (w > ubw).any():
            return "solution violates a bound"
        if (gv < lbg).any() or (gv > ubg).any():
            return "solution violates the lateral-acceleration limit"
        return ""

    def _fallback(self, ego: EgoState, reason: str, solver_status: str, iters: int, solve_ms: float) -> Command:
        cfg = self.config
        self._failures += 1
        if self._failed_since is None:
            self._failed_since = ego.t
        plan = self.plan
        if plan is not None and ego.t - plan.t0 <= cfg.max_shift_time + 1e-9 and ego.t - plan.t0 < plan.times[-1]:
            steer, accel = plan.demand_at(ego.t)
            mode, cmd = "shifted", Command(accel=accel, steer=steer)
        else:
            # controlled stop: brake at stop_decel to standstill, steering held where it was
            accel = -cfg.stop_decel if ego.speed > 0.05 else 0.0
            mode, cmd = "stop", Command(accel=accel, steer=self._last.steer, speed=0.0)
        cpu = self._solve_cpu_ms if math.isfinite(solve_ms) else float("nan")
        self.status = ControlStatus(mode, solve_ms, cpu, solver_status, iters, self._failures, reason)
        return self._emit(cmd, ego.speed)

    def _emit(self, cmd: Command, speed: float) -> Command:
        cmd = checked_command(cmd, self._last.steer, self.config.limits, self.control_dt, speed)
        self._last = cmd
        return cmd


def mpc_config_to_dict(config: MPCConfig) -> dict:
    """The config as plain JSON-ready values (limits nested), as the tuning script writes it."""
    from dataclasses import asdict

    return asdict(config)


def mpc_config_from_dict(values: dict, where: str = "MPC config") -> MPCConfig:
    """An MPCConfig from ``values`` (unknown keys are an error naming ``where``)."""
    names = {f.name for f in fields(MPCConfig)}
    unknown = set(values) - names
    if unknown:
        raise ValueError(f"{where}: unknown MPC settings {sorted(unknown)}; known: {sorted(names)}")
    values = dict(values)
    if "limits" in values:
        lim_names = {f.name for f in fields(ActuationLimits)}
        bad = set(values["limits"]) - lim_names
        if bad:
            raise ValueError(f"{where}: unknown limits {sorted(bad)}; known: {sorted(lim_names)}")
        values["limits"] = ActuationLimits(**values["limits"])
    return MPCConfig(**values)


def load_mpc_config(path) -> MPCConfig:
    """Read an MPC config file: JSON ``{"control": {"mpc": {...}}}`` (the run config's nesting) or the bare object."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such MPC config file")
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise ValueError(f"{path}:{err.lineno}: not valid JSON ({err.msg})") from None
    if isinstance(data, dict) and "control" in data:
        data = data["control"].get("mpc", {})
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a JSON object of MPC settings")
    return mpc_config_from_dict(data, str(path))
