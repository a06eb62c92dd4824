"""The CasADi single-track (kinematic bicycle) model of the scooter and its identified parameters.

The controllers' view of the vehicle: a kinematic bicycle about the rear-axle point whose steering
and acceleration reach the road through linear filters. The filters stand for what lies between a
``Command`` and the tyres on the MuJoCo scooter: the low-level speed loop, and the rider's balance
loop, which must lean the scooter before it can turn and so first steers the other way (a
non-minimum-phase response; see ``ecas_mj/sim/rider.py``). The effective kinematic
steering angle delta (path curvature = tan(delta) / wheelbase) follows the steering demand u as

    delta(s) / u(s) = steer_gain * (1 + b1 s + b2 s^2) wn^2 / (s^2 + 2 zeta wn s + wn^2) * (1 + c s) / (1 + T s)

realised with the filter states (xi, xi') of  xi'' + 2 zeta wn xi' + wn^2 xi = wn^2 steer_gain u,
y = xi + b1 xi' + b2 xi''  (b1 < 0: the counter-steer), and the lead-lag state eta of
T eta' = y - eta, delta = (c/T) y + (1 - c/T) eta (the rider's slow settling after a turn-in).
wn <= 0 means no second-order filter (y = gain u), T <= 0 no lead-lag (delta = y). The MPC adds an
estimated steering bias to delta. The acceleration follows its demand through a first-order lag
accel_tau (0: none).

State ``z`` (NX = 10), all SI:
    0 x      m      rear-axle point, world frame
    1 y      m
    2 yaw    rad    heading, counter-clockwise from +x
    3 v      m/s    forward speed
    4 xi     rad    steering filter state (delta at steady state)
    5 xid    rad/s  its rate
    6 eta    rad    lead-lag state (delta at steady state)
    7 a      m/s^2  effective longitudinal acceleration
    8 dcmd   rad    steering demand held over the last control interval (the last Command.steer)
    9 acmd   m/s^2  acceleration demand held over the last control interval (the last Command.accel)
Input ``u`` (NU = 2): the rates of change of the demands, 0 dcmd_rate rad/s, 1 acmd_rate m/s^3.
Over one control interval dt the new demands dcmd + dt*u[0], acmd + dt*u[1] are held constant
(a zero-order hold, as the 20 Hz loop does). Keeping the previous demand in the state lets input
smoothness be costed without coupling two stages, which fatrop needs.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import casadi as ca
import numpy as np

NX = 10  # state size
NU = 2  # input size
IX, IY, IYAW, IV, IXI, IXID, IETA, IA, IDCMD, IACMD = range(NX)
NC = 8  # the continuous states x .. a (the demands are held, not integrated)

# where scripts/identify_vehicle.py writes the identified parameters
PARAMS_FILE = Path(__file__).with_name("vehicle_params.json")

_LAG_FREE_TAU = 1e-3  # s; a lag shorter than this is treated as none (avoids a stiff RK4)


@dataclass(frozen=True)
class VehicleParams:
    """Parameters of the control model; identified from MuJoCo by scripts/identify_vehicle.py."""

    wheelbase: float  # m, kinematic wheelbase L (curvature = tan(delta) / L)
    steer_gain: float = 1.0  # -, steady-state effective steering / steering demand
    steer_wn: float = 0.0  # rad/s, natural frequency of the steering response (<= 0: instantaneous)
    steer_zeta: float = 1.0  # -, its damping ratio
    steer_b1: float = 0.0  # s, first-order numerator coefficient of the steering response
    steer_b2: float = 0.0  # s^2, second-order numerator coefficient
    steer_T: float = 0.0  # s, lead-lag time constant (<= 0: no lead-lag)
    steer_c: float = 0.0  # s, lead-lag numerator time constant (c > T: overshoot, then a slow settle)
    accel_gain: float = 1.0  # -, steady-state effective acceleration / acceleration demand
    accel_tau: float = 0.0  # s, first-order lag of the effective acceleration behind the demand

    def __post_init__(self) -> None:
        if not (self.wheelbase > 0 and np.isfinite(self.wheelbase)):
            raise ValueError(f"VehicleParams.wheelbase must be a positive length in m, got {self.wheelbase}")
        for name in ("steer_gain", "accel_gain", "steer_zeta"):
            if not getattr(self, name) > 0:
                raise ValueError(f"VehicleParams.{name} must be positive, got {getattr(self, name)}")
        if not self.accel_tau >= 0:
            raise ValueError(f"VehicleParams.accel_tau must be >= 0 s, got {self.accel_tau}")
        for name in ("steer_wn", "steer_b1", "steer_b2", "steer_T", "steer_c"):
            if not np.isfinite(getattr(self, name)):
                raise ValueError(f"VehicleParams.{name} must be finite, got {getattr(self, name)}")

    @property
    def steer_filtered(self) -> bool:
        return self.steer_wn > 0

    @property
    def steer_leadlag(self) -> bool:
        return self.steer_T > _LAG_FREE_TAU

    @property
    def accel_filtered(self) -> bool:
        return self.accel_tau >= _LAG_FREE_TAU


@dataclass(frozen=True)
class OperatingSchedule:
    """Parameters identified on a grid of operating points: speed x lateral acceleration.

    ``at(v, a_lat)`` interpolates bilinearly (held past the grid's edges; |a_lat| is used, the
    scooter being left-right symmetric). The steering response of the rider-and-scooter loop
    depends on both: on speed through the balance loop's gain schedule, on the lean through the
    geometry of the leaning scooter (about 1.5x the small-signal gain in a 0.3 rad lean).
    """

    speeds: tuple[float, ...]  # m/s, increasing
    lateral_accels: tuple[float, ...]  # m/s^2, increasing, from 0
    params: tuple[tuple[VehicleParams, ...], ...]  # [speed][lateral accel], all with the same filter structure

    def __post_init__(self) -> None:
        if len(self.params) != len(self.speeds) or any(len(row) != len(self.lateral_accels) for row in self.params):
            raise ValueError("OperatingSchedule: need a VehicleParams for every (speed, lateral accel) pair")
        for name in ("speeds", "lateral_accels"):
            axis = getattr(self, name)
            if not axis or any(b <= a for a, b in zip(axis, axis[1:])):
                raise ValueError(f"OperatingSchedule: {name} must increase, got {axis}")
        if len({(q.steer_filtered, q.steer_leadlag, q.accel_filtered) for row in self.params for q in row}) != 1:
            raise ValueError("OperatingSchedule: every entry must have the same filter structure")

    def at(self, speed: float, lateral_accel: float = 0.0) -> VehicleParams:
        cells = self._cells(speed, lateral_accel)
        return VehicleParams(**{f.name: self._blend(cells, f.name) for f in fields(VehicleParams)})

    def steer_theta_at(self, speed: float, lateral_accel: float = 0.0, bias: float = 0.0) -> np.ndarray:
        """``steer_theta(self.at(speed, lateral_accel), bias)`` (the same numbers), blending only the steering
        coefficients (the MPC asks for them every control step)."""
        cells = self._cells(speed, lateral_accel)
        return np.array([self._blend(cells, name) for name in _STEER_FIELDS] + [bias], dtype=float)

    def _cells(self, speed: float, lateral_accel: float) -> list[tuple[int, int, float]]:
        """The grid cells (speed index, lateral-acceleration index, weight) the bilinear interpolation blends."""
        def weights(axis, x):
            x = min(max(x, axis[0]), axis[-1])
            i = max(min(int(np.searchsorted(axis, x, side="right")) - 1, len(axis) - 2), 0) if len(axis) > 1 else 0
            if len(axis) == 1:
                return [(0, 1.0)]
            w = (x - axis[i]) / (axis[i + 1] - axis[i])
            return [(i, 1.0 - w), (i + 1, w)]

        return [(i, j, wi * wj) for i, wi in weights(self.speeds, speed) for j, wj in weights(self.lateral_accels, abs(lateral_accel))]

    def _blend(self, cells: list[tuple[int, int, float]], name: str) -> float:
        return float(sum(w * getattr(self.params[i][j], name) for i, j, w in cells))


def _params_from(values: dict, where: str) -> VehicleParams:
    names = {f.name for f in fields(VehicleParams)}
    unknown = set(values) - names
    if unknown:
        raise ValueError(f"{where}: unknown vehicle parameters {sorted(unknown)}")
    return VehicleParams(**values)


def _read_record(path: str | Path | None) -> tuple[Path, dict]:
    path = Path(path) if path is not None else PARAMS_FILE
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no identified vehicle parameters; run `python scripts/identify_vehicle.py`")
    record = json.loads(path.read_text())
    if "params" not in record:
        raise ValueError(f"{path}: expected a 'params' object with the fields of VehicleParams")
    return path, record


def load_vehicle_params(path: str | Path | None = None) -> VehicleParams:
    """The identified (all-speed) parameters from ``path`` (default: the committed vehicle_params.json)."""
    path, record = _read_record(path)
    return _params_from(record["params"], str(path))


def load_schedule(path: str | Path | None = None) -> OperatingSchedule | None:
    """The identified operating-point schedule from ``path``, or None when the file has none."""
    path, record = _read_record(path)
    rows = record.get("schedule")
    if not rows:
        return None
    speeds = sorted({float(r["speed"]) for r in rows})
    accels = sorted({float(r["lateral_accel"]) for r in rows})
    cell = {(float(r["speed"]), float(r["lateral_accel"])): _params_from(r["params"], f"{path}: schedule") for r in rows}
    missing = [(v, a) for v in speeds for a in accels if (v, a) not in cell]
    if missing:
        raise ValueError(f"{path}: schedule lacks the operating points {missing}")
    return OperatingSchedule(tuple(speeds), tuple(accels), tuple(tuple(cell[(v, a)] for a in accels) for v in speeds))


def save_vehicle_params(params: VehicleParams, record: dict, path: str | Path | None = None,
                        schedule: OperatingSchedule | None = None) -> Path:
    """Write ``params`` (and a ``schedule``) with its provenance ``record`` (command, date, fit quality) as JSON."""
    path = Path(path) if path is not None else PARAMS_FILE
    data = {"params": asdict(params)}
    if schedule is not None:
        data["schedule"] = [{"speed": v, "lateral_accel": a, "params": asdict(schedule.params[i][j])}
                            for i, v in enumerate(schedule.speeds) for j, a in enumerate(schedule.lateral_accels)]
    path.write_text(json.dumps({**data, **record}, indent=2) + "\n")
    return path


NTHETA = 8  # steering coefficients passed to the model functions: gain, wn, zeta, b1, b2, T, c, bias
_STEER_FIELDS = ("steer_gain", "steer_wn", "steer_zeta", "steer_b1", "steer_b2", "steer_T", "steer_c")  # the steering coefficients, in order


def steer_theta(p: VehicleParams, bias: float = 0.0) -> np.ndarray:
    """The steering coefficients (NTHETA,) of ``p`` and a steering ``bias`` [rad], as the model functions take them."""
    return np.array([getattr(p, name) for name in _STEER_FIELDS] + [bias], dtype=float)


def _unpack(p: VehicleParams, theta):
    return steer_theta(p) if theta is None else [theta[i] for i in range(NTHETA)]


def _second_order(z, dcmd, p: VehicleParams, theta):
    """(y, xi'') of the second-order stage: its output and the filter acceleration."""
    gain, wn, zeta, b1, b2 = _unpack(p, theta)[:5]
    if not p.steer_filtered:
        return gain * dcmd, 0
    xidd = wn * wn * (gain * dcmd - z[IXI]) - 2 * zeta * wn * z[IXID]
    return z[IXI] + b1 * z[IXID] + b2 * xidd, xidd


def steer_output(z, dcmd, p: VehicleParams, theta=None):
    """Effective kinematic steering angle delta [rad] from the filter states and the held demand.

    ``theta`` (gain, wn, zeta, b1, b2, T, c, bias) overrides p's steering coefficients (numbers or
    symbols); the bias is an additive steering offset the MPC estimates (a slightly asymmetric
    rider rides straight with the bar a little off centre). Which stages exist is p's choice
    (``steer_wn > 0``, ``steer_T > 0``).
    """
    th = _unpack(p, theta)
    y, _ = _second_order(z, dcmd, p, th)
    if p.steer_leadlag:
        r = th[6] / th[5]
        y = r * y + (1 - r) * z[IETA]
    return y + th[7]


def continuous_dynamics(z, dcmd, acmd, p: VehicleParams, theta=None):
    """dz/dt of the continuous states (x, y, yaw, v, xi, xid, eta, a) under held demands (numbers or CasADi)."""
    th = _unpack(p, theta)
    v, yaw = z[IV], z[IYAW]
    delta = steer_output(z, dcmd, p, th)
    y, xidd = _second_order(z, dcmd, p, th)
    a = z[IA] if p.accel_filtered else p.accel_gain * acmd
    dxi, dxid = (z[IXID], xidd) if p.steer_filtered else (0, 0)
    deta = (y - z[IETA]) / th[5] if p.steer_leadlag else 0
    da = (p.accel_gain * acmd - z[IA]) / p.accel_tau if p.accel_filtered else 0
    return [v * ca.cos(yaw), v * ca.sin(yaw), v * ca.tan(_saturate(delta)) / p.wheelbase, a, dxi, dxid, deta, da]


_DELTA_MAX = 1.3  # rad, where the smooth saturation of the effective steering levels off (tan stays finite)


def _saturate(delta):
    """delta / (1 + (delta / 1.3)^8)^(1/8): equal to delta within 1e-4 relative below 0.5 rad, never near pi/2.

    Keeps an optimiser's trial points (unbounded filter states) away from tan's pole.
    """
    return delta / (1 + (delta / _DELTA_MAX) ** 8) ** 0.125


def settled_filters(z: np.ndarray, dcmd: float, p: VehicleParams, theta=None, accel: float | None = None) -> np.ndarray:
    """``z`` with the steering filters at rest under the held demand ``dcmd`` [rad] (and accel state ``accel``)."""
    th = _unpack(p, theta)
    z = np.array(z, dtype=float)
    z[IXI], z[IXID] = th[0] * dcmd, 0.0
    z[IETA] = th[0] * dcmd
    z[IDCMD] = dcmd
    if accel is not None:
        z[IA], z[IACMD] = p.accel_gain * accel, accel
    return z


def fastest_rate(p: VehicleParams) -> float:
    """The fastest pole [1/s] of p's filters (0 without filters): what an explicit integrator must resolve."""
    rates = [0.0]
    if p.steer_filtered:
        z = p.steer_zeta
        rates.append(p.steer_wn * (z + math.sqrt(z * z - 1)) if z >= 1 else p.steer_wn)
    if p.steer_leadlag:
        rates.append(1.0 / p.steer_T)
    if p.accel_filtered:
        rates.append(1.0 / p.accel_tau)
    return max(rates)


