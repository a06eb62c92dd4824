"""Metrics, the constant-velocity predictor and the benchmark numbers of the field."""

from __future__ import annotations

import numpy as np
import pytest

from ecas_mj.prediction import load_predictor
from ecas_mj.prediction.base import predict_windows
from ecas_mj.prediction.constant_velocity import ConstantVelocity
from ecas_mj.prediction.evaluate import evaluate
from ecas_mj.prediction.metrics import ade, displacement, fde


def test_metrics_on_known_values():
    truth = np.zeros((2, 3, 2))
    pred = np.zeros((2, 3, 2))
    pred[0, :, 0] = [3.0, 0.0, 0.0]  # errors 3, 0, 0
    pred[1, :, :] = [[0, 0], [3, 4], [6, 8]]  # errors 0, 5, 10
    np.testing.assert_allclose(displacement(pred, truth), [[3, 0, 0], [0, 5, 10]])
    np.testing.assert_allclose(ade(pred, truth), [1.0, 5.0])
    np.testing.assert_allclose(fde(pred, truth), [0.0, 10.0])
    with pytest.raises(ValueError, match="must both be"):
        ade(pred, truth[:, :2])


def line_history(v=(1.0, 0.5), start=(2.0, -1.0)):
    t = np.arange(8)[:, None]
    return np.asarray(start) + t * np.asarray(v)


def test_cv_extrapolates_a_straight_walk():
    h = line_history()[None]
    out = ConstantVelocity().predict(h)
    expect = line_history()[-1] + np.arange(1, 13)[:, None] * np.array([1.0, 0.5])
    np.testing.assert_allclose(out[0], expect, atol=1e-12)
    assert out.shape == (1, 12, 2)


def test_cv_with_nan_histories():
    h = np.stack([line_history(), line_history(), line_history(), line_history()])
    h[1, :6] = np.nan  # seen only at the last two steps: velocity from those
    h[2, :7] = np.nan  # seen once: stands still
    h[3, 5:] = np.nan  # left after step 4: extrapolated from step 4 over the missed steps too
    out = ConstantVelocity().predict(h)
    v = np.array([1.0, 0.5])
    np.testing.assert_allclose(out[1], line_history()[-1] + np.arange(1, 13)[:, None] * v)
    np.testing.assert_allclose(out[2], np.repeat(line_history()[-1][None], 12, axis=0))
    np.testing.assert_allclose(out[3], line_history()[4] + np.arange(4, 16)[:, None] * v)
    assert not np.isnan(out).any()


def test_cv_average_of_last_steps():
    h = line_history()[None].copy()
    h[0, 7] = h[0, 6] + [3.0, 0.5]  # last step (3, .5); step before (1, .5)
    out2 = ConstantVelocity(average_steps=2).predict(h)
    np.testing.assert_allclose(out2[0, 0], h[0, 7] + [2.0, 0.5])
    h[0, 6] = np.nan  # both steps touching step 6 drop out: the average uses what is left
    out3 = ConstantVelocity(average_steps=3).predict(h)
    np.testing.assert_allclose(out3[0, 0], h[0, 7] + [1.0, 0.5])  # only step 4->5 remains in range


def test_cv_rejects_bad_histories():
    cv = ConstantVelocity()
    with pytest.raises(ValueError, match=r"shape \(N, 8, 2\)"):
        cv.predict(np.zeros((3, 7, 2)))
    bad = np.zeros((2, 8, 2))
    bad[1] = np.nan
    with pytest.raises(ValueError, match=r"rows \[1\] have no observation"):
        cv.predict(bad)
    with pytest.raises(ValueError, match="average_steps"):
        ConstantVelocity(average_steps=0)


def test_per_scene_fallback_matches_batched():
    class PerScene:
        name = "per-scene"

        def __init__(self):
            self.calls = 0

        def predict(self, history):
            self.calls += 1
            return ConstantVelocity().predict(history)

    rng = np.random.default_rng(0)
    h = np.cumsum(rng.normal(size=(7, 8, 2)), axis=1)
    window = np.array([0, 0, 1, 1, 1, 2, 2])
    model = PerScene()
    np.testing.assert_allclose(predict_windows(model, h, window), ConstantVelocity().predict(h))
    assert model.calls == 3


def test_load_predictor_by_name():
    assert load_predictor("cv").name == "cv"
    assert load_predictor("cv-avg2", split="zara1").name == "cv-avg2"
    with pytest.raises(ValueError, match="unknown predictor"):
        load_predictor("transformer")


# The field's constant-velocity numbers (PAPER_NOTES.md): (ADE, FDE, pedestrian windows)
SOCIAL_GAN = {"eth": (1.00, 2.23, 181), "hotel": (0.32, 0.62, 1053), "univ": (0.52, 1.17, 24334),
              "zara1": (0.43, 0.96, 2253), "zara2": (0.33, 0.73, 5833)}
SCHOLLER = {"eth": (1.08, 2.28, 364), "hotel": (0.32, 0.61, 1197), "univ": (0.52, 1.17, 24334),
            "zara1": (0.43, 0.95, 2356), "zara2": (0.32, 0.72, 5910)}


@pytest.mark.parametrize("min_agents, table, avg", [(2, SOCIAL_GAN, (0.52, 1.14)), (1, SCHOLLER, (0.53, 1.15))])
def test_cv_reproduces_published_numbers(data_dir, min_agents, table, avg):
    result = evaluate("cv", min_agents=min_agents, data_dir=data_dir)
    for split, (a, f, n) in table.items():
        r = result["splits"][split]
        assert r["n"] == n, split
        assert round(r["ade"], 2) == pytest.approx(a, abs=1e-9), split
        assert round(r["fde"], 2) == pytest.approx(f, abs=1e-9), split
    assert round(result["avg"]["ade"], 2) == pytest.approx(avg[0]) and round(result["avg"]["fde"], 2) == pytest.approx(avg[1])
