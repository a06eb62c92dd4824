"""The closed loop on small embedded scenarios: it runs headless and its metrics agree with its records."""

from __future__ import annotations

import csv
import dataclasses
import json

import numpy as np
import pytest

from ecas_mj.config import RunConfig, VideoConfig, from_dict, to_dict, with_overrides
from ecas_mj.loop import Perception, run
from ecas_mj.scenarios import ScenarioSpec, build_setup
from ecas_mj.sim.constants import WHEELBASE


def write_scenario(tmp_path, pedestrians, start=(1.0, 3.0), goal=(11.0, 3.0), speed=2.5):
    path = tmp_path / "small.json"
    path.write_text(json.dumps({"name": "small", "bounds": {"x": [0.0, 12.0], "y": [0.0, 6.0]},
                                "start": list(start), "goal": list(goal), "speed": speed,
                                "pedestrians": pedestrians}))
    return str(path)


def small_config(tmp_path, pedestrians, **kw) -> RunConfig:
    spec = ScenarioSpec(name=None, file=write_scenario(tmp_path, pedestrians), start_speed=kw.pop("start_speed", None))
    return RunConfig(scenario=spec, predictor=kw.pop("predictor", "cv"), planner=kw.pop("planner", "temporal"),
                     video=VideoConfig(enabled=False), time_limit=kw.pop("time_limit", 12.0), **kw)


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
    cfg = with_overrides(cfg, {"yielding.enabled": True, "yielding.gap_m": 0.6})
    assert from_dict(to_dict(cfg)) == cfg and cfg.yielding.gap_m == 0.6
    result = run(cfg)
    m = result.metrics
    assert m["pedestrians_stepped_aside"] == 1 and m["pedestrians_waited"] <= 1 and m["pedestrian_delay_s"] >= 0.0
    assert m["n_collisions"] == 0 and m["min_distance_m"] > 0.5
    # they have stepped off their line (y = 3) and are no further on than the recording (x = 9 - 1.25 t)
    _, xy = result.setup.crowd.observe(3.4)
    assert abs(xy[0, 1] - 3.0) > 0.3 and xy[0, 0] >= 9.0 - 1.25 * 3.4 - 1e-9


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


def test_perception_history_steps_the_data_rate_when_replanning_faster():
    p = Perception(every=2)  # re-planning every 0.2 s, history at the data's 0.4 s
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
    cfg = with_overrides(RunConfig(), {"rates.control_dt": 0.1, "planner": "paper"})
    assert cfg.rates.control_dt == 0.1 and cfg.planner == "paper"
    assert from_dict(to_dict(cfg)) == cfg
    with pytest.raises(ValueError, match="no field"):
        with_overrides(cfg, {"rates.nope": 1})


def test_walk_in_ends_on_the_first_annotation():
    from ecas_mj.data import SceneTracks
    from ecas_mj.sim.crowd import ReplayCrowd
    from ecas_mj.sim.replay import PedestrianReplay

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
    from ecas_mj.data import SceneTracks
    from ecas_mj.sim.crowd import ReplayCrowd
    from ecas_mj.sim.replay import PedestrianReplay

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
    from ecas_mj.data import SceneTracks
    from ecas_mj.sim.crowd import ReplayCrowd
    from ecas_mj.sim.replay import PedestrianReplay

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


def test_goal_line_or_point():
    from ecas_mj.loop import _at_goal
    from ecas_mj.types import EgoState

    goal, axis = np.array([10.0, 0.0]), np.array([1.0, 0.0])  # start at the origin
    beside = EgoState(t=0.0, x=10.1, y=2.5, yaw=0.0, speed=3.0)
    assert _at_goal(beside, goal, axis, RunConfig(goal_mode="line"))
    assert not _at_goal(beside, goal, axis, RunConfig(goal_mode="point"))
    short = EgoState(t=0.0, x=8.5, y=2.5, yaw=0.0, speed=3.0)
    assert not _at_goal(short, goal, axis, RunConfig(goal_mode="line"))
    assert _at_goal(EgoState(t=0.0, x=9.3, y=0.2, yaw=0.0, speed=3.0), goal, axis, RunConfig(goal_mode="point"))


