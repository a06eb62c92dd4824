"""Pedestrian tracks from noisy, gappy detections (ecas_mj.perception) and the loop's use of them."""

from __future__ import annotations

import numpy as np
import pytest

from ecas_mj.perception import PerceptionConfig, TrackFilter, TrackFilterConfig

DT = 0.4


def walker(t):
    """Two pedestrians: one walking +x at 1.2 m/s, one standing."""
    return np.array([[1.2 * t, 0.0], [5.0, 2.0]])


def test_filtered_tracks_are_closer_to_the_truth_than_the_noisy_detections():
    rng = np.random.default_rng(0)
    tracker = TrackFilter(TrackFilterConfig(measurement_std=0.1))
    raw, filtered, raw_v, filtered_v = [], [], [], []
    before = None
    for k in range(60):
        t = k * DT
        truth = walker(t)
        z = truth + rng.normal(0.0, 0.1, truth.shape)
        ids, xy = tracker.update(t, np.array([4, 9]), z)
        assert ids.tolist() == [4, 9]
        if k >= 10:  # once the filter has settled
            raw.append(np.hypot(*(z - truth).T))
            filtered.append(np.hypot(*(xy - truth).T))
            # the velocity a predictor reads off the history: one step's difference
            true_v = (truth - walker(t - DT)) / DT
            raw_v.append(np.hypot(*((z - before[0]) / DT - true_v).T))
            filtered_v.append(np.hypot(*((xy - before[1]) / DT - true_v).T))
        before = (z, xy)
    assert np.mean(filtered) < 0.9 * np.mean(raw)
    assert np.mean(filtered_v) < 0.7 * np.mean(raw_v)  # raw: about 0.45 m/s of velocity error


def test_a_missed_pedestrian_is_coasted_then_dropped():
    tracker = TrackFilter(TrackFilterConfig(measurement_std=0.0, coast_s=1.2))
    for k in range(10):
        tracker.update(k * DT, np.array([1, 2]), walker(k * DT))
    t_last = 9 * DT
    for j in range(1, 4):  # pedestrian 1 missed for 0.4, 0.8 and 1.2 s: still there, where they would be
        t = t_last + j * DT
        ids, xy = tracker.update(t, np.array([2]), walker(t)[1:])
        assert ids.tolist() == [1, 2]
        assert np.hypot(*(xy[0] - walker(t)[0])) < 0.1
    ids, _ = tracker.update(t_last + 4 * DT, np.array([2]), walker(t_last + 4 * DT)[1:])
    assert ids.tolist() == [2]  # missed for 1.6 s > coast_s: dropped
    ids, xy = tracker.update(t_last + 5 * DT, np.array([1, 2]), walker(t_last + 5 * DT))
    assert ids.tolist() == [1, 2] and np.allclose(xy[0], walker(t_last + 5 * DT)[0])  # a new track, where detected


def test_bad_input_is_refused():
    tracker = TrackFilter()
    with pytest.raises(ValueError, match="2 ids for 1 positions"):
        tracker.update(0.0, np.array([1, 2]), np.zeros((1, 2)))
    tracker.update(1.0, np.array([1]), np.zeros((1, 2)))
    with pytest.raises(ValueError, match="time runs backwards"):
        tracker.update(0.5, np.array([1]), np.zeros((1, 2)))
    with pytest.raises(ValueError, match="measurement_std"):
        TrackFilterConfig(measurement_std=-0.1)
    with pytest.raises(ValueError, match="miss_prob"):
        PerceptionConfig(miss_prob=1.0)
    ids, xy = TrackFilter().update(0.0, np.zeros(0, int), np.zeros((0, 2)))
    assert ids.shape == (0,) and xy.shape == (0, 2)


def test_without_noise_a_detection_is_taken_as_it_is():
    tracker = TrackFilter(TrackFilterConfig(measurement_std=0.0))
    for k in range(6):
        t = k * DT
        ids, xy = tracker.update(t, np.array([1, 2]), walker(t))
        np.testing.assert_allclose(xy, walker(t), rtol=0, atol=1e-12)
    ids, xy = tracker.update(6 * DT, np.array([2]), walker(6 * DT)[1:])  # 1 missed: coasted at 1.2 m/s
    assert np.hypot(*(xy[0] - walker(6 * DT)[0])) < 0.05


