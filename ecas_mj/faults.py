"""Faults injected into a run, and what the loop does about each (benchmarks/faults.py).

Perception's own faults (noise, misses, occlusion bursts, latency) are ``perception`` settings; this
section makes the later stages fail, from ``start_s`` for ``duration_s`` of run time:

    fault                       the loop's response (logged in metrics.json "faults")
    predictor "raise"           constant velocity from the same history for that re-plan ("cv-fallback")
    predictor "nan"             the non-finite rows replaced by constant velocity ("cv-fallback")
    predictor "late"            the answer misses its re-plan: the previous prediction, advanced by the
                                time since it was made; pedestrians it did not have by constant velocity
                                ("stale-prediction")
    planner "raise"             the last reference is followed for up to ``hold_s``, then a controlled
                                stop at ``stop_decel`` along it until a plan comes back ("hold", "stop")
    mpc_fail_steps N            N control steps in a row whose MPC solve fails: the MPC's own fallback
                                (the last plan shifted for up to max_shift_time, then its controlled stop)

The same responses catch a stage that fails on its own (an exception, a non-finite answer): nothing
the loop is handed can end a ride in a traceback. The emergency brake (control.emergency) stays
independent of all of them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

PREDICTOR_FAULTS = ("none", "raise", "nan", "late")
PLANNER_FAULTS = ("none", "raise")


@dataclass(frozen=True)
class FaultConfig:
    """Stage failures to inject (none by default) and the loop's fallbacks."""

    predictor: str = "none"  # "none", "raise" (an exception), "nan" (a non-finite answer), "late" (no answer in time)
    planner: str = "none"  # "none", "raise" (an exception at every re-plan in the fault's time)
    mpc_fail_steps: int = 0  # control steps in a row, from start_s, whose MPC solve counts as failed
    start_s: float = 1.0  # s of run time at which the injected faults begin
    duration_s: float = 2.0  # s the predictor and planner faults last
    hold_s: float = 0.8  # s the last reference is followed while the planner fails, before a controlled stop
    stop_decel: float = 2.0  # m/s^2, the controlled stop's deceleration (a standing rider's comfort limit)

    def __post_init__(self) -> None:
        if self.predictor not in PREDICTOR_FAULTS:
            raise ValueError(f"faults.predictor must be one of {PREDICTOR_FAULTS}, got {self.predictor!r}")
        if self.planner not in PLANNER_FAULTS:
            raise ValueError(f"faults.planner must be one of {PLANNER_FAULTS}, got {self.planner!r}")
        if isinstance(self.mpc_fail_steps, bool) or not isinstance(self.mpc_fail_steps, int) or self.mpc_fail_steps < 0:
            raise ValueError(f"faults.mpc_fail_steps must be an integer >= 0, got {self.mpc_fail_steps!r}")
        for name in ("start_s", "duration_s", "hold_s"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not value >= 0:
                raise ValueError(f"faults.{name} must be a number >= 0 s, got {value!r}")
        if isinstance(self.stop_decel, bool) or not isinstance(self.stop_decel, (int, float)) or not self.stop_decel > 0:
            raise ValueError(f"faults.stop_decel must be a number > 0 m/s^2, got {self.stop_decel!r}")

    def active(self, t: float) -> bool:
        """Is the predictor and planner faults' time running at run time t [s]?"""
        return self.start_s - 1e-9 <= t < self.start_s + self.duration_s - 1e-9


class InjectedFault(RuntimeError):
    """A failure the fault injection made (faults.FaultConfig), told apart from a stage's own."""


def advance(prediction: np.ndarray, ids_then: np.ndarray, ids_now: np.ndarray, elapsed: float,
            dt: float) -> tuple[np.ndarray, np.ndarray]:
    """An older prediction (N, K, 2) at ``dt`` steps, made ``elapsed`` s ago for ``ids_then``, as seen now:
    each row of ``ids_now`` it holds advanced along its own positions (linear in time, the last step
    continued past the end); returns (predictions (M, K, 2), found (M,) bool) for ``ids_now``."""
    m, k = len(ids_now), prediction.shape[1] if prediction.ndim == 3 else 0
    out = np.full((m, k, 2), np.nan)
    found = np.zeros(m, bool)
    if m == 0 or k < 2 or len(ids_then) == 0:
        return out, found
    row_of = {int(i): r for r, i in enumerate(ids_then)}
    times = dt * np.arange(1, k + 1)
    wanted = times + elapsed
    for r, pid in enumerate(ids_now):
        row = row_of.get(int(pid))
        if row is None or not np.isfinite(prediction[row]).all():
            continue
        track = prediction[row]
        for axis in range(2):
            inside = np.interp(wanted, times, track[:, axis])
            slope = (track[-1, axis] - track[-2, axis]) / dt
            out[r, :, axis] = np.where(wanted > times[-1], track[-1, axis] + slope * (wanted - times[-1]), inside)
        found[r] = True
    return out, found


def describe(err: BaseException) -> str:
    """One line: what failed (the exception's type and message, cut to 120 characters)."""
    text = f"{type(err).__name__}: {err}".splitlines()[0] if str(err) else type(err).__name__
    return text if len(text) <= 120 else text[:117] + "..."
