"""The kinodynamic search: rides straight when clear, goes round a standing person, waits for a crossing
stream and then goes, stays inside the area, rides only what the scooter can, is deterministic, keeps
its previous plan as a warm start, and its ride becomes a timed reference in the loop's planning stage."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from ecas_mj import geometry
from ecas_mj.planning.base import predicted_positions
from ecas_mj.planning.kinodynamic import G, KinodynamicConfig, KinodynamicPlanner, Ride, ride_reference
from ecas_mj.types import PEDESTRIAN_RADIUS, EgoState

DT = 0.4
STEPS = (np.arange(12) + 1) * DT
GOAL, AXIS = np.array([20.0, 0.0]), np.array([1.0, 0.0])
BOUNDS = np.array([[-2.0, -4.0], [30.0, -4.0], [30.0, 4.0], [-2.0, 4.0]])
NONE = np.zeros((0, 12, 2))
NARROW = np.array([[-2.0, -2.5], [30.0, -2.5], [30.0, 2.5], [-2.0, 2.5]])


def planner(config=None, bounds=BOUNDS):
    return KinodynamicPlanner(config or KinodynamicConfig(), GOAL, AXIS, bounds)


def standing(x, y):
    return np.tile(np.array([x, y], float), (1, 12, 1))


def walking(x0, y0, vx, vy):
    return np.stack([x0 + vx * STEPS, y0 + vy * STEPS], axis=-1)[None]


def centre_distance(ride, prediction):
    """Smallest distance from the rear axle and the footprint's front to any pedestrian at the same time."""
    peds = predicted_positions(prediction, ride.t, DT)  # (N, M, 2)
    best = np.inf
    for f in (0.0, 0.9):
        xy = np.column_stack([ride.x + f * np.cos(ride.yaw), ride.y + f * np.sin(ride.yaw)])
        best = min(best, float(np.hypot(*(peds - xy[None]).transpose(2, 0, 1)).min()))
    return best


STREAM_Y = 2.3 - 0.7 * np.arange(8)
STREAM = np.concatenate([walking(6.0, y, 0.0, 1.5) for y in STREAM_Y])


def before_line(ride):
    return ride.x < GOAL[0]


def test_clear_corridor_rides_straight_at_the_reference_speed():
    ride, info = planner().plan(np.zeros(2), 0.0, 3.0, 0.0, NONE, 3.0)
    np.testing.assert_allclose(ride.y, 0.0, atol=1e-9)
    np.testing.assert_allclose(ride.v, 3.0)
    assert not info["forbidden"] and info["clearance_m"] == math.inf
    from_rest, _ = planner().plan(np.zeros(2), 0.0, 0.0, 0.0, NONE, 3.0)
    assert from_rest.v[5] > 0 and from_rest.v[-1] > 2.5 and abs(from_rest.y).max() < 0.05


def test_goes_round_a_standing_person_without_stopping():
    pred = standing(7.0, 0.0)
    ride, info = planner().plan(np.zeros(2), 0.0, 3.0, 0.0, pred, 3.0)
    assert centre_distance(ride, pred) > 0.36 + PEDESTRIAN_RADIUS + 0.2  # body to body beyond the hard clearance
    assert ride.x[-1] > 15.0  # and on at speed
    assert ride.v.min() > 1.5
    assert abs(ride.y).max() > 0.8


def test_waits_for_a_crossing_stream_and_then_goes():
    # a stream crossing a narrow street 3 m ahead, walking +y at 1.5 m/s, one every 0.7 m across the whole
    # street: no way round it nor through it until its tail has passed
    ride, info = planner(bounds=NARROW).plan(np.array([3.0, 0.0]), 0.0, 2.0, 0.0, STREAM, 3.0)
    assert info["clearance_m"] > 0.2 and not info["forbidden"]
    assert centre_distance(ride, STREAM) > 0.36 + PEDESTRIAN_RADIUS + 0.2
    front = ride.x + 0.9 * np.cos(ride.yaw)
    k = int(np.argmax(front > 6.0 - 0.36 - PEDESTRIAN_RADIUS))  # the footprint reaches the stream's line
    tail = STREAM_Y.min() + 1.5 * ride.t[k]
    assert tail > ride.y[k] + 0.5  # once the tail has passed
    assert ride.v.min() < 0.5  # it slows right down for it ...
    assert ride.x[-1] > 10.0  # ... and then goes