def stable_substeps(params: list[VehicleParams], dt: float, at_least: int = 1) -> int:
    """RK4 sub-steps over dt [s] that keep h * (fastest pole) <= 2 for every p (RK4 is stable to about 2.8)."""
    fastest = max(fastest_rate(p) for p in params)
    return max(at_least, int(math.ceil(dt * fastest / 2.0)))


def discrete_model(p: VehicleParams, dt: float, substeps: int = 2) -> ca.Function:
    """F(z, u, theta) -> z_next over one control interval ``dt`` [s]: RK4 with ``substeps`` sub-steps.

    ``theta`` (NTHETA,) are the steering coefficients (``steer_theta(p)`` for p's own).
    """
    if dt <= 0 or substeps < 1:
        raise ValueError(f"discrete_model: need dt > 0 s and substeps >= 1, got dt={dt}, substeps={substeps}")
    z = ca.SX.sym("z", NX)
    u = ca.SX.sym("u", NU)
    theta = ca.SX.sym("theta", NTHETA)
    dcmd = z[IDCMD] + dt * u[0]
    acmd = z[IACMD] + dt * u[1]
    h = dt / substeps

    def f(s):
        return ca.vertcat(*continuous_dynamics(s, dcmd, acmd, p, theta))

    s = z[:NC]
    for _ in range(substeps):
        k1 = f(s)
        k2 = f(s + h / 2 * k1)
        k3 = f(s + h / 2 * k2)
        k4 = f(s + h * k3)
        s = s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    xi = s[IXI] if p.steer_filtered else theta[0] * dcmd
    xid = s[IXID] if p.steer_filtered else 0
    eta = s[IETA] if p.steer_leadlag else theta[0] * dcmd
    a_next = s[IA] if p.accel_filtered else p.accel_gain * acmd
    z_next = ca.vertcat(s[IX], s[IY], s[IYAW], s[IV], xi, xid, eta, a_next, dcmd, acmd)
    return ca.Function("F", [z, u, theta], [z_next], ["z", "u", "theta"], ["z_next"])


