"""The CasADi single-track (kinematic bicycle) model of the scooter and its identified parameters.

The controllers' view of the vehicle: a kinematic bicycle about the rear-axle point whose steering
and acceleration reach the road through first-order lags. The lags stand for what lies between a
``Command`` and the tyres on the MuJoCo scooter: the low-level speed loop, and the rider's balance
loop that must lean the scooter before it can turn (see ``ecas_mj/control/low_level.py``).

State ``z`` (NX = 8), all SI:
    0 x      m     rear-axle point, world frame
    1 y      m
    2 yaw    rad   heading, counter-clockwise from +x
    3 v      m/s   forward speed
    4 delta  rad   effective kinematic steering angle: path curvature = tan(delta) / wheelbase
    5 a      m/s^2 effective longitudinal acceleration
    6 dcmd   rad   steering demand held over the last control interval (the last Command.steer)
    7 acmd   m/s^2 acceleration demand held over the last control interval (the last Command.accel)
Input ``u`` (NU = 2): the rates of change of the demands, 0 dcmd_rate rad/s, 1 acmd_rate m/s^3.
Over one control interval dt the new demands dcmd + dt*u[0], acmd + dt*u[1] are held constant
(a zero-order hold, as the 20 Hz loop does). Keeping the previous demand in the state lets input
smoothness be costed without coupling two stages, which fatrop needs.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import casadi as ca
import numpy as np

NX = 8  # state size
NU = 2  # input size
STATE_NAMES = ("x", "y", "yaw", "v", "delta", "a", "dcmd", "acmd")
IX, IY, IYAW, IV, IDELTA, IA, IDCMD, IACMD = range(NX)

# where scripts/identify_vehicle.py writes the identified parameters
PARAMS_FILE = Path(__file__).with_name("vehicle_params.json")

_LAG_FREE_TAU = 1e-3  # s; a lag shorter than this is treated as none (avoids a stiff RK4)


@dataclass(frozen=True)
class VehicleParams:
    """Parameters of the control model; identified from MuJoCo by scripts/identify_vehicle.py."""

    wheelbase: float  # m, effective kinematic wheelbase L (curvature = tan(delta) / L)
    steer_gain: float = 1.0  # -, steady-state effective steering / commanded steering
    steer_tau: float = 0.0  # s, first-order lag of the effective steering behind the demand
    accel_gain: float = 1.0  # -, steady-state effective acceleration / commanded acceleration
    accel_tau: float = 0.0  # s, first-order lag of the effective acceleration behind the demand

    def __post_init__(self) -> None:
        if not (self.wheelbase > 0 and np.isfinite(self.wheelbase)):
            raise ValueError(f"VehicleParams.wheelbase must be a positive length in m, got {self.wheelbase}")
        for name in ("steer_gain", "accel_gain"):
            if not getattr(self, name) > 0:
                raise ValueError(f"VehicleParams.{name} must be positive, got {getattr(self, name)}")
        for name in ("steer_tau", "accel_tau"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"VehicleParams.{name} must be >= 0 s, got {getattr(self, name)}")


def load_vehicle_params(path: str | Path | None = None) -> VehicleParams:
    """The identified parameters from ``path`` (default: the committed vehicle_params.json)."""
    path = Path(path) if path is not None else PARAMS_FILE
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no identified vehicle parameters; run `python scripts/identify_vehicle.py`")
    record = json.loads(path.read_text())
    if "params" not in record:
        raise ValueError(f"{path}: expected a 'params' object with the fields of VehicleParams")
    names = {f.name for f in fields(VehicleParams)}
    unknown = set(record["params"]) - names
    if unknown:
        raise ValueError(f"{path}: unknown vehicle parameters {sorted(unknown)}")
    return VehicleParams(**record["params"])


def save_vehicle_params(params: VehicleParams, record: dict, path: str | Path | None = None) -> Path:
    """Write ``params`` with its provenance ``record`` (command, date, fit quality) as JSON."""
    path = Path(path) if path is not None else PARAMS_FILE
    path.write_text(json.dumps({"params": asdict(params), **record}, indent=2) + "\n")
    return path


def continuous_dynamics(z, dcmd, acmd, p: VehicleParams):
    """dz/dt of (x, y, yaw, v, delta, a) under held demands; works on numbers and CasADi symbols."""
    v, yaw = z[IV], z[IYAW]
    delta = p.steer_gain * dcmd if p.steer_tau < _LAG_FREE_TAU else z[IDELTA]
    a = p.accel_gain * acmd if p.accel_tau < _LAG_FREE_TAU else z[IA]
    ddelta = 0 if p.steer_tau < _LAG_FREE_TAU else (p.steer_gain * dcmd - z[IDELTA]) / p.steer_tau
    da = 0 if p.accel_tau < _LAG_FREE_TAU else (p.accel_gain * acmd - z[IA]) / p.accel_tau
    return [v * ca.cos(yaw), v * ca.sin(yaw), v * ca.tan(delta) / p.wheelbase, a, ddelta, da]


def discrete_model(p: VehicleParams, dt: float, substeps: int = 2) -> ca.Function:
    """F(z, u) -> z_next over one control interval ``dt`` [s]: RK4 with ``substeps`` sub-steps."""
    if dt <= 0 or substeps < 1:
        raise ValueError(f"discrete_model: need dt > 0 s and substeps >= 1, got dt={dt}, substeps={substeps}")
    z = ca.SX.sym("z", NX)
    u = ca.SX.sym("u", NU)
    dcmd = z[IDCMD] + dt * u[0]
    acmd = z[IACMD] + dt * u[1]
    h = dt / substeps

    def f(s):
        return ca.vertcat(*continuous_dynamics(s, dcmd, acmd, p))

    s = z[:6]
    for _ in range(substeps):
        k1 = f(s)
        k2 = f(s + h / 2 * k1)
        k3 = f(s + h / 2 * k2)
        k4 = f(s + h * k3)
        s = s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    delta_next = p.steer_gain * dcmd if p.steer_tau < _LAG_FREE_TAU else s[IDELTA]
    a_next = p.accel_gain * acmd if p.accel_tau < _LAG_FREE_TAU else s[IA]
    z_next = ca.vertcat(s[IX], s[IY], s[IYAW], s[IV], delta_next, a_next, dcmd, acmd)
    return ca.Function("F", [z, u], [z_next], ["z", "u"], ["z_next"])


def simulate(p: VehicleParams, z0: np.ndarray, demands: np.ndarray, dt: float, substeps: int = 4) -> np.ndarray:
    """Open-loop prediction: z0 (NX,), demands (T, 2) [steer rad, accel m/s^2] held dt each -> (T+1, NX)."""
    F = discrete_model(p, dt, substeps)
    z = np.asarray(z0, dtype=float).copy()
    out = [z.copy()]
    for d in np.asarray(demands, dtype=float):
        u = np.array([(d[0] - z[IDCMD]) / dt, (d[1] - z[IACMD]) / dt])
        z = np.asarray(F(z, u)).ravel()
        out.append(z.copy())
    return np.array(out)


def initial_state(x: float, y: float, yaw: float, v: float, delta: float = 0.0, a: float = 0.0,
                  dcmd: float | None = None, acmd: float | None = None) -> np.ndarray:
    """A state vector (NX,) from named values; the held demands default to the effective values."""
    return np.array([x, y, yaw, v, delta, a, delta if dcmd is None else dcmd, a if acmd is None else acmd], dtype=float)
