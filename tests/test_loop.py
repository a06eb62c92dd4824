"""The closed loop on small embedded scenarios: it runs headless and its metrics agree with its records."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from ecas_mj.config import RunConfig, from_dict, to_dict, with_overrides
from ecas_mj.evaluation import run_to_dir
from ecas_mj.loop import Episode, plan_error, run
from ecas_mj.perception import Perception, PerceptionConfig
from ecas_mj.types import EgoState, Reference
from ecas_mj.data import SceneTracks
from ecas_mj.scenarios import ScenarioSpec, build_setup
from ecas_mj.sim.crowd import ReplayCrowd
from ecas_mj.sim.replay import PedestrianReplay
from ecas_mj.sim.constants import WHEELBASE


def write_scenario(tmp_path, pedestrians, start=(1.0, 3.0), goal=(11.0, 3.0), speed=2.5):
    path = tmp_path / "small.json"
    path.write_text(json.dumps({"name": "small", "bounds": {"x": [0.0, 12.0], "y": [0.0, 6.0]},
                                "start": list(start), "goal": list(goal), "speed": speed,
                                "pedestrians": pedestrians}))
    return str(path)


def small_config(tmp_path, pedestrians, start_speed=None, predictor="cv", planner="temporal", time_limit=12.0,
                 **overrides) -> RunConfig:
    """A run on a 12 m x 6 m sidewalk; ``overrides`` are dotted fields with "__" for ".", e.g. world__crowd="yielding"."""
    spec = ScenarioSpec(name=None, file=write_scenario(tmp_path, pedestrians), start_speed=start_speed)
    return with_overrides(RunConfig(scenario=spec), {
        "prediction.model": predictor, "planning.planner": planner, "video.enabled": False,
        "episode.time_limit": time_limit, **{k.replace("__", "."): v for k, v in overrides.items()}})


@pytest.mark.parametrize("start_speed, fastest, slowest", [(None, 3.0, 4.5), (0.0, 4.0, 10.0)])
def test_empty_sidewalk_reaches_the_goal(tmp_path, start_speed, fastest, slowest):
    result = run(small_config(tmp_path, [[[0.0, 30.0, 30.0], [1.0, 30.0, 30.5]]], planner="straight",
                              start_speed=start_speed))
    m = result.metrics
    assert m["outcome"] == "goal" and m["success"]
    assert m["n_collisions"] == 0
    # 9 m (the goal radius is 1 m) at 2.5 m/s riding in (3.6 s), or from standstill with a foot down
    assert fastest < m["time_to_goal_s"] < slowest
    assert m["path_length_ratio"] >= 0.85
    assert m["cross_track_rms_m"] < 0.1
    assert result.records["speed"].max() < 2.5 * 1.25  # the reference speed, give or take the tracker's overshoot


def test_plan_error_is_the_ride_against_the_timed_plan_at_this_time():
    # a plan along +x at 2 m/s started at run time 1 s: at 2 s it is at x = 2
    s = np.linspace(0.0, 10.0, 41)
    ref = Reference(xy=np.c_[s, np.zeros_like(s)], yaw=np.zeros_like(s), speed=np.full_like(s, 2.0), t=s / 2.0, s=s,
                    curvature=np.zeros_like(s), start_time=1.0)
    e = plan_error(ref, EgoState(t=2.0, x=2.3, y=-0.4, yaw=0.0, speed=2.0))
    assert e["along_m"] == pytest.approx(0.3) and e["across_m"] == pytest.approx(-0.4)
    assert e["error_m"] == pytest.approx(0.5)
    # an untimed plan, no plan, or past the plan's end: nothing to compare
    untimed = Reference(xy=ref.xy, yaw=ref.yaw, speed=ref.speed, t=ref.t, s=ref.s, curvature=ref.curvature)
    assert plan_error(untimed, EgoState(t=2.0, x=2.0, y=0.0, yaw=0.0, speed=2.0)) is None
    assert plan_error(None, EgoState(t=2.0, x=2.0, y=0.0, yaw=0.0, speed=2.0)) is None
    assert plan_error(ref, EgoState(t=7.0, x=2.0, y=0.0, yaw=0.0, speed=2.0)) is None


def test_the_kinodynamic_plan_is_ridden_as_timed_on_an_empty_sidewalk(tmp_path):
    result = run(small_config(tmp_path, [[[0.0, 30.0, 30.0], [1.0, 30.0, 30.5]]], planner="kinodynamic"))
    m = result.metrics
    assert m["success"] and len(result.plan_errors) >= 5  # one a re-plan (0.4 s) after the first
    assert max(e["error_m"] for e in result.plan_errors[:4]) < 0.01  # straight on at the speed ridden in: to the cm
    assert m["plan_error_max_m"] < 0.3 and m["plan_error_mean_m"] <= m["plan_error_p95_m"] <= m["plan_error_max_m"]


def test_metrics_agree_with_the_trajectory(tmp_path):
    # one pedestrian standing near the straight line, one crossing it
    peds = [[[0.0, 6.0, 3.6], [5.0, 6.0, 3.65]], [[0.0, 8.5, 0.5], [6.0, 8.5, 5.5]]]
    out = tmp_path / "run"
    result = run_to_dir(small_config(tmp_path, peds), out)
    m = json.loads((out / "metrics.json").read_text())
    rows = list(csv.DictReader((out / "trajectory.csv").open()))
    dist = np.array([float(r["min_distance_m"]) for r in rows])
    t = np.array([float(r["t_s"]) for r in rows])
    np.testing.assert_allclose(m["min_distance_m"], dist[np.isfinite(dist)].min(), rtol=1e-3)
    assert m["intrusion_s"] == pytest.approx(0.05 * np.sum(dist < 0.5), abs=1e-9)
    assert m["success"] == (m["outcome"] == "goal" and m["n_collisions"] == 0)
    if m["outcome"] == "goal":
        assert m["time_to_goal_s"] == pytest.approx(t[-1], abs=1e-9)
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
    iterations = result.timings["solve_iterations"]  # the MPC's, one count per solve
    assert len(iterations) == m["solves"] > 0 and min(iterations) >= 1
    assert m["solve_iterations_mean"] == pytest.approx(np.mean(iterations))


def test_the_first_distance_sample_sees_the_pedestrians_where_they_stand(tmp_path):
    # the pedestrians are posed before the first sample is taken (not where the reset parked them)
    peds = [[[0.0, 4.0, 4.0], [5.0, 4.0, 4.1]]]  # standing 3.16 m from the scooter's start at (1, 3)
    result = run(small_config(tmp_path, peds, planner="straight", time_limit=0.2))
    r = result.records
    half = 0.5 * WHEELBASE  # the distance is measured from the middle of the wheelbase
    start_centre = np.array([r["x"][0], r["y"][0]]) + half * np.array([np.cos(r["yaw"][0]), np.sin(r["yaw"][0])])
    ped0 = np.array([4.0, 4.0])
    assert r["nearest_centre"][0] == pytest.approx(float(np.hypot(*(ped0 - start_centre))), abs=0.05)
    d = r["min_distance"]  # body to body: in line with the samples after it (the scooter rides on at 2.5 m/s)
    assert d[0] == pytest.approx(2 * d[1] - d[2], abs=0.02)


def test_pedestrians_who_do_not_walk_into_the_scooter_wait_and_are_counted(tmp_path):
    # someone walking head-on at 1.25 m/s at a scooter that starts from rest and cannot leave the line
    peds = [[[0.0, 9.0, 3.0], [6.0, 1.5, 3.0]]]
    cfg = small_config(tmp_path, peds, time_limit=3.4, start_speed=0.0, planner="straight")
    replay = run(cfg).metrics
    assert replay["pedestrians_waited"] is None and replay["pedestrian_delay_s"] is None
    assert replay["pedestrians_stepped_aside"] is None
    cfg = with_overrides(cfg, {"world.crowd": "yielding", "world.yielding.gap_m": 0.6})
    assert from_dict(to_dict(cfg)) == cfg and cfg.world.yielding.gap_m == 0.6
    result = run(cfg)
    m = result.metrics
    assert m["pedestrians_stepped_aside"] == 1 and m["pedestrians_waited"] <= 1 and m["pedestrian_delay_s"] >= 0.0
    assert m["n_collisions"] == 0 and m["min_distance_m"] > 0.5
    # they have stepped off their line (y = 3) and are no further on than the recording (x = 9 - 1.25 t)
    _, xy = result.setup.crowd.observe(3.4)
    assert abs(xy[0, 1] - 3.0) > 0.3 and xy[0, 0] >= 9.0 - 1.25 * 3.4 - 1e-9


def test_pedestrians_of_the_orca_crowd_walk_round_a_scooter_that_cannot_leave_the_line(tmp_path):
    """The same head-on walker with world.crowd = "orca": they go round the scooter (never touching it) instead
    of through it, and are back near their line beyond it; the run's metrics say how far off it they were."""
    peds = [[[0.0, 9.0, 3.0], [6.0, 1.5, 3.0]]]
    cfg = with_overrides(small_config(tmp_path, peds, time_limit=6.0, start_speed=0.0, planner="straight"),
                         {"world.crowd": "orca"})
    result = run(cfg)
    m = result.metrics
    assert m["n_collisions"] == 0 and m["min_distance_m"] > 0.0
    assert 0.3 < m["pedestrian_deviation_max_m"] < 2.5 and m["pedestrian_deviation_mean_m"] < m["pedestrian_deviation_max_m"]
    assert m["pedestrians_waited"] is None
    assert from_dict(to_dict(cfg)) == cfg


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
    p = Perception(PerceptionConfig(), np.random.default_rng(0))
    p.add(np.array([1, 2]), np.array([[0.0, 0.0], [5.0, 5.0]]))
    p.add(np.array([2]), np.array([[5.5, 5.0]]))
    h = p.history(np.array([2, 1]))
    assert h.shape == (2, 8, 2)
    np.testing.assert_allclose(h[0, -2:], [[5.0, 5.0], [5.5, 5.0]])
    assert np.isnan(h[1, -1]).all() and np.allclose(h[1, -2], [0.0, 0.0])
    assert np.isnan(h[:, :6]).all()


