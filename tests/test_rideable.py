"""Rideable paths: candidates ridden under the scooter's curvature and curvature-rate limits."""

import math

import numpy as np
import pytest

from ecas_mj.planning.rideable import RideableConfig, path_curvature, rideable_paths


def _interior(k: np.ndarray) -> np.ndarray:
    return k[2:-2]  # path_curvature is 0 at the ends by definition


def test_a_right_angle_is_ridden_within_the_limits_and_to_its_end():
    cfg = RideableConfig()
    corner = np.array([[0.0, 0.0], [5.0, 0.0], [5.0, 8.0]])
    (ride,) = rideable_paths([corner], np.zeros(2), 0.0, 0.0, cfg)
    assert np.allclose(ride[0], 0.0)
    step = np.hypot(*np.diff(ride, axis=0).T)
    assert np.allclose(step, cfg.step_m)
    k = _interior(path_curvature(ride))
    assert np.abs(k).max() <= cfg.max_curvature + 1e-6
    assert np.abs(np.diff(k)).max() <= cfg.max_curvature_rate * cfg.step_m + 1e-6
    assert np.abs(k).max() > 0.9 * cfg.max_curvature  # the corner needs the tightest turn
    assert abs(ride[-1, 0] - 5.0) < 0.3 and ride[-1, 1] > 7.5  # on the far leg, at its end
    # it cannot turn on the spot: it swings out past the corner (less than a turning radius) and back
    assert 0.3 < ride[:, 0].max() - 5.0 < 1.0 / cfg.max_curvature


def test_a_gentle_path_is_ridden_as_drawn():
    x = np.linspace(0.0, 20.0, 2001)
    gentle = np.stack([x, 1.0 * np.sin(x / 20.0 * math.pi)], axis=1)  # curvature <= 0.025 1/m
    heading = math.atan2(gentle[1, 1] - gentle[0, 1], gentle[1, 0] - gentle[0, 0])
    (ride,) = rideable_paths([gentle], gentle[0], heading, 0.0)
    d = np.min(np.hypot(ride[:, None, 0] - gentle[None, :, 0], ride[:, None, 1] - gentle[None, :, 1]), axis=1)
    assert d.max() < 0.05
    assert ride[-1, 0] > 19.5


def test_a_ride_starts_along_the_heading_and_on_the_present_turn():
    cfg = RideableConfig()
    ahead = np.array([[0.0, 0.0], [10.0, 0.0]])
    # heading 60 degrees off the path, turning further left at 0.2 1/m: first it goes on turning left,
    # then the rate limit brings it round to the right
    (ride,) = rideable_paths([ahead], np.zeros(2), math.radians(60), 0.2, cfg)
    first = ride[1] - ride[0]
    assert abs(math.atan2(first[1], first[0]) - math.radians(60)) < 0.05
    k = path_curvature(ride)
    assert k[1] > 0.1  # still turning left: the curvature changes at the limited rate
    assert np.abs(np.diff(k[1:-2])).max() <= cfg.max_curvature_rate * cfg.step_m + 1e-6
    assert k[2:-2].min() < -0.3


def test_every_candidate_is_ridden_and_short_ones_come_back_as_they_are():
    a = np.array([[0.0, 0.0], [8.0, 0.0]])
    b = np.array([[0.0, 0.0], [4.0, 3.0], [8.0, 3.0]])
    stub = np.array([[0.0, 0.0]])
    out = rideable_paths([a, stub, b], np.zeros(2), 0.0)
    assert len(out) == 3
    assert out[1] is stub or np.array_equal(out[1], stub)
    assert out[0][-1, 0] > 7.8 and abs(out[0][-1, 1]) < 1e-9
    assert out[2][-1, 1] > 2.5


@pytest.mark.parametrize("bad", [np.array([[0.0, np.nan], [1.0, 0.0]]), np.zeros((3, 3))])
def test_bad_candidates_are_refused(bad):
    with pytest.raises(ValueError, match="candidate 0"):
        rideable_paths([bad], np.zeros(2), 0.0)


def test_bad_limits_are_refused():
    with pytest.raises(ValueError, match="max_curvature"):
        RideableConfig(max_curvature=0.0)
    with pytest.raises(ValueError, match="finite"):
        rideable_paths([np.array([[0.0, 0.0], [1.0, 0.0]])], np.zeros(2), math.nan)


def test_a_fast_start_turns_wide():
    cfg = RideableConfig()
    corner = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 8.0]])
    (slow,) = rideable_paths([corner], np.zeros(2), 0.0, 0.0, cfg, speed=1.0)
    (fast,) = rideable_paths([corner], np.zeros(2), 0.0, 0.0, cfg, speed=4.5)
    k = path_curvature(fast)
    s = cfg.step_m * np.arange(len(fast))
    v2 = np.maximum(4.5**2 - 2 * cfg.braking_mps2 * s, 1e-9)
    assert (np.abs(k[1:-1]) <= np.minimum(cfg.max_curvature, cfg.lateral_accel_mps2 / v2[1:-1]) + 1e-6).all()
    assert fast[:, 0].max() > slow[:, 0].max() + 0.5  # the fast ride swings out further
