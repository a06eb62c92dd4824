"""Scenario crowds: the vectorised interpolation equals np.interp per track, walk-on included."""

from __future__ import annotations

import numpy as np

from ecas_mj.scenarios import crossing_scenario
from ecas_mj.types import Scenario
from ecas_mj.sim.crowd import ScenarioCrowd


def _uneven_scenario() -> Scenario:
    tracks = (np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 0.0], [2.5, 1.0, 2.0]]),  # three rows, uneven steps
              np.array([[1.0, 5.0, 5.0], [1.4, 5.0, 5.4]]),  # two rows, starts late
              np.array([[0.0, -1.0, 2.0], [0.4, -1.2, 2.0], [0.8, -1.4, 2.1], [1.2, -1.6, 2.3], [1.6, -1.8, 2.6]]))
    box = np.array([[-10.0, -10.0], [10.0, -10.0], [10.0, 10.0], [-10.0, 10.0]])
    return Scenario("uneven", box, np.zeros(2), np.ones(2), 3.0, tracks)


def test_positions_match_np_interp_per_track():
    for scenario in (_uneven_scenario(), crossing_scenario()):
        for walk_on in (0.0, 5.0):
            crowd = ScenarioCrowd(scenario, walk_on=walk_on)
            for t in np.arange(-0.5, 12.0, 0.037):
                got = crowd._positions(t)
                for i, tr in enumerate(crowd._tracks):
                    if tr[0, 0] <= t <= tr[-1, 0]:
                        ref = [np.interp(t, tr[:, 0], tr[:, 1]), np.interp(t, tr[:, 0], tr[:, 2])]
                        np.testing.assert_allclose(got[i], ref, atol=1e-12)
                    else:
                        assert np.isnan(got[i]).all()


def test_poses_face_the_motion_and_hide_the_absent():
    crowd = ScenarioCrowd(_uneven_scenario(), walk_on=0.0)
    xy, yaw, visible = crowd.poses(0.5)
    np.testing.assert_array_equal(visible, [True, False, True])
    np.testing.assert_allclose(xy[0], [0.5, 0.0])
    np.testing.assert_allclose(yaw[0], 0.0, atol=1e-12)  # walking along +x
    assert np.all(np.isfinite(xy)) and np.all(np.isfinite(yaw))
    xy, yaw, visible = crowd.poses(2.5)  # the first track's last row: facing from the row before
    assert visible[0]
    np.testing.assert_allclose(yaw[0], np.arctan2(2.0 * 0.2 / 1.5, 0.0), atol=1e-12)
    ids, pos = crowd.observe(1.2)
    np.testing.assert_array_equal(ids, [0, 1, 2])
    np.testing.assert_allclose(pos[1], [5.0, 5.2])


# --- pedestrians who react to the scooter (sim.reactive) -------------------------------------------------

import math  # noqa: E402

import pytest  # noqa: E402

from ecas_mj.geometry import segment_distance  # noqa: E402
from ecas_mj.sim.reactive import ReactiveConfig, ReactiveCrowd, Scooter  # noqa: E402
from ecas_mj.types import FOOTPRINT_EXTENT_M, FOOTPRINT_RADIUS_M, PEDESTRIAN_RADIUS  # noqa: E402

BOX = np.array([[-20.0, -20.0], [20.0, -20.0], [20.0, 20.0], [-20.0, 20.0]])


def _walkers(*tracks) -> ScenarioCrowd:
    """Pedestrians walking straight lines: each (x0, y0, x1, y1, duration s)."""
    rows = tuple(np.array([[0.0, x0, y0], [d, x1, y1]]) for x0, y0, x1, y1, d in tracks)
    return ScenarioCrowd(Scenario("walkers", BOX, np.zeros(2), np.ones(2), 3.0, rows), walk_on=0.0)


def _ride(crowd: ReactiveCrowd, until: float, scooter=None):
    """Step to ``until`` s; per step the pedestrians' positions (n, 2) and their distances from their recording."""
    out = []
    for t in np.arange(0.0, until + 1e-9, crowd.config.step_s):
        if scooter is None:
            crowd.advance(float(t))
        else:
            crowd.react(float(t), *scooter)
        ids, xy = crowd.positions()
        _, rec = crowd.base.observe(float(t))
        out.append((ids, xy, np.hypot(*(xy - rec).T) if len(ids) else np.zeros(0)))
    return out