def test_never_plans_outside_the_bounds():
    # a narrow street with a person standing in the middle: the way round is close to the kerb
    bounds = np.array([[-2.0, -1.8], [30.0, -1.8], [30.0, 1.8], [-2.0, 1.8]])
    cfg = KinodynamicConfig()
    normals, offsets = geometry.halfplanes(geometry.convex_polygon(bounds))
    for pred in (standing(7.0, 0.0), standing(7.0, 0.9), np.concatenate([standing(7.0, -1.0), standing(9.0, 1.0)])):
        ride, _ = planner(cfg, bounds).plan(np.zeros(2), 0.0, 3.0, 0.0, pred, 3.0)
        live = before_line(ride)
        for f in cfg.wheel_points_m:
            xy = np.column_stack([ride.x + f * np.cos(ride.yaw), ride.y + f * np.sin(ride.yaw)])[live]
            assert geometry.edge_distances(xy, normals, offsets).min() >= cfg.edge_hard_m - 1e-9


@pytest.mark.parametrize("case", ["clear", "standing", "crossing", "from-rest-turning"])
def test_rides_only_what_the_scooter_can(case):
    cfg = KinodynamicConfig()
    pred = {"clear": NONE, "standing": standing(5.0, 0.3), "crossing": walking(7.0, -4.0, 0.0, 1.3),
            "from-rest-turning": np.concatenate([standing(3.0, 0.0), standing(3.0, -1.0)])}[case]
    v0 = 0.0 if case == "from-rest-turning" else 3.5
    ride, _ = planner(cfg).plan(np.zeros(2), 0.2, v0, 0.1, pred, 4.0)
    h = cfg.substep_s
    v, k, a = ride.v, ride.kappa, ride.a
    assert (v >= -1e-12).all() and v.max() <= 4.0 + 1e-9
    assert np.abs(k).max() <= cfg.max_curvature + 1e-9
    assert (v ** 2 * np.abs(k)).max() <= cfg.lateral_accel_mps2 + 1e-9
    dk = np.abs(np.diff(k)) / h
    q_max = np.minimum(cfg.curvature_rate_max, np.maximum(cfg.curvature_rate_per_m * v[:-1], cfg.curvature_rate_rest_mps))
    assert (dk <= q_max + 1e-9).all()
    assert (v[:-1] ** 2 * dk <= cfg.lateral_jerk_mps3 + 1e-9).all()  # the lean follows at a finite rate
    leaning = v[:-1] ** 2 * np.abs(k[:-1]) > G * math.tan(cfg.lean_brake_rad)
    assert (a[leaning] >= -cfg.lean_brake_mps2 - 1e-9).all()
    assert (a[v[:-1] < cfg.pushoff_speed_mps] <= cfg.pushoff_accel_mps2 + 1e-9).all()
    assert a.min() >= min(cfg.accelerations_mps2) - 1e-9 and a.max() <= max(cfg.accelerations_mps2) + 1e-9
    # the positions are the integral of the speed along the heading
    step = np.hypot(np.diff(ride.x), np.diff(ride.y))
    np.testing.assert_allclose(step, 0.5 * (v[1:] + v[:-1]) * h, atol=1e-6)


def test_deterministic():
    pred = np.concatenate([walking(6.0, -3.0, 0.0, 1.0), standing(10.0, 1.0)])
    a, _ = planner().plan(np.zeros(2), 0.0, 2.5, 0.0, pred, 3.0)
    b, _ = planner().plan(np.zeros(2), 0.0, 2.5, 0.0, pred, 3.0)
    np.testing.assert_array_equal(a.controls, b.controls)
    np.testing.assert_array_equal(a.x, b.x)


def test_the_previous_plan_is_kept_as_a_warm_start():
    pred = walking(8.0, -3.0, 0.0, 1.0)
    p = planner(dataclasses.replace(KinodynamicConfig(), beam=1))  # a beam of one: the warm lineage is all it keeps
    first, _ = p.plan(np.zeros(2), 0.0, 3.0, 0.0, pred, 3.0, t=0.0)
    i = p.S  # one stage later, from where the plan put the scooter
    moved = predicted_positions(pred, STEPS + DT, DT)  # the same pedestrian, predicted from 0.4 s later
    second, _ = p.plan(np.array([first.x[i], first.y[i]]), first.yaw[i], first.v[i], first.kappa[i], moved, 3.0, t=0.4)
    np.testing.assert_array_equal(second.controls[:-1], first.controls[1:])
    np.testing.assert_allclose(second.x[:-p.S], first.x[i:], atol=1e-9)