def simulate(p: VehicleParams, z0: np.ndarray, demands: np.ndarray, dt: float, substeps: int = 4) -> np.ndarray:
    """Open-loop prediction: z0 (NX,), demands (T, 2) [steer rad, accel m/s^2] held dt each -> (T+1, NX)."""
    F = discrete_model(p, dt, substeps)
    z = np.asarray(z0, dtype=float).copy()
    out = [z.copy()]
    for d in np.asarray(demands, dtype=float):
        u = np.array([(d[0] - z[IDCMD]) / dt, (d[1] - z[IACMD]) / dt])
        z = np.asarray(F(z, u, steer_theta(p))).ravel()
        out.append(z.copy())
    return np.array(out)


def effective_steer(traj: np.ndarray, p: VehicleParams) -> np.ndarray:
    """delta [rad] (T,) of a simulated trajectory (T, NX), at each state with its held demand."""
    return np.array([float(steer_output(z, z[IDCMD], p)) for z in traj])


def initial_state(x: float, y: float, yaw: float, v: float, delta: float = 0.0, a: float = 0.0) -> np.ndarray:
    """A state vector (NX,) at rest in the filters: effective steering ``delta`` [rad] held, accel ``a``."""
    z = np.zeros(NX)
    z[IX], z[IY], z[IYAW], z[IV] = x, y, yaw, v
    z[IXI], z[IETA], z[IA] = delta, delta, a
    z[IDCMD], z[IACMD] = delta, a  # the demands that hold them (for unit gains)
    return z