def test_perception_history_steps_the_data_rate_when_replanning_faster():
    p = Perception(PerceptionConfig(), np.random.default_rng(0), replans_per_step=2)  # re-planning every 0.2 s, history at the data's 0.4 s
    for k in range(20):  # pedestrian 7 walks 0.1 m per re-plan
        p.add(np.array([7]), np.array([[0.1 * k, 0.0]]))
    h = p.history(np.array([7]))
    np.testing.assert_allclose(h[0, :, 0], 0.1 * np.arange(5, 20, 2))  # the latest and every 2nd before it
    assert len(p.frames) == 15


def test_replan_period_must_divide_the_data_step():
    from ecas_mj.config import RatesConfig

    assert RatesConfig().replans_per_step == 1 and RatesConfig(replan_dt=0.2).replans_per_step == 2
    with pytest.raises(ValueError, match="replan_dt must divide"):
        RatesConfig(replan_dt=0.3)
    with pytest.raises(ValueError, match="replan_dt must divide"):
        RatesConfig(replan_dt=0.8)


def test_config_overrides_and_round_trip():
    cfg = with_overrides(RunConfig(), {"rates.control_dt": 0.1, "planning.planner": "paper",
                                       "control.mpc.w_speed": 20, "planning.reference.speed_plan.w_crawl": 5.0})
    assert cfg.rates.control_dt == 0.1 and cfg.planning.planner == "paper"
    assert cfg.control.mpc.w_speed == 20.0 and isinstance(cfg.control.mpc.w_speed, float)
    assert cfg.planning.reference.speed_plan.w_crawl == 5.0
    assert from_dict(json.loads(json.dumps(to_dict(cfg)))) == cfg
    for bad, message in ((("rates.nope", 1), "rates has no field 'nope'"), (("nope", 1), "the run has no field"),
                         (("planning", 1), "is a section"), (("seed", 1.5), "expected an integer"),
                         (("control.mpc.w_speed", "abc"), "expected a number"),
                         (("planning.rideable", 5), "expected True or False"),
                         (("planning.planner", "nope"), "planning.planner must be one of"),
                         (("world.model.physics_dt", 0.001), "set from rates.physics_dt"),
                         (("seed.x", 1), "is a value, not a section")):
        with pytest.raises(ValueError, match=message):
            with_overrides(cfg, dict([bad]))