def test_a_pedestrian_seen_once_is_not_coasted_but_kept():
    """One detection gives no velocity: a walker missed next would be coasted standing still. Until
    confirmed (confirm_hits detections) a missed track is not reported; but it is kept, so that the next
    detection gives it a velocity (not a new track at rest again): coasted at the walker's speed after."""
    tracker = TrackFilter(TrackFilterConfig(measurement_std=0.0, confirm_hits=2))
    tracker.update(0.0, np.array([1]), walker(0.0)[:1])
    ids, _ = tracker.update(DT, np.zeros(0, int), np.zeros((0, 2)))
    assert ids.tolist() == []
    tracker.update(2 * DT, np.array([1]), walker(2 * DT)[:1])  # the second detection, 0.8 s after the first
    ids, xy = tracker.update(3 * DT, np.zeros(0, int), np.zeros((0, 2)))
    assert ids.tolist() == [1] and np.hypot(*(xy[0] - walker(3 * DT)[0])) < 0.15  # coasted at about 1.2 m/s


def test_the_smoothed_track_is_closer_to_the_truth_than_the_filtered_one():
    rng = np.random.default_rng(1)
    tracker = TrackFilter(TrackFilterConfig(measurement_std=0.1), keep=8)
    filtered, err_filtered, err_smoothed = [], [], []
    for k in range(40):
        t = k * DT
        ids, xy = tracker.update(t, np.array([4, 9]), walker(t) + rng.normal(0.0, 0.1, (2, 2)))
        filtered.append(xy)
        smoothed = tracker.smoothed(ids, 8)
        np.testing.assert_allclose(smoothed[:, -1], xy, rtol=0, atol=1e-12)  # now: the filter's own estimate
        if k >= 10:
            truth = np.stack([walker((k - 7 + j) * DT) for j in range(8)], axis=1)
            err_filtered.append(np.hypot(*(np.stack(filtered[-8:], axis=1) - truth).T).mean())
            err_smoothed.append(np.hypot(*(smoothed - truth).T).mean())
    assert np.mean(err_smoothed) < 0.8 * np.mean(err_filtered)


def test_the_smoother_fills_a_missed_step_and_knows_when_a_track_began():
    tracker = TrackFilter(TrackFilterConfig(measurement_std=0.0), keep=8)
    for k in range(6):
        t = k * DT
        seen = [2] if k == 3 else ([1, 2] if k >= 1 else [2])  # 1 appears at step 1 and is missed at step 3
        tracker.update(t, np.array(seen), walker(t)[np.array(seen) - 1])
    history = tracker.smoothed(np.array([1, 2, 7]), 8)
    truth = np.stack([walker(j * DT) for j in range(-2, 6)], axis=1)  # the 8 columns: steps -2 .. 5
    assert np.isnan(history[0, :3]).all()  # before track 1 began (step 1), and before any update at all
    np.testing.assert_allclose(history[0, 3:], truth[0, 3:], rtol=0, atol=0.02)  # step 3, missed: filled in
    assert abs(history[0, 5, 0] - walker(3 * DT)[0, 0]) < 0.02
    np.testing.assert_allclose(history[1, 2:], truth[1, 2:], rtol=0, atol=1e-9)  # detected exactly, standing
    assert np.isnan(history[2]).all()  # no such track
    every_other = tracker.smoothed(np.array([2]), 3, every=2)
    np.testing.assert_allclose(every_other[0], history[1, [3, 5, 7]], rtol=0, atol=1e-12)


def test_tracks_are_on_by_default_exactly_when_the_perception_is_imperfect():
    from ecas_mj.perception import Perception

    rng = np.random.default_rng(0)
    assert Perception(PerceptionConfig(), rng).filter is None  # perfect perception: the detections as they are
    assert Perception(PerceptionConfig(noise_std=0.1), rng).filter is not None
    assert Perception(PerceptionConfig(miss_prob=0.2), rng).filter is not None
    off = PerceptionConfig(noise_std=0.1, tracks=TrackFilterConfig(enabled=False))
    assert Perception(off, rng).filter is None
    on = PerceptionConfig(tracks=TrackFilterConfig(enabled=True))
    assert Perception(on, rng).filter is not None