def test_the_ride_is_a_timed_reference_with_its_waits():
    ride, _ = planner(bounds=NARROW).plan(np.zeros(2), 0.0, 1.0, 0.0, STREAM, 3.0)
    ref = ride_reference(ride, 0.25, 3.0)
    assert (np.diff(ref.t) > 0).all() and (np.diff(ref.s) >= 0).all()
    assert ref.xy[0] == pytest.approx([0.0, 0.0]) and ref.t[0] == 0.0
    # where the ride is at any time of the horizon, the reference is (within a spacing)
    for k in range(ride.t.size):
        x, y = (np.interp(ride.t[k], ref.t, ref.xy[:, c]) for c in (0, 1))
        assert np.hypot(x - ride.x[k], y - ride.y[k]) < 0.05
    if (ride.v[1:] < 1e-6).any():  # a wait: two points at one place, the time jumping between them
        gap = np.argmax(np.diff(ref.t))
        assert ref.s[gap + 1] - ref.s[gap] < 0.01 and ref.speed[gap] < 1e-6
    assert ref.s[-1] == pytest.approx(np.hypot(np.diff(ride.x), np.diff(ride.y)).sum() + 3.0, abs=0.05)


def test_a_ride_that_ends_at_rest_waits_to_the_end_of_its_horizon():
    # braking from 2 m/s at 1 m/s^2 to rest at 2 s, then at rest to the horizon's end at 6 s
    t = np.arange(61) * 0.1
    v = np.maximum(2.0 - t, 0.0)
    x = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * 0.1)])
    zero = np.zeros(61)
    ride = Ride(t=t, x=x, y=zero, yaw=zero, v=v, kappa=zero, a=-1.0 * (v[:-1] > 0), controls=np.zeros(15, dtype=np.int64))
    ref = ride_reference(ride, 0.25, 3.0)
    rest = ref.s <= x[-1] + 0.01
    assert ref.t[rest][-1] == pytest.approx(6.0, abs=1e-3)  # not pulled on before the horizon ends
    assert ref.speed[rest][-2:].max() == 0.0 and (np.diff(ref.t) > 0).all()
    assert ref.s[-1] == pytest.approx(x[-1] + 0.002 + 3.0)


def test_the_planning_stage_rides_the_search():
    from ecas_mj.planning.candidates import PlanningConfig, PlanningStage

    stage = PlanningStage(PlanningConfig(planner="kinodynamic"), np.zeros(2), np.array([12.0, 0.0]), BOUNDS, 3.0)
    ego = EgoState(t=1.0, x=0.0, y=0.0, yaw=0.0, speed=3.0)
    plans = [stage.step(ego, standing(7.0, 0.0), 1.0, np.random.default_rng(seed)) for seed in (0, 1)]
    assert plans[0].kind == "kinodynamic" and plans[0].speed_plan is None
    assert plans[0].reference.start_time == 1.0  # followed by the clock
    np.testing.assert_array_equal(plans[0].reference.xy, plans[1].reference.xy)  # no randomness
    assert not plans[0].result.info["forbidden"] and plans[0].result.reached_goal


KERB_CORNER = Path(__file__).parent / "data" / "kerb_corner_plan.npz"
# one re-plan of a closed-loop ride (students003 at 148.3 s, pedestrians reacting (ORCA), SR-LSTM, issue #22):
# the scooter at 1.2 m/s heading for the area's far kerb 2.5 m ahead, the finish line off to the left, the
# pedestrians (SR-LSTM's prediction, those within 6 m) predicted to walk into it wherever it stops. The
# search chose the one ride clear of them: it turned through the kerb (a wheel 0.75 m past it), ridden
# into the kerb at 1.6 m/s, and the scooter fell with nobody touched


def test_a_ride_through_the_kerb_costs_more_than_a_conflict_at_rest():
    with np.load(KERB_CORNER) as d:
        case = {k: d[k] for k in d.files}
    cfg = KinodynamicConfig()
    ride, info = KinodynamicPlanner(cfg, case["goal"], case["axis"], case["area"]).plan(
        case["position"], float(case["yaw"]), float(case["speed"]), float(case["curvature"]), case["prediction"],
        float(case["v_ref"]))
    normals, offsets = geometry.halfplanes(geometry.convex_polygon(case["area"]))
    gx, gy = case["goal"]
    live = (gx - ride.x) * case["axis"][0] + (gy - ride.y) * case["axis"][1] > 0.0  # before the finish line
    for f in cfg.wheel_points_m:
        xy = np.column_stack([ride.x + f * np.cos(ride.yaw), ride.y + f * np.sin(ride.yaw)])[live]
        assert geometry.edge_distances(xy, normals, offsets).min() > 0.0  # every wheel short of the kerb
    assert info["forbidden"]  # ... at the price of a predicted conflict (the pedestrians would walk into it)


