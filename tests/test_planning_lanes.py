"""Lane-shift candidate paths: smooth, inside the area, ending on the finish line."""

from __future__ import annotations

import numpy as np

from ecas_mj.planning.lanes import lane_shift_paths

BOUNDS = np.array([[0.0, 0.0], [20.0, 0.0], [20.0, 6.0], [0.0, 6.0]])


def test_shifts_reach_their_offset_and_the_finish_line():
    paths = lane_shift_paths(np.array([2.0, 3.0]), np.array([1.0, 3.0]), np.array([18.0, 3.0]), (-1.0, 0.0, 1.0),
                             ramp_m=6.0, bounds=BOUNDS)
    assert len(paths) == 3
    for path, offset in zip(paths, (-1.0, 0.0, 1.0)):
        np.testing.assert_allclose(path[0], [2.0, 3.0])
        assert abs(path[-1, 0] - 18.0) < 1e-9  # on the finish line
        assert abs(path[-1, 1] - (3.0 + offset)) < 1e-9
        # the sideways move is gradual: heading within atan(1.5 * offset / ramp) of the axis
        d = np.diff(path, axis=0)
        assert np.abs(np.arctan2(d[:, 1], d[:, 0])).max() <= np.arctan(1.5 * abs(offset) / 6.0) + 1e-3


def test_shifts_stay_inside_and_duplicates_are_dropped():
    # 2 m to the right of y = 1 would leave the area: it is held 0.5 m inside, as is 1 m to the right
    paths = lane_shift_paths(np.array([2.0, 1.0]), np.array([1.0, 1.0]), np.array([18.0, 1.0]), (-2.0, -1.0, 1.0),
                             ramp_m=4.0, bounds=BOUNDS, margin_m=0.5)
    assert len(paths) == 2
    assert all((p[1:, 1] >= 0.5 - 1e-9).all() for p in paths)
    assert lane_shift_paths(np.array([18.5, 3.0]), np.array([1.0, 3.0]), np.array([18.0, 3.0]), (0.0,), 4.0, BOUNDS) == []
