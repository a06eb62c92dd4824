"""Pedestrian replay: exact at annotations, smooth between, facing the motion, present only while
annotated, packed into slots, at realistic walking speeds (ETH at 0.667 s per step)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ecas_mj.data import read_scene_file, scene_dt, scene_file
from ecas_mj.sim.replay import PedestrianReplay, load_replay


@pytest.mark.parametrize("scene,t0", [("zara1", 0.0), ("zara1", 13.0), ("eth", 40.0), ("univ", 7.3)])
def test_positions_match_the_data_at_annotation_times(data_dir, scene, t0):
    replay = load_replay(scene, t0, 30.0, data_dir)
    tracks = replay.tracks
    col = {int(p): j for j, p in enumerate(tracks.ped_ids)}
    checked = 0
    k_first = int(math.ceil(t0 / replay.dt - 1e-9))
    for k in range(k_first, k_first + int(30.0 / replay.dt)):
        t = k * replay.dt - t0
        xy, _, visible = replay.poses(t)
        ids = replay.ped_ids(t)
        for s in np.nonzero(visible)[0]:
            np.testing.assert_allclose(xy[s], tracks.positions[k, col[int(ids[s])]], atol=1e-3)
            checked += 1
        # and everyone annotated there (with a walk of two or more annotations) is shown
        shown = set(int(i) for i in ids[visible])
        for j in np.nonzero(tracks.present[k])[0]:
            neighbours = tracks.present[max(k - 1, 0) : k + 2, j].sum()
            if neighbours >= 2:
                assert int(tracks.ped_ids[j]) in shown
    assert checked > 50


def test_between_annotations_smooth_and_facing_the_motion(data_dir):
    replay = load_replay("zara1", 0.0, 60.0, data_dir)
    dt = 0.01
    prev_xy, _, prev_vis = replay.poses(0.0)
    prev_ids = replay.ped_ids(0.0)
    max_step, aligned, total = 0.0, 0, 0
    for i in range(1, int(60.0 / dt)):
        xy, yaw, vis = replay.poses(i * dt)
        ids = replay.ped_ids(i * dt)
        same = vis & prev_vis & (ids == prev_ids)
        if same.any():
            step = np.linalg.norm(xy[same] - prev_xy[same], axis=1)
            max_step = max(max_step, float(step.max()))
            moving = step / dt > 0.3
            heading = np.array([np.cos(yaw[same]), np.sin(yaw[same])]).T
            vel = (xy[same] - prev_xy[same]) / dt
            cos = np.sum(heading[moving] * vel[moving], axis=1) / np.linalg.norm(vel[moving], axis=1)
            aligned += int(np.sum(cos > math.cos(math.radians(30))))
            total += int(moving.sum())
        prev_xy, prev_vis, prev_ids = xy, vis, ids
    assert max_step < 3.0 * dt  # no jumps: below 3 m/s at every 10 ms step
    assert aligned / total > 0.95


def test_presence_follows_the_track(data_dir):
    replay = load_replay("zara1", 0.0, None, data_dir)
    tracks = replay.tracks
    pid = int(tracks.ped_ids[5])
    steps, _ = tracks.track(pid)
    first, last = steps[0] * replay.dt, steps[-1] * replay.dt
    for t, expect in [(first - 0.2, False), (first, True), ((first + last) / 2, True), (last, True), (last + 0.2, False)]:
        ids = replay.ped_ids(t)
        assert (pid in set(ids[ids >= 0].tolist())) == expect, t


def test_slots_never_hold_two_walks_at_once(data_dir):
    replay = load_replay("univ", 0.0, 60.0, data_dir)
    present = replay.tracks.present[replay.k0 : replay.k0 + replay.pos.shape[0]]
    assert replay.n_slots <= present.sum(axis=1).max()
    for s in range(replay.n_slots):
        walks = replay.walk[:, s]
        runs = walks[walks >= 0]
        # a slot's walks come one after another: indices change monotonically, never interleave
        changes = np.flatnonzero(np.diff(runs)) + 1
        assert len(set(runs.tolist())) == len(changes) + 1 if runs.size else True


@pytest.mark.parametrize("scene", ["eth", "hotel", "zara1", "zara2", "univ"])
def test_walking_speeds_are_realistic(data_dir, scene):
    speeds = load_replay(scene, 0.0, None, data_dir).speeds()
    assert 0.5 < np.median(speeds) < 1.6  # m/s, adult walking
    assert np.percentile(speeds, 90) < 2.2


def test_eth_at_the_benchmark_rate_would_run(data_dir):
    tracks = read_scene_file(scene_file("eth", "all", data_dir))
    fast = PedestrianReplay(tracks, 0.4).speeds()
    real = PedestrianReplay(tracks, scene_dt("eth", real_time=True)).speeds()
    np.testing.assert_allclose(np.median(fast) / np.median(real), 10 / 6, rtol=1e-6)
    assert np.median(fast) > 2.0  # the 0.4 s convention makes ETH's pedestrians run


def test_observed_history_matches_the_data(data_dir):
    replay = load_replay("zara1", 0.0, None, data_dir)
    t = 40 * replay.dt
    hist = replay.annotations(t, range(-7, 1))
    ids = replay.ped_ids(t)
    col = {int(p): j for j, p in enumerate(replay.tracks.ped_ids)}
    for s in np.nonzero(ids >= 0)[0]:
        ref = replay.tracks.positions[33:41, col[int(ids[s])]]
        np.testing.assert_allclose(hist[s], ref, atol=1e-9, equal_nan=True)
    assert np.all(np.isnan(hist[ids < 0]))


def test_bad_window_is_refused(data_dir):
    with pytest.raises(ValueError, match="past the file's end"):
        load_replay("zara1", 1e6, 10.0, data_dir)


def test_poses_are_the_hermite_spline_between_annotations(data_dir):
    """poses() (a precomputed polynomial per interval) equals the Hermite formula written out."""
    replay = load_replay("zara1", 3.0, 30.0, data_dir)
    rng = np.random.default_rng(0)
    for t in rng.uniform(0.0, 30.0, 200):
        k, f = replay._grid(t)
        xy, yaw, vis = replay.poses(t)
        np.testing.assert_array_equal(vis, replay.link[k] if f > 1e-9 else replay.walk[k] >= 0)
        h00, h10, h01, h11 = 2 * f**3 - 3 * f**2 + 1, f**3 - 2 * f**2 + f, -2 * f**3 + 3 * f**2, f**3 - f**2
        ref = h00 * replay.pos[k] + h10 * replay.tan[k] + h01 * replay.pos[k + 1] + h11 * replay.tan[k + 1]
        np.testing.assert_allclose(xy[vis], ref[vis], atol=1e-9)
        dyaw = (replay.yaw[k + 1] - replay.yaw[k] + np.pi) % (2 * np.pi) - np.pi
        ref_yaw = replay.yaw[k] + f * dyaw
        err = (yaw - ref_yaw + np.pi) % (2 * np.pi) - np.pi
        np.testing.assert_allclose(err[vis], 0.0, atol=1e-9)


def test_benchmark_windows_find_ten_per_scene_and_nobody_appears_beside_the_route(data_dir):
    """Seed 0 gives 10 windows in every scene (students003, with its standing pedestrians there from
    the start, needs many draws for clear starts), and in them nobody who comes into the perception
    appears within 5 m of the straight route: they walk in from beyond it, or were there at the start."""
    import collections

    from ecas_mj.scenarios import BENCH_SCENES, benchmark_windows, build_setup

    windows = benchmark_windows(10, 0, data_dir=str(data_dir))
    assert collections.Counter(w.scene for w in windows) == {s: 10 for s in BENCH_SCENES}
    for spec in windows[::7]:
        crowd = build_setup(spec).crowd
        a, b = np.asarray(spec.start), np.asarray(spec.goal)
        seen = set(crowd.observe(0.0)[0].tolist())
        for t in np.arange(0.1, 15.0, 0.1):
            ids, xy = crowd.observe(float(t))
            for pid, p in zip(ids.tolist(), xy):
                if pid in seen:
                    continue
                seen.add(pid)
                u = np.clip((p - a) @ (b - a) / ((b - a) @ (b - a)), 0.0, 1.0)
                gap = float(np.hypot(*(p - (a + u * (b - a)))))
                assert gap > 5.0, f"{spec.label()}: pedestrian {pid} appeared {gap:.2f} m from the route at t = {t:.1f} s"


@pytest.mark.parametrize("family", ["wide", "hard"])
def test_the_wide_and_hard_families_keep_their_rules(data_dir, family):
    """Every window of the family: a start 2 m clear of everyone, the straight ride's first conflict (1 m)
    at 2 s or later ("wide") or within 0.6-2 s ("hard"); across the draws both directions and offsets
    beyond the standard family's 25-75%."""
    from ecas_mj.data import SCENE_AREAS
    from ecas_mj.scenarios import benchmark_windows, build_setup, straight_conflict

    windows = benchmark_windows(2, 100, data_dir=str(data_dir), family=family)
    assert len(windows) == 10
    outside, backwards = 0, 0
    for spec in windows:
        crowd = build_setup(spec).crowd
        a, b = np.asarray(spec.start), np.asarray(spec.goal)
        ids, xy = crowd.observe(0.0)
        assert not len(ids) or np.hypot(*(xy - a).T).min() >= 2.0
        closest, first = straight_conflict(crowd, a, b, spec.speed or 3.0)
        assert closest < 1.0
        assert (first >= 2.0) if family == "wide" else (0.6 <= first < 2.0)
        x0, y0, x1, y1 = SCENE_AREAS[spec.scene]
        long_x = (x1 - x0) >= (y1 - y0)
        lateral = (a[1] - y0) / (y1 - y0) if long_x else (a[0] - x0) / (x1 - x0)
        outside += not 0.25 <= lateral <= 0.75
        backwards += (b - a)[0 if long_x else 1] < 0
    assert outside > 0 and 0 < backwards < len(windows)