@pytest.mark.parametrize("model", ["orca", "social-force"])
def test_reactive_crowd_on_its_recording_stays_there(model):
    """Two walkers 2 m apart and one who stands: with nobody in their way they keep to their recording."""
    crowd = ReactiveCrowd(_walkers((-5, 0, 5, 0, 8.0), (-5, 2, 5, 2, 8.0), (0, -3, 0, -3, 8.0)), model=model)
    steps = _ride(crowd, 7.5)
    worst = max(float(d.max()) for _, _, d in steps)
    assert worst < 0.05, f"{model}: {worst:.3f} m off the recording"
    ids, xy = crowd.observe(4.0)  # what perception sees is where they are
    np.testing.assert_allclose(xy, crowd.base.observe(4.0)[1], atol=0.05)


def test_orca_pedestrians_on_colliding_recordings_pass_without_overlapping():
    """Two recordings that walk through each other (0.2 m apart head on): ORCA keeps them two radii apart and
    brings them back onto their tracks once past."""
    crowd = ReactiveCrowd(_walkers((-5, 0.1, 5, 0.1, 8.0), (5, -0.1, -5, -0.1, 8.0)), model="orca")
    steps = _ride(crowd, 7.5)
    closest = min(float(np.hypot(*(xy[0] - xy[1]))) for _, xy, _ in steps)
    assert closest >= 2 * PEDESTRIAN_RADIUS - 1e-3
    assert max(float(d.max()) for _, _, d in steps) < 0.8
    assert float(steps[-1][2].max()) < 0.1  # back on their recordings


@pytest.mark.parametrize("yaw", [0.0, math.pi / 2, math.pi])
def test_orca_pedestrian_walks_round_a_standing_scooter_and_never_touches_it(yaw):
    """A pedestrian whose recording walks straight through a standing scooter (along it, across it, at its
    front) goes round it, never overlapping its footprint, and is back on the recording beyond it."""
    u = np.array([math.cos(yaw), math.sin(yaw)])
    mid = 0.5 * (FOOTPRINT_EXTENT_M[0] + FOOTPRINT_EXTENT_M[1])
    rear = -mid * u  # the footprint's middle at the origin
    crowd = ReactiveCrowd(_walkers((-6, 0.05, 6, 0.05, 9.0)), model="orca")
    steps = _ride(crowd, 9.0, scooter=(rear[0], rear[1], yaw))
    a, b = rear + FOOTPRINT_EXTENT_M[0] * u, rear + FOOTPRINT_EXTENT_M[1] * u
    gaps = [float(segment_distance(xy[0], a, b)) - FOOTPRINT_RADIUS_M - PEDESTRIAN_RADIUS for _, xy, _ in steps]
    assert min(gaps) > 0.0, f"overlaps the scooter by {-min(gaps):.3f} m"
    assert max(float(d.max()) for _, _, d in steps) > 0.3  # they did step off their track
    assert float(steps[-1][2].max()) < 0.1 and steps[-1][1][0, 0] > 5.5  # and walked on


def test_reactive_crowd_is_deterministic_and_answers_between_steps():
    def positions():
        crowd = ReactiveCrowd(_walkers((-5, 0.1, 5, 0.1, 8.0), (5, -0.1, -5, -0.1, 8.0), (0, -4, 0, 4, 8.0)))
        _ride(crowd, 6.0, scooter=(-0.5, 1.0, 0.0))
        return crowd, np.array([crowd.observe(t)[1] for t in np.arange(0.0, 8.0, 0.13)])

    (crowd, first), (_, second) = positions(), positions()
    np.testing.assert_array_equal(first, second)
    # between two steps: linear; before the first: the recording; after the last: as far off it as they were
    _, mid = crowd.observe(3.025)
    np.testing.assert_allclose(mid, 0.5 * (crowd.observe(3.0)[1] + crowd.observe(3.05)[1]), atol=1e-9)
    np.testing.assert_allclose(crowd.observe(-1.0)[1], crowd.base.observe(-1.0)[1], atol=0.0)
    off = crowd.observe(6.0)[1] - crowd.base.observe(6.0)[1]
    np.testing.assert_allclose(crowd.observe(7.0)[1] - crowd.base.observe(7.0)[1], off, atol=1e-9)
    xy, _, visible = crowd.poses(2.0)
    np.testing.assert_allclose(xy[visible], crowd.observe(2.0)[1], atol=1e-12)


def test_scooter_velocity_is_seen_from_its_poses():
    crowd = ReactiveCrowd(_walkers((8, 0, 8, 0, 5.0)))
    crowd.react(0.0, 0.0, 0.0, 0.0)
    crowd.react(0.05, 0.15, 0.0, 0.0)
    assert len(crowd.step_ms) == 1
    with pytest.raises(ValueError, match="model must be one of"):
        ReactiveCrowd(crowd.base, ReactiveConfig(), model="jupedsim")
    assert isinstance(Scooter(np.zeros(2), np.ones(2), np.zeros(2)).velocity, np.ndarray)
