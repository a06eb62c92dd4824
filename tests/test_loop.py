"""The closed loop on small embedded scenarios: it runs headless and its metrics agree with its records."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from ecas_mj.config import RunConfig, ScenarioSpec, VideoConfig, from_dict, to_dict, with_overrides
from ecas_mj.loop import Perception, run
from ecas_mj.replay_scenarios import build_setup


def write_scenario(tmp_path, pedestrians, start=(1.0, 3.0), goal=(11.0, 3.0), speed=2.5):
    path = tmp_path / "small.json"
    path.write_text(json.dumps({"name": "small", "bounds": {"x": [0.0, 12.0], "y": [0.0, 6.0]},
                                "start": list(start), "goal": list(goal), "speed": speed,
                                "pedestrians": pedestrians}))
    return str(path)


def small_config(tmp_path, pedestrians, **kw) -> RunConfig:
    spec = ScenarioSpec(name=None, file=write_scenario(tmp_path, pedestrians))
    return RunConfig(scenario=spec, predictor=kw.pop("predictor", "cv"), planner=kw.pop("planner", "temporal"),
                     video=VideoConfig(enabled=False), time_limit=kw.pop("time_limit", 12.0), **kw)


def test_empty_sidewalk_reaches_the_goal(tmp_path):
    result = run(small_config(tmp_path, [[[0.0, 30.0, 30.0], [1.0, 30.0, 30.5]]], planner="straight"))
    m = result.metrics
    assert m["outcome"] == "goal" and m["success"]
    assert m["n_collisions"] == 0
    # 10 m at up to 2.5 m/s from standstill
    assert 4.0 < m["time_to_goal_s"] < 10.0
    assert m["path_length_ratio"] >= 0.85  # it stops within goal_radius (1 m) of the goal
    assert m["cross_track_rms_m"] < 0.1


def test_metrics_agree_with_the_trajectory(tmp_path):
    # one pedestrian standing near the straight line, one crossing it
    peds = [[[0.0, 6.0, 3.6], [5.0, 6.0, 3.65]], [[0.0, 8.5, 0.5], [6.0, 8.5, 5.5]]]
    out = tmp_path / "run"
    result = run(small_config(tmp_path, peds), out_dir=out)
    m = json.loads((out / "metrics.json").read_text())
    rows = list(csv.DictReader((out / "trajectory.csv").open()))
    dist = np.array([float(r["min_distance_m"]) for r in rows])
    t = np.array([float(r["t_s"]) for r in rows])
    np.testing.assert_allclose(m["min_distance_m"], dist[np.isfinite(dist)].min(), rtol=1e-3)
    assert m["intrusion_s"] == pytest.approx(0.05 * np.sum(dist < 0.5), abs=1e-9)
    assert m["success"] == (m["outcome"] == "goal" and m["n_collisions"] == 0)
    if m["outcome"] == "goal":
        assert m["time_to_goal_s"] == pytest.approx(t[-1], abs=1e-9)
    assert m["n_collisions"] == len(m["collisions"])
    assert m["n_collisions_moving"] + m["n_collisions_standing"] == m["n_collisions"]
    # the body-to-body distance never exceeds the centre distance minus the pedestrian's radius by much
    centre = np.array([float(r["nearest_centre_m"]) for r in rows])
    ok = np.isfinite(dist) & np.isfinite(centre)
    assert (dist[ok] <= centre[ok]).all()
    assert (out / "summary.png").stat().st_size > 10_000
    saved = json.loads((out / "config.json").read_text())
    assert from_dict(saved) == result.config
    assert m["predict_ms"]["median"] is not None and m["plan_ms"]["median"] is not None
    assert m["realtime_factor"] > 0


def test_bad_starts_are_refused(tmp_path):
    peds = [[[0.0, 1.2, 3.0], [4.0, 1.2, 3.1]]]
    with pytest.raises(ValueError, match="from pedestrian 0 at t0"):
        build_setup(ScenarioSpec(name=None, file=write_scenario(tmp_path, peds)))
    with pytest.raises(ValueError, match="outside the drivable area"):
        build_setup(ScenarioSpec(name=None, file=write_scenario(tmp_path, peds), start=(-1.0, 3.0)))


def test_replay_needs_start_and_goal_inside_the_scene(data_dir):
    with pytest.raises(ValueError, match="needs --start"):
        build_setup(ScenarioSpec(name=None, scene="zara1", t0=10.0, data_dir=str(data_dir)))
    with pytest.raises(ValueError, match="outside the drivable area"):
        build_setup(ScenarioSpec(name=None, scene="zara1", t0=10.0, start=(1.0, 5.0), goal=(40.0, 5.0), data_dir=str(data_dir)))
    with pytest.raises(ValueError, match="from pedestrian 87 at t0"):  # someone stands there then
        build_setup(ScenarioSpec(name=None, scene="univ", t0=30.0, start=(1.5, 7.0), goal=(13.5, 7.0), data_dir=str(data_dir)))
    setup = build_setup(ScenarioSpec(name=None, scene="univ", t0=30.0, start=(1.5, 2.0), goal=(13.5, 7.0),
                                     data_dir=str(data_dir)))
    assert setup.test_split == "univ"
    ids, xy = setup.crowd.observe(0.0)
    assert len(ids) > 5 and np.isfinite(xy).all()


def test_perception_history_is_aligned_to_the_last_step():
    p = Perception()
    p.add(np.array([1, 2]), np.array([[0.0, 0.0], [5.0, 5.0]]))
    p.add(np.array([2]), np.array([[5.5, 5.0]]))
    h = p.history(np.array([2, 1]))
    assert h.shape == (2, 8, 2)
    np.testing.assert_allclose(h[0, -2:], [[5.0, 5.0], [5.5, 5.0]])
    assert np.isnan(h[1, -1]).all() and np.allclose(h[1, -2], [0.0, 0.0])
    assert np.isnan(h[:, :6]).all()


def test_config_overrides_and_round_trip():
    cfg = with_overrides(RunConfig(), {"rates.control_dt": 0.1, "planner": "paper"})
    assert cfg.rates.control_dt == 0.1 and cfg.planner == "paper"
    assert from_dict(to_dict(cfg)) == cfg
    with pytest.raises(ValueError, match="no field"):
        with_overrides(cfg, {"rates.nope": 1})