def test_the_cost_to_go_knows_a_scooter_cannot_turn_on_the_spot():
    """The field of shortest forward rides to the line: along the axis about the distance left; facing a kerb
    short of where the line meets it, none (students003@172.2s reacting stopped there until its time ran out)."""
    bounds = np.array([[0.6, 1.1], [14.7, 1.1], [14.7, 13.0], [0.6, 13.0]])
    goal, start = np.array([10.2, 11.1]), np.array([5.4, 3.1])
    p = KinodynamicPlanner(KinodynamicConfig(), goal, goal - start, bounds)

    def ride(x, y, yaw):
        i, j = (int((v - o) / p.grid[2]) for v, o in ((x, p.grid[0]), (y, p.grid[1])))
        return p.field[i, j, int(round(yaw / (2 * math.pi / p.field.shape[2]))) % p.field.shape[2]]

    axis = math.atan2(*(goal - start)[::-1])
    assert abs(ride(*start, axis) - float(np.hypot(*(goal - start)))) < 1.0
    assert ride(5.8, 11.7, math.pi / 2) == math.inf  # facing the top kerb, 1.7 m short of the line
    assert ride(5.8, 9.0, 0.5) < ride(5.8, 9.0, math.pi / 2) < math.inf  # turned towards the line: shorter