def test_tracker_and_speed_plan_overrides_reach_their_configs():
    from ecas_mj.loop import _tracker_config

    cfg = RunConfig(tracker_overrides=(("w_speed", 20.0),), speed_plan_overrides=(("w_crawl", 5.0),))
    back = from_dict(to_dict(cfg))
    mpc = _tracker_config(back)
    assert mpc.w_speed == 20.0 and mpc.timeout_clock == "none"
    pp = _tracker_config(RunConfig(controller="pure-pursuit", tracker_overrides=(("lookahead_time", 1.0),)))
    assert pp.lookahead_time == 1.0
    with pytest.raises(TypeError):
        _tracker_config(RunConfig(tracker_overrides=(("no_such_weight", 1.0),)))


def test_run_cli_set_applies_fields_and_names_bad_ones():
    """`ecas-mj run --set` takes RunConfig fields (dotted for a section's) as Python literals and
    refuses an unknown field or a value that is not a literal with one clear line."""
    from ecas_mj.loop_cli import _with_set

    cfg = _with_set(RunConfig(), ["keep_clear_weight=0", "rates.replan_dt=0.2", "predictor='cv'"])
    assert cfg.keep_clear_weight == 0 and cfg.rates.replan_dt == 0.2 and cfg.predictor == "cv"
    with pytest.raises(SystemExit, match="no field 'nope'"):
        _with_set(RunConfig(), ["nope=1"])
    with pytest.raises(SystemExit, match="not a Python literal"):
        _with_set(RunConfig(), ["predictor=cv"])
    with pytest.raises(SystemExit, match="expected FIELD=VALUE"):
        _with_set(RunConfig(), ["keep_clear_weight"])


def test_the_loop_hands_the_mpc_the_pedestrians_it_keeps_clear_of(tmp_path, monkeypatch):
    """With the keep-clear term on the MPC is built with it and is given the latest perception and
    prediction at every re-plan; with it off (the default) the problem has no such terms."""
    from ecas_mj.control.mpc import MPCController
    from ecas_mj.loop import _tracker_config

    calls = []
    original = MPCController.set_pedestrians

    def record(self, present, prediction, t, dt):
        calls.append((t, np.asarray(present).shape, np.asarray(prediction).shape, dt, self.config.w_pedestrian))
        original(self, present, prediction, t, dt)

    monkeypatch.setattr(MPCController, "set_pedestrians", record)
    run(small_config(tmp_path, [[[0.0, 8.0, 5.0], [6.0, 8.0, 5.5]]], time_limit=1.3, keep_clear_weight=3000.0))
    assert [round(c[0], 6) for c in calls] == [0.0, 0.4, 0.8, 1.2]  # every re-plan
    assert all(c[1] == (1, 2) and c[2] == (1, 12, 2) and c[3] == 0.4 and c[4] > 0 for c in calls)

    on, off = _tracker_config(RunConfig(keep_clear_weight=3000.0)), _tracker_config(RunConfig())
    assert on.w_pedestrian == 3000.0 and on.pedestrian_slots == RunConfig().keep_clear_slots
    assert off.w_pedestrian == 0.0
    overridden = _tracker_config(RunConfig(tracker_overrides=(("w_pedestrian", 5.0),)))
    assert overridden.w_pedestrian == 5.0  # an explicit tracker override wins