def test_a_run_can_be_rerun_from_its_config_json(tmp_path):
    """`ecas-mj run --config DIR/config.json` rides the same ride: the same metrics."""
    from ecas_mj.cli import main

    peds = [[[0.0, 9.0, 3.3], [6.0, 1.0, 3.3]]]
    first = tmp_path / "first"
    cfg = small_config(tmp_path, peds, time_limit=3.0, control__mpc__w_speed=20)
    run_to_dir(cfg, first)
    assert main(["run", "--config", str(first / "config.json"), "--out", str(tmp_path / "again")]) == 0
    a, b = (json.loads((d / "metrics.json").read_text()) for d in (first, tmp_path / "again"))
    timing = {k for k in a if k.endswith("_ms") or "time" in k or "realtime" in k}
    assert {k: v for k, v in a.items() if k not in timing} == {k: v for k, v in b.items() if k not in timing}
    assert from_dict(json.loads((tmp_path / "again" / "config.json").read_text())) == cfg


def test_walk_in_ends_on_the_first_annotation():
    # pedestrian 7 is there from the start; pedestrian 9 steps into view at step 10 walking +x at 1 m/s
    pos = np.full((30, 2, 2), np.nan)
    pos[:, 0] = np.column_stack([np.full(30, 2.0), np.linspace(0.0, 2.9, 30)])
    k = np.arange(10, 30)
    pos[10:, 1] = np.column_stack([5.0 + 0.4 * (k - 10), np.full(20, 1.0)])
    tracks = SceneTracks(name="synthetic", path=None, frame0=0, ped_ids=np.array([7, 9]), positions=pos)
    replay = PedestrianReplay(tracks, 0.4, 0.0, 11.0)
    crowd = ReplayCrowd(replay, lead=0.0, walk_in=2.0, walk_in_from_m=1.5)
    assert crowd.n_slots == replay.n_slots + 1
    seen = lambda t: dict(zip(*(v.tolist() for v in crowd.observe(t))))  # noqa: E731
    assert 9 not in seen(1.9)  # absent before the walk-in (it starts at 4.0 - max(2.0, 1.5 / 1) s)
    np.testing.assert_allclose(seen(2.0)[9], [3.0, 1.0], atol=1e-9)  # 2 m back along 1 m/s
    np.testing.assert_allclose(seen(3.5)[9], [4.5, 1.0], atol=1e-9)
    np.testing.assert_allclose(seen(4.0)[9], [5.0, 1.0], atol=1e-9)  # the annotation itself, once
    assert list(crowd.observe(3.0)[0]).count(9) == 1 and 7 in seen(3.0)
    xy, yaw, visible = crowd.poses(3.0)
    assert visible.sum() == 2 and np.isclose(yaw[visible][-1], 0.0)
    plain = ReplayCrowd(replay, lead=0.0)
    assert plain.n_slots == replay.n_slots and 9 not in dict(zip(*(v.tolist() for v in plain.observe(3.0))))
    # by default they come from beyond the perception range (20 m at 1 m/s: 20 s), so are there from the start
    far = ReplayCrowd(replay, lead=0.0, walk_in=2.0)
    np.testing.assert_allclose(dict(zip(*(v.tolist() for v in far.observe(0.0))))[9], [1.0, 1.0], atol=1e-9)


