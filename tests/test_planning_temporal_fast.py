"""The compiled pedestrian lookups of the time-aware planner give the plans of the numpy code they replaced.

``tests/data/temporal_cases.npz`` holds 19 re-plans recorded in closed-loop rides (students003, crowds_zara01/02,
biwi_eth, biwi_hotel; SR-LSTM predictions, 0-80 pedestrians) and the path and candidates the numpy
implementation (git ddf0e1b) planned for each with ``default_rng(i)``: to the bit on the CPU that recorded them,
within 1e-9 m on another (numpy's BLAS kernels differ by CPU in the last bits of a sum: up to 2e-12 m seen on an
AVX-512 machine). The lookups are also compared, to the bit, with that implementation's array form (below) on
random inputs, in the same run.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ecas_mj.planning.candidates import PlanningConfig
from ecas_mj.planning.temporal import TemporalConfig, TimedPedestrians, plan_temporal

CASES = Path(__file__).parent / "data" / "temporal_cases.npz"


def nearest_numpy(peds: TimedPedestrians, x: np.ndarray, y: np.ndarray, times: np.ndarray):
    """The array form the compiled lookup replaced (TimedPedestrians.nearest_xy at ddf0e1b)."""
    rows = lambda t: np.clip(np.rint(t / peds.table_dt), 0, peds.last).astype(np.intp)  # noqa: E731
    r0 = rows(times - peds.window)
    ax, ay = peds.tx[r0], peds.ty[r0]
    rx, ry = x[:, None] - ax, y[:, None] - ay
    r1 = rows(times + peds.window)
    bx, by = peds.tx[r1] - ax, peds.ty[r1] - ay
    u = np.clip((rx * bx + ry * by) / np.maximum(bx * bx + by * by, 1e-12), 0.0, 1.0)
    rx, ry = rx - u * bx, ry - u * by
    d2 = rx * rx + ry * ry
    k = np.argmin(d2, axis=1)
    m = np.arange(x.shape[0])
    dm = np.sqrt(d2[m, k])
    inv = 1.0 / np.maximum(dm, 1e-12)
    return dm, rx[m, k] * inv, ry[m, k] * inv


@pytest.mark.parametrize("seed", range(6))
def test_lookup_matches_the_array_form_to_the_bit(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 60))
    prediction = np.cumsum(rng.normal(0.0, 0.5, (n, 12, 2)), axis=1) + rng.uniform(-10, 10, (n, 1, 2))
    if seed == 0:
        prediction[1] = prediction[0]  # a tie: the first pedestrian wins, as np.argmin
    peds = TimedPedestrians(prediction, TemporalConfig(), 12.0)
    x, y = rng.uniform(-12, 12, 500), rng.uniform(-12, 12, 500)
    times = rng.uniform(-1.0, 15.0, 500)  # before the table and past its end too
    for a, b in zip(peds.nearest_xy(x, y, times), nearest_numpy(peds, x, y, times)):
        np.testing.assert_array_equal(a, b)
    for k in range(0, 500, 50):
        d, ux, uy = peds.nearest_one(x[k], y[k], times[k])
        dm, vx, vy = nearest_numpy(peds, x[k:k + 1], y[k:k + 1], times[k:k + 1])
        assert d == dm[0] and abs(ux - vx[0]) <= 1e-15 and abs(uy - vy[0]) <= 1e-15


def test_the_position_table_is_predicted_positions():
    from ecas_mj.planning.base import predicted_positions

    rng = np.random.default_rng(3)
    prediction = rng.normal(0.0, 3.0, (7, 12, 2))
    cfg = TemporalConfig()
    peds = TimedPedestrians(prediction, cfg, 20.0)
    times = np.arange(0.0, 20.0 + cfg.time_window_s + 2 * cfg.table_dt_s, cfg.table_dt_s)
    table = predicted_positions(prediction, times, cfg.prediction_dt_s)
    np.testing.assert_array_equal(peds.tx, table[..., 0].T)
    np.testing.assert_array_equal(peds.ty, table[..., 1].T)
    assert TimedPedestrians(np.zeros((0, 12, 2)), cfg, 5.0).nearest_one(0.0, 0.0, 1.0)[0] == np.inf


def test_recorded_replans_plan_what_the_numpy_code_planned():
    cases = np.load(CASES)
    cfg = PlanningConfig().temporal
    for i in range(19):
        r = plan_temporal(cases[f"start{i}"], cases[f"goal{i}"], cases[f"pred{i}"], cases[f"bounds{i}"], None, cfg,
                          np.random.default_rng(i), speed=float(cases[f"speed{i}"]))
        np.testing.assert_allclose(r.path, cases[f"path{i}"], rtol=0, atol=1e-9)
        np.testing.assert_array_equal(np.array([len(c) for c in r.info["candidates"]]), cases[f"ncands{i}"])
        np.testing.assert_allclose(np.concatenate(r.info["candidates"]), cases[f"cands{i}"], rtol=0, atol=1e-9)