def test_a_stop_of_the_timed_plan_is_held_below_the_hold_speed():
    """The plan brakes to rest within 0.5 s and waits 1 s; a tracker asking to roll on is overruled
    (brake to rest at 2 m/s^2, target speed 0) only while the plan, 0.25 s ahead, is at rest and the
    scooter is slower than the hold speed; before the stop, after the wait, at speed, and where the
    plan is forbidden (no candidate kept clear) it is not."""
    from ecas_mj.loop import HOLD_DECEL, _hold_stop
    from ecas_mj.planning.speed import SpeedPlan
    from ecas_mj.types import Command, EgoState

    t = np.arange(9) * 0.25
    v = np.array([1.0, 0.5, 0.0, 0.0, 0.0, 0.0, 0.5, 1.0, 1.5])
    plan = SpeedPlan(t=t, s=np.zeros(9), v=v, a=np.diff(v) / 0.25, min_clearance_m=2.0, forbidden=False, cost=0.0)
    ask = Command(accel=0.4, steer=0.1)
    made = 10.0

    def held(at, speed):
        out = _hold_stop(ask, EgoState(t=at, x=0.0, y=0.0, yaw=0.0, speed=speed), (made, plan), at, 1.5)
        return out != ask

    assert not held(made, 0.8)  # 0.25 s ahead the plan still rolls at 0.5 m/s
    assert held(made + 0.25, 0.8) and held(made + 1.0, 0.2)  # at rest 0.25 s ahead: held
    out = _hold_stop(ask, EgoState(t=made + 0.5, x=0.0, y=0.0, yaw=0.0, speed=0.6), (made, plan), made + 0.5, 1.5)
    assert out.accel == -HOLD_DECEL and out.speed == 0.0 and out.steer == ask.steer  # the steering is the tracker's
    assert not held(made + 1.25, 0.1)  # the plan moves off 0.25 s later: so does the scooter
    assert not held(made + 0.5, 2.0)  # faster than the hold speed: the tracker brakes
    assert not held(made + 2.5, 0.1)  # past the plan's horizon: the next plan decides
    trapped = dataclasses.replace(plan, forbidden=True)  # no plan kept clear: its stop is not held
    assert _hold_stop(ask, EgoState(t=made + 0.5, x=0.0, y=0.0, yaw=0.0, speed=0.6), (made, trapped), made + 0.5, 1.5) == ask


def test_a_constant_velocity_hypothesis_is_planned_against_beside_the_predictor(tmp_path):
    """With ``cv_hypothesis`` every perceived pedestrian is predicted twice, SR-LSTM's rows first and
    then constant velocity's from the same history, and the run still completes consistently."""
    from ecas_mj.prediction.constant_velocity import ConstantVelocity

    peds = [[[0.0, 9.0, 3.3], [6.0, 1.0, 3.3]], [[0.0, 8.0, 5.5], [6.0, 8.0, 0.5]]]
    result = run(small_config(tmp_path, peds, predictor="sr-lstm", cv_hypothesis=True, time_limit=6.0))
    logged = [e for e in result.perception if len(e["ids"])]
    assert logged
    for entry in logged:
        n = len(entry["ids"])
        assert entry["prediction"].shape == (2 * n, 12, 2)
        np.testing.assert_allclose(entry["prediction"][n:], ConstantVelocity().predict(entry["history"]))
    assert result.metrics["n_collisions"] == len(result.metrics["collisions"])
    plain = run(small_config(tmp_path, peds, predictor="sr-lstm", time_limit=6.0))
    assert all(e["prediction"].shape[0] == len(e["ids"]) for e in plain.perception)


def test_the_space_time_candidate_is_offered_and_logged(tmp_path):
    """With ``spacetime_candidate`` the joint (s, l, v) search adds a candidate; every re-plan logs the
    kind of candidate it took, and without the option none is the joint search's."""
    peds = [[[0.0, 9.0, 3.3], [6.0, 1.0, 3.3]], [[0.0, 8.0, 5.5], [6.0, 8.0, 0.5]]]
    kinds = {"planner", "previous", "lane", "spacetime"}
    result = run(small_config(tmp_path, peds, spacetime_candidate=True, time_limit=6.0))
    assert result.perception and all(e["candidate"] in kinds for e in result.perception)
    assert result.metrics["n_collisions"] == len(result.metrics["collisions"])
    plain = run(small_config(tmp_path, peds, time_limit=6.0))
    assert all(e["candidate"] in kinds - {"spacetime"} for e in plain.perception)


def test_with_tracking_a_missed_pedestrian_stays_in_the_plan(tmp_path):
    """Detections missed half the time: raw, the planner forgets a pedestrian at the re-plans that missed
    them; tracked (perception.track), everyone seen once is handed on, coasted, at every later re-plan."""
    from ecas_mj.config import PerceptionConfig

    peds = [[[0.0, 6.0, 5.2], [10.0, 6.5, 5.2]], [[0.0, 8.0, 0.8], [10.0, 8.5, 0.8]]]
    logs = {}
    for track in (False, True):
        perception = PerceptionConfig(miss_prob=0.5, noise_std=0.05, track=track, track_coast_s=30.0)
        result = run(small_config(tmp_path, peds, planner="straight", perception=perception, time_limit=4.0))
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