def test_a_pedestrian_back_from_a_gap_walks_from_where_they_were_last_seen():
    pos = np.full((30, 1, 2), np.nan)
    pos[:5, 0] = [0.0, 0.0]  # seen standing at the origin until step 4 (1.6 s) ...
    pos[15:, 0] = np.column_stack([4.0 + 0.4 * np.arange(15), np.zeros(15)])  # ... back at step 15 (6.0 s), 4 m on
    tracks = SceneTracks(name="synthetic", path=None, frame0=0, ped_ids=np.array([5]), positions=pos)
    crowd = ReplayCrowd(PedestrianReplay(tracks, 0.4, 0.0, 11.0), lead=0.0, walk_in=2.0)
    seen = lambda t: dict(zip(*(v.tolist() for v in crowd.observe(t))))  # noqa: E731
    for t in (1.0, 1.6, 2.6, 3.8, 5.0, 6.0):  # 4 m in the 4.4 s of the gap, at 0.91 m/s
        assert len(crowd.observe(t)[0]) == 1
        np.testing.assert_allclose(seen(t)[5], [4.0 * max(t - 1.6, 0.0) / 4.4, 0.0], atol=1e-6)


def test_a_standing_pedestrian_whose_track_starts_late_was_there_before():
    """A track that starts standing (the annotation began late) stands on its first point from the
    start, instead of appearing out of nothing (beside the scooter, as likely as anywhere)."""
    pos = np.full((30, 2, 2), np.nan)
    pos[:, 0] = np.column_stack([np.full(30, 2.0), np.linspace(0.0, 2.9, 30)])  # walking all along
    pos[10:, 1] = [8.0, 3.0]  # pedestrian 11 annotated from step 10 (4.0 s), standing
    tracks = SceneTracks(name="synthetic", path=None, frame0=0, ped_ids=np.array([7, 11]), positions=pos)
    replay = PedestrianReplay(tracks, 0.4, 0.0, 11.0)
    crowd = ReplayCrowd(replay, lead=0.0, walk_in=2.0)
    seen = lambda t: dict(zip(*(v.tolist() for v in crowd.observe(t))))  # noqa: E731
    for t in (0.0, 1.9, 3.0, 3.99, 4.0, 6.0):
        np.testing.assert_allclose(seen(t)[11], [8.0, 3.0], atol=1e-9)
        assert list(crowd.observe(t)[0]).count(11) == 1
    xy, yaw, visible = crowd.poses(3.0)
    assert visible.sum() == 2 and np.isfinite(yaw).all()


