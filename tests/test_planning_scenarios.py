"""Scenarios: the paper's two, pedestrians at any time, the JSON file format and its errors, random sidewalks."""

from __future__ import annotations

import json

import numpy as np
import pytest

from ecas_mj.data import DT, PRED_LEN
from ecas_mj.scenarios import get_scenario, load_scenario_file, random_sidewalk, save_scenario_file, scenario_from_dict
from ecas_mj.types import Scenario

PAPER_SPEEDS = {
    "parallel": [2.79, 0.52, 0.71, 1.97, 1.67, 1.55],
    "crossing": [0.72, 0.73, 0.45, 0.90, 0.17, 0.27, 1.35, 0.19, 0.46, 0.54],
}


@pytest.mark.parametrize("name", ["parallel", "crossing"])
def test_embedded_scenarios_have_the_papers_pedestrians(name):
    sc = get_scenario(name)
    assert sc.n_pedestrians == len(PAPER_SPEEDS[name])
    for track, v in zip(sc.pedestrians, PAPER_SPEEDS[name]):
        duration = track[-1, 0] - track[0, 0]
        assert 4.0 <= duration <= 5.0  # "trajectories for around 4 secs"
        length = np.hypot(*np.diff(track[:, 1:], axis=0).T).sum()
        assert length / duration == pytest.approx(v, abs=1e-9)
    heading = [np.arctan2(*(t[-1, 2:0:-1] - t[0, 2:0:-1])) for t in sc.pedestrians]
    along = np.abs(np.cos(heading))
    if name == "parallel":
        assert (along > 0.95).all()  # walking along the sidewalk
    else:
        assert (along < 0.5).all()  # walking across it


def test_positions_are_nan_outside_a_track_and_interpolated_inside():
    track = np.array([[1.0, 0.0, 0.0], [2.0, 2.0, 4.0]])
    sc = Scenario("t", np.array([[0, 0], [10, 0], [10, 5], [0, 5]], float), np.array([1.0, 1.0]), np.array([9.0, 1.0]),
                  3.0, (track,))
    np.testing.assert_allclose(sc.positions(1.5), [[1.0, 2.0]])
    assert np.isnan(sc.positions(0.5)).all() and np.isnan(sc.positions(2.5)).all()
    pred = sc.prediction(1.0, steps=4, dt=0.4)  # 1.4, 1.8 inside; 2.2, 2.6 continued at the last velocity
    np.testing.assert_allclose(pred[0], [[0.8, 1.6], [1.6, 3.2], [2.4, 4.8], [3.2, 6.4]], atol=1e-12)
    assert np.isnan(sc.prediction(0.0, PRED_LEN, DT)).all()  # not there yet: a whole row of NaN


def test_json_round_trip_and_both_bounds_forms(tmp_path):
    sc = get_scenario("crossing")
    path = tmp_path / "crossing.json"
    save_scenario_file(sc, path)
    back = load_scenario_file(path)
    np.testing.assert_allclose(back.bounds, sc.bounds)
    np.testing.assert_allclose(back.start, sc.start)
    assert back.speed == sc.speed and back.name == "crossing"
    for a, b in zip(back.pedestrians, sc.pedestrians):
        np.testing.assert_allclose(a, b)
    rect = scenario_from_dict({"bounds": {"x": [0, 30], "y": [0, 6]}, "start": [1, 3], "goal": [29, 3], "speed": 4,
                               "pedestrians": []}, "mem")
    np.testing.assert_allclose(rect.bounds, [[0, 0], [30, 0], [30, 6], [0, 6]])
    clockwise = scenario_from_dict({"bounds": [[0, 0], [0, 6], [30, 6], [30, 0]], "start": [1, 3], "goal": [29, 3],
                                    "speed": 4, "pedestrians": []}, "mem")
    assert clockwise.bounds.shape == (4, 2)


GOOD = {"bounds": {"x": [0, 30], "y": [0, 6]}, "start": [1, 3], "goal": [29, 3], "speed": 4.0,
        "pedestrians": [[[0, 10, 1], [1, 10, 2]]]}


@pytest.mark.parametrize("change, message", [
    ({"speed": None}, "missing field 'speed'"),
    ({"sped": 3}, "unknown field 'sped'"),
    ({"start": [-1, 3]}, "field 'start': [-1.0, 3.0] lies outside the bounds"),
    ({"goal": [29]}, "field 'goal': expected [x, y] in metres"),
    ({"speed": 9.0}, "field 'speed': 9.0 m/s is not in (0, 5.556]"),
    ({"bounds": {"x": [30, 0], "y": [0, 6]}}, "field 'bounds.x': expected min < max"),
    ({"bounds": [[0, 0], [30, 0], [15, 1], [30, 6], [0, 6]]}, "field 'bounds': polygon is not convex"),
    ({"pedestrians": [[[0, 10, 1], [0, 10, 2]]]}, "field 'pedestrians[0][1]': times must increase strictly"),
    ({"pedestrians": [[[0, 10, 1], [1, 10]]]}, "field 'pedestrians[0][1]': expected [t, x, y]"),
    ({"pedestrians": [[[0, 10, 1]]]}, "field 'pedestrians[0]': expected a list of at least 2"),
    ({"start": [1, True]}, "field 'start[1]': expected a finite number, got True"),
])
def test_scenario_file_errors_name_the_file_and_the_field(tmp_path, change, message):
    data = {**GOOD, **change}
    data = {k: v for k, v in data.items() if v is not None}
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    with pytest.raises(ValueError) as err:
        load_scenario_file(path)
    assert str(err.value).startswith(f"{path}: ")
    assert message in str(err.value)


def test_scenario_file_syntax_error_gives_line_and_column(tmp_path):
    path = tmp_path / "broken.json"
    path.write_text('{"bounds": {"x": [0, 30],\n "y": [0, 6]},, "start": [1, 3]}')
    with pytest.raises(ValueError, match=r"broken.json:2:15: not valid JSON"):
        load_scenario_file(path)
    with pytest.raises(FileNotFoundError, match="does not exist"):
        load_scenario_file(tmp_path / "missing.json")


def test_random_sidewalks_are_seeded_and_in_spec():
    a, b = random_sidewalk(np.random.default_rng(5)), random_sidewalk(np.random.default_rng(5))
    assert a.n_pedestrians == b.n_pedestrians and all(np.array_equal(x, y) for x, y in zip(a.pedestrians, b.pedestrians))
    for seed in range(20):
        sc = random_sidewalk(np.random.default_rng(seed))
        assert 5 <= sc.n_pedestrians <= 15
        np.testing.assert_allclose(sc.bounds.max(axis=0) - sc.bounds.min(axis=0), [30.0, 6.0])
        for track in sc.pedestrians:
            v = np.hypot(*np.diff(track[:, 1:], axis=0).T) / np.diff(track[:, 0])
            assert 0.49 <= v.min() and v.max() <= 1.81  # walking, 0.5-1.8 m/s
        ride = np.hypot(*(sc.goal - sc.start)) / sc.speed
        assert all(track[-1, 0] >= ride for track in sc.pedestrians)  # ground truth over the whole ride
        assert sc.prediction(0.0, PRED_LEN, DT).shape == (sc.n_pedestrians, 12, 2) and np.isfinite(sc.prediction(0.0, PRED_LEN, DT)).all()
