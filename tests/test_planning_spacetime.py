"""The joint (s, l, v) search in time: rides straight when clear, goes round or lets pass, never sidesteps at rest."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ecas_mj.planning.spacetime import SpaceTimeConfig, plan_spacetime
from ecas_mj.planning.speed import SpeedPlanConfig

DT = 0.4
STEPS = (np.arange(12) + 1) * DT
START, GOAL, AXIS = np.zeros(2), np.array([15.0, 0.0]), np.array([1.0, 0.0])
BOUNDS = np.array([[-2.0, -4.0], [20.0, -4.0], [20.0, 4.0], [-2.0, 4.0]])


def standing(x, y):
    return np.tile(np.array([x, y], float), (1, 12, 1))


def clearance(plan, prediction):
    """Smallest distance from the roll-out's points to the pedestrians at the same times (stage k at k dt)."""
    from ecas_mj.planning.base import predicted_positions

    xy = START + plan.s[:, None] * AXIS + plan.l[:, None] * np.array([0.0, 1.0])
    peds = predicted_positions(prediction, plan.t, DT)  # (N, K+1, 2)
    return float(np.hypot(*(peds - xy[None]).transpose(2, 0, 1)).min())


def test_clear_corridor_rides_straight_at_the_reference_speed():
    plan = plan_spacetime(START, (GOAL, AXIS), np.zeros((0, 12, 2)), 3.0, 3.0, BOUNDS)
    np.testing.assert_allclose(plan.l, 0.0, atol=1e-9)
    np.testing.assert_allclose(plan.v, 3.0)
    assert not plan.forbidden
    assert plan.path[0] == pytest.approx(START) and plan.path[-1][0] == pytest.approx(GOAL[0])
    assert np.allclose(plan.path[:, 1], 0.0)
    from_rest = plan_spacetime(START, (GOAL, AXIS), np.zeros((0, 12, 2)), 0.0, 3.0, BOUNDS)
    assert from_rest.v[1] > 0 and from_rest.v[-1] == pytest.approx(3.0) and from_rest.s[-1] > 10.0


def test_goes_round_a_pedestrian_standing_on_the_line():
    prediction = standing(6.0, 0.0)
    plan = plan_spacetime(START, (GOAL, AXIS), prediction, 3.0, 3.0, BOUNDS)
    assert not plan.forbidden
    assert clearance(plan, prediction) > SpeedPlanConfig().hard_clearance_m
    passing = np.argmin(np.abs(plan.s - 6.0))
    assert abs(plan.l[passing]) > 1.0  # beside the pedestrian, not through
    assert plan.v.min() > 2.0  # round, without slowing much
    # the candidate path goes round as well and ends on the finish line
    assert np.abs(plan.path[:, 1]).max() > 1.0 and plan.path[-1][0] == pytest.approx(GOAL[0])


def test_lets_a_column_cross_that_fills_the_corridor():
    # two files of walkers 0.8 m apart, at x = 4 and 4.8 m, fill the corridor's width at t = 0 and walk
    # across it (+y, 1.3 m/s): nobody can be gone round; the tail clears the axis after about 3 s
    walkers = [np.column_stack([np.full(12, x), y0 + 1.3 * STEPS]) for x in (4.0, 4.8)
               for y0 in np.arange(-4.0, 4.01, 0.8)]
    prediction = np.stack(walkers)
    plan = plan_spacetime(START, (GOAL, AXIS), prediction, 1.0, 3.0, BOUNDS)
    assert not plan.forbidden and clearance(plan, prediction) > 0.9
    at_files = np.nonzero(plan.s > 3.0)[0]
    assert at_files.size and plan.t[at_files[0]] > 2.0  # it waits for the column, then gets going
    assert plan.s[-1] > 6.0


def test_no_sideways_move_at_rest():
    # a pedestrian right in front: stopping is all there is; a stopped scooter does not slide sideways
    prediction = np.stack([np.column_stack([1.5 + 0.0 * STEPS, 0.0 * STEPS])])
    plan = plan_spacetime(START, (GOAL, AXIS), prediction, 0.0, 3.0, BOUNDS)
    dl = np.abs(np.diff(plan.l))
    ds = np.diff(plan.s)
    moved = np.hypot(ds, dl)
    assert np.all(dl <= moved * math.sin(math.radians(30.0)) + 1e-9)


def test_keeps_off_the_kerbs():
    narrow = np.array([[-2.0, -1.5], [20.0, -1.5], [20.0, 1.5], [-2.0, 1.5]])
    plan = plan_spacetime(START, (GOAL, AXIS), standing(6.0, -0.8), 3.0, 3.0, narrow)
    assert np.abs(plan.l).max() <= 1.5 - SpeedPlanConfig().edge_hard_m + 0.2


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="v0 >= 0"):
        plan_spacetime(START, (GOAL, AXIS), np.zeros((0, 12, 2)), -1.0, 3.0, BOUNDS)
    with pytest.raises(ValueError, match="multiple of dv/dt"):
        SpaceTimeConfig(accelerations_mps2=(0.3,))
    with pytest.raises(ValueError, match="headings_deg"):
        SpaceTimeConfig(headings_deg=(95.0,))


def test_a_turn_limited_scooter_turns_gradually_and_slows_for_it():
    headings = tuple(np.arange(-30.0, 30.1, 7.5))
    limited = SpaceTimeConfig(headings_deg=headings, max_curvature=0.38)
    prediction = standing(6.0, 0.0)
    plan = plan_spacetime(START, (GOAL, AXIS), prediction, 3.0, 3.0, BOUNDS, None, limited)
    assert not plan.forbidden and clearance(plan, prediction) > SpeedPlanConfig().hard_clearance_m
    step = np.hypot(np.diff(plan.s), np.diff(plan.l))
    heading = np.arctan2(np.diff(plan.l), np.diff(plan.s))
    moving = step > 0.05
    # one lattice heading step (7.5 deg) at most from stage to stage, and no tighter than 1 / 0.38 m on average
    turn = np.abs(np.diff(heading[moving]))
    assert turn.max() <= math.radians(7.5) * 2 + 1e-6
    assert np.all(turn <= 0.38 * step[moving][1:] + math.radians(7.5))
    free = plan_spacetime(START, (GOAL, AXIS), prediction, 3.0, 3.0, BOUNDS)
    assert np.abs(np.diff(np.arctan2(np.diff(free.l), np.diff(free.s)))).max() > math.radians(7.5)  # the free one jumps
    with pytest.raises(ValueError, match="evenly"):
        SpaceTimeConfig(headings_deg=(-30.0, 0.0, 10.0), max_curvature=0.38)