def test_goal_line_or_point(tmp_path):
    from ecas_mj.types import EgoState

    cfg = small_config(tmp_path, [[[0.0, 30.0, 30.0], [1.0, 30.0, 30.5]]])  # from (1, 3) to (11, 3)
    line, point = Episode(cfg), Episode(with_overrides(cfg, {"episode.goal_mode": "point"}))
    beside = EgoState(t=0.0, x=11.1, y=5.5, yaw=0.0, speed=3.0)
    assert line.at_goal(beside) and not point.at_goal(beside)
    short = EgoState(t=0.0, x=9.5, y=5.5, yaw=0.0, speed=3.0)
    assert not line.at_goal(short)
    near = EgoState(t=0.0, x=10.3, y=3.2, yaw=0.0, speed=3.0)
    assert line.at_goal(near) and point.at_goal(near)


def test_each_section_reaches_its_stage(tmp_path):
    """A field set in a section is what the stage built from it uses (the tracker, the speed plan, the
    planner, the rider, the perception's filter), and the prediction's step is the rates'."""
    cfg = small_config(tmp_path, [[[0.0, 30.0, 30.0], [1.0, 30.0, 30.5]]], control__mpc__w_speed=20.0,
                       planning__reference__speed_plan__w_crawl=5.0, planning__temporal__restarts=3,
                       perception__tracks__enabled=True, perception__noise_std=0.05, rates__perception_dt=0.4)
    ep = Episode(cfg)
    assert ep.tracker.config.w_speed == 20.0 and ep.tracker.config.timeout_clock == "none"
    assert ep.planning.config.reference.speed_plan.w_crawl == 5.0
    assert ep.planning.planner.config.restarts == 3 and ep.planning.planner.config.offset_return is False
    assert ep.perception.filter is not None and ep.perception.filter.measurement_std == 0.05
    pp = Episode(with_overrides(cfg, {"control.tracker": "pure-pursuit", "control.pure_pursuit.lookahead_time": 1.0}))
    assert pp.tracker.config.lookahead_time == 1.0