def documented_cost(p: KinodynamicPlanner, ride: Ride, prediction: np.ndarray, v_top: float) -> float:
    """The cost of ``ride`` as the module docstring writes it, summed plainly over every pedestrian and substep (no
    shortlist, no early exit): what the search's pruned sums must equal."""
    from ecas_mj.planning.kinodynamic import _cost_to_go, _q_max

    c, h = p.config, p.config.substep_s
    lim = p.limits(v_top)
    peds = predicted_positions(prediction, ride.t, c.prediction_dt_s) if len(prediction) else np.zeros((0, ride.t.size, 2))
    disc_x, disc_h = np.array(c.disc_x_m), np.array(c.disc_lean_height_m)

    def edge(px, py):
        return float(np.min(p.offsets - p.normals @ np.array([px, py])))

    g, done = 0.0, False
    for m in range(1, ride.t.size):
        x, y, yaw, v, k, t = ride.x[m], ride.y[m], ride.yaw[m], ride.v[m], ride.kappa[m], ride.t[m]
        r = (p.goal - [x, y]) @ p.axis
        if done:
            continue
        if r <= 0:  # over the line: the ride is over if both wheels are inside the area by edge_line_hard_m
            if min(edge(x + w * math.cos(yaw), y + w * math.sin(yaw)) for w in c.wheel_points_m) >= c.edge_line_hard_m:
                done = True
                continue
            r = 0.0
        qf = p.Q[ride.controls[(m - 1) // p.S] % p.Q.size]
        a = ride.a[m - 1]
        g += h * (c.w_time + c.w_progress * r + c.w_accel * a ** 2 + c.w_curvature_rate * (qf * _q_max(v, lim)) ** 2
                  + c.w_lateral * (v * v * k) ** 2)
        g += h * c.w_crawl * (1e-6 < v < c.crawl_speed_mps)
        wheels = [(x + w * math.cos(yaw), y + w * math.sin(yaw)) for w in c.wheel_points_m]
        e_w = min(edge(*q) for q in wheels)
        short = any(edge(*q) < (c.edge_line_hard_m if (p.goal - q) @ p.axis < 0 else c.edge_hard_m) for q in wheels)
        g += h * c.w_edge * max(0.0, c.edge_soft_m - e_w) ** 2
        g += h * c.collision_cost * (1 + c.forbidden_depth_weight * max(c.edge_hard_m - e_w, 0) / c.edge_hard_m) * short
        footing = v < c.foot_speed_mps
        if footing:
            feet = [(x + c.foot_x_m * math.cos(yaw) - s * c.foot_y_m * math.sin(yaw),
                     y + c.foot_x_m * math.sin(yaw) + s * c.foot_y_m * math.cos(yaw)) for s in (-1, 1)]
            g += h * c.collision_cost * (min(edge(*q) for q in feet) < c.foot_edge_hard_m)
        shift = math.sin(math.atan(v * v * k / G))
        hard = c.hard_clearance_m + c.hard_growth_mps * t
        soft = hard + c.soft_clearance_m + c.error_growth_mps * t
        for n in range(peds.shape[0]):
            dx, dy = peds[n, m] - [x, y]
            fx, fy = math.cos(yaw) * dx + math.sin(yaw) * dy, -math.sin(yaw) * dx + math.cos(yaw) * dy
            d = min(np.hypot(fx - disc_x, fy - disc_h * shift)) - c.disc_radius_m
            if footing:
                d = min(d, math.hypot(fx - c.foot_x_m, abs(fy) - c.foot_y_m) - c.foot_radius_m)
            d -= PEDESTRIAN_RADIUS
            if d < soft:
                g += h * c.w_clear * ((soft - d) / (soft - hard)) ** 2
            if d < hard:
                g += h * c.collision_cost * math.exp(-t / c.forbidden_decay_s) * (1 + c.forbidden_depth_weight * (hard - d) / hard)
    return g + _cost_to_go(ride.x[-1], ride.y[-1], ride.yaw[-1], ride.v[-1], done, p.goal[0], p.goal[1], p.axis[0],
                           p.axis[1], max(v_top, 0.5), c.accel_ref_mps2, c.w_progress, c.w_time, c.corner_cost, p.field,
                           p.grid)


@pytest.mark.parametrize("case", ["stream", "crowd", "far", "none"])
def test_the_search_sums_the_documented_cost_of_its_ride(case):
    """The pedestrians' shortlist and early exits change no sum: the ride's cost as the search reports it is the
    documented cost of that ride over every pedestrian (here with people close, in the soft band, far off)."""
    rng = np.random.default_rng(3)
    preds = {"stream": STREAM,
             "crowd": np.concatenate([walking(*rng.uniform([2, -2.3, -1.2, -1.2], [16, 2.3, 1.2, 1.2])) for _ in range(25)]),
             "far": np.concatenate([walking(5.0 * i, 40.0, 1.0, 0.0) for i in range(6)]),
             "none": NONE}
    pred = preds[case]
    p = planner(bounds=NARROW)
    ride, info = p.plan(np.array([0.0, -0.5]), 0.1, 1.2, 0.05, pred, 3.0)
    assert info["cost"] == pytest.approx(documented_cost(p, ride, pred, 3.0), rel=1e-9, abs=1e-9)
    if case in ("far", "none"):
        assert info["clearance_m"] == np.inf


def test_past_the_line_the_ride_goes_straight_on():
    """Once across the finish line nothing costs any more: the ride's remaining stages are straight on at its speed."""
    pred = standing(17.0, -1.2)  # someone to go round just before the line
    p = planner()
    ride, _ = p.plan(np.array([12.0, 0.0]), 0.0, 3.0, 0.0, pred, 3.0)
    crossed = int(np.argmax(ride.x >= GOAL[0]))
    assert 0 < crossed < ride.t.size - 2 * p.S
    after = ride.controls[(crossed - 1) // p.S + 1:]
    assert after.size and np.all(after == p.stay)
    np.testing.assert_allclose(np.diff(ride.v[(crossed // p.S + 1) * p.S:]), 0.0, atol=1e-12)


LINE_AT_KERB = Path(__file__).parent / "data" / "line_at_kerb_plan.npz"


def test_a_ride_is_over_at_the_line_only_with_its_wheels_inside_the_area():
    """A diagonal window of students003 (wide family, window seed 1, 10.3 s, 7.2 s in; the re-plan's inputs saved):
    its finish line meets the area's top edge at a slant, and with walkers all round, the ride that crossed the line
    with the rear axle, the front wheel 0.6 m through the kerb (where nothing cost any more), was the cheapest: on the
    MuJoCo scooter the kerb stopped the front wheel short of the line, and the scooter fell against it. A ride is
    over only with both wheels inside the area: every wheel stays inside until then."""
    with np.load(LINE_AT_KERB) as d:
        case = {k: d[k] for k in d.files}
    cfg = KinodynamicConfig()
    p = KinodynamicPlanner(cfg, case["goal"], case["axis"], case["area"])
    ride, info = p.plan(case["position"], float(case["yaw"]), float(case["speed"]), float(case["curvature"]),
                        case["prediction"], float(case["v_ref"]))
    wheels = np.min([geometry.edge_distances(np.column_stack([ride.x + f * np.cos(ride.yaw), ride.y + f * np.sin(ride.yaw)]),
                                             p.normals, p.offsets).min(axis=1) for f in cfg.wheel_points_m], axis=0)
    r = (case["goal"][0] - ride.x) * case["axis"][0] + (case["goal"][1] - ride.y) * case["axis"][1]
    over = (r <= 0.0) & (wheels >= cfg.edge_line_hard_m)
    end = int(np.argmax(over)) if over.any() else ride.t.size - 1
    assert wheels[:end + 1].min() >= 0.0  # no wheel in the kerb before the ride is over
