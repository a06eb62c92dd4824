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