def test_run_cli_set_applies_fields_and_names_bad_ones(capsys):
    """`ecas-mj run --set section.field=value` reaches the config; an unknown field or a bad value is refused
    with one line naming it (exit 2) before anything is simulated."""
    import argparse

    from ecas_mj.cli import main, run_config

    args = argparse.Namespace(config=None, scene=None, scenario_file=None, scenario=None, t0=None, start=None, goal=None,
                              speed=None, start_speed=None, data_dir=None, predictor="cv", planner=None, controller=None,
                              speed_mode=None, pedestrians="yielding", seed=None, noise=None, miss=None, track=True,
                              no_video=True, overrides=["rates.replan_dt=0.2", "planning.planner=paper", "world.yielding.gap_m=0.5"])
    cfg = run_config(args)
    assert (cfg.rates.replan_dt, cfg.planning.planner, cfg.prediction.model, cfg.world.crowd) == (0.2, "paper", "cv", "yielding")
    assert cfg.world.yielding.gap_m == 0.5 and cfg.perception.tracks.enabled and not cfg.video.enabled
    for bad, message in ((["nope=1"], "no field 'nope'"), (["seed=1.5"], "expected an integer"),
                         (["planning.reference"], "expected section.field=VALUE")):
        assert main(["run", "--no-video", "--out", "/tmp/never-written", "--set", *bad]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and message in err[0]


def test_with_tracking_a_missed_pedestrian_stays_in_the_plan(tmp_path):
    """Detections missed half the time: raw, the planner forgets a pedestrian at the re-plans that missed
    them; tracked (perception.track), everyone seen once is handed on, coasted, at every later re-plan."""
    peds = [[[0.0, 6.0, 5.2], [10.0, 6.5, 5.2]], [[0.0, 8.0, 0.8], [10.0, 8.5, 0.8]]]
    logs = {}
    for track in (False, True):
        result = run(small_config(tmp_path, peds, planner="straight", time_limit=4.0, perception__miss_prob=0.5,
                                  perception__noise_std=0.05, perception__tracks__enabled=track,
                                  perception__tracks__coast_s=30.0))
        logs[track] = [set(entry["ids"]) for entry in result.perception]
    # a track is coasted once confirmed (detected twice; unconfirmed, it is there only when detected)
    counts, confirmed = {}, None
    for i, ids in enumerate(logs[True]):
        for pid in ids:
            counts[pid] = counts.get(pid, 0) + 1
        if len(counts) == 2 and min(counts.values()) >= 2:
            confirmed = i
            break
    assert confirmed is not None and confirmed + 3 < len(logs[True])
    assert all(len(ids) == 2 for ids in logs[True][confirmed:])
    assert any(len(ids) < 2 for ids in logs[False][confirmed:])
