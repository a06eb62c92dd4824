"""The compiled candidate preparation and timed speed plan give the plans of the code they replaced.

``tests/data/planning_fast_cases.npz`` holds what the numpy / pure-Python implementation (git eefb9c6)
produced: for real re-plans (their inputs stored, recorded in closed-loop rides: students003 with the
oracle, crowds_zara02 and students003 with SR-LSTM) and for seeded random ones (inputs rebuilt here by
``random_case``): the ridden candidates (``rideable_paths``, every tenth point), the chosen candidate (``choose_reference``),
its speed plan (t, s, v, a, cost, smallest clearance, forbidden) and its reference (xy, speed, t).
Rebuild with ``python tests/make_planning_fast_cases.py`` at that revision (``PYTHONPATH`` pointing at it).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from ecas_mj.planning.candidates import PlanningConfig
from ecas_mj.planning.reference import choose_reference
from ecas_mj.planning.rideable import RideableConfig, rideable_paths

CASES = Path(__file__).parent / "data" / "planning_fast_cases.npz"
N_RANDOM = 40


def random_case(seed: int) -> dict:
    """A re-plan's inputs drawn at random: candidate polylines from the scooter's position (straight,
    wavy, sharp, short, repeated), its pose and speed, pedestrians (none to many, some on the path,
    some standing), a drivable area, and now and then a speed-plan variant (standing pedestrians safe,
    every forbidden stage alike, no depth weight)."""
    rng = np.random.default_rng(seed)
    pos = rng.uniform(-2, 2, 2)
    heading = rng.uniform(-0.4, 0.4)
    paths = []
    for c in range(int(rng.integers(1, 12))):
        kind = rng.integers(0, 5)
        length = rng.uniform(0.1, 30.0) if kind == 0 else rng.uniform(3.0, 30.0)
        n = int(rng.integers(2, 80))
        u = np.linspace(0.0, length, n)
        lateral = rng.uniform(-3, 3) * np.sin(u / rng.uniform(2, 10)) if kind in (1, 2) else rng.uniform(-2, 2) * u / length
        if kind == 2:
            lateral = lateral + np.where(u > length / 2, rng.uniform(-3, 3), 0.0)
        p = pos + np.stack([u, lateral], axis=1) + np.array([0.0, -lateral[0]])
        if kind == 3 and len(paths):
            p = paths[-1] + rng.normal(0, 0.01, paths[-1].shape)  # a near-repeat
        if kind == 4:
            p = np.vstack([p[:1], p[:1], p])  # a repeated point
        paths.append(p)
    n_ped = int(rng.choice([0, 1, 3, 10, 40]))
    start = pos[:, None] + np.stack([rng.uniform(0, 25, n_ped), rng.uniform(-6, 6, n_ped)])
    vel = rng.normal(0, 1.0, (2, n_ped)) * (rng.uniform(size=n_ped) > 0.2)
    steps = (np.arange(1, 13) * 0.4)[None, :, None]
    prediction = (start.T[:, None, :] + steps * vel.T[:, None, :]).reshape(n_ped, 12, 2)
    bounds = None if rng.uniform() < 0.2 else np.array(
        [[pos[0] - 5, pos[1] - rng.uniform(2.5, 6)], [pos[0] + 40, pos[1] - rng.uniform(2.5, 6)],
         [pos[0] + 40, pos[1] + rng.uniform(2.5, 6)], [pos[0] - 5, pos[1] + rng.uniform(2.5, 6)]])
    ref = PlanningConfig().with_prediction_dt(0.4).reference
    variant = rng.integers(0, 6)
    sp = ref.speed_plan
    if variant == 1:
        sp = dataclasses.replace(sp, standing_is_safe=True)
    elif variant == 2:
        sp = dataclasses.replace(sp, forbidden_decay_s=1e9, forbidden_depth_weight=0.0)
    ref = dataclasses.replace(ref, speed_plan=sp)
    return {"paths": paths, "position": pos, "heading": float(heading), "curvature": float(rng.uniform(-0.3, 0.3)),
            "speed": float(rng.choice([0.0, rng.uniform(0, 1), rng.uniform(0, 5.5), 0.6, 3.0])),
            "ref_speed": float(rng.choice([3.0, rng.uniform(1.0, 5.5)])), "prediction": prediction, "bounds": bounds,
            "reference": ref, "rideable": RideableConfig()}


def thin(path: np.ndarray) -> np.ndarray:
    """Every tenth point of a ridden path and its last (what the stored cases keep of it)."""
    return np.vstack([path[::10], path[-1:]])


def run_case(case: dict) -> dict:
    """What the stored outputs hold, for one case."""
    ridden = rideable_paths(case["paths"], case["position"], case["heading"], case["curvature"], case["rideable"],
                            speed=case["speed"])
    ref, plan, chosen = choose_reference(ridden, case["ref_speed"], case["prediction"], case["reference"],
                                         start_speed=case["speed"], bounds=case["bounds"])
    return {"ridden": ridden, "chosen": chosen, "t": plan.t, "s": plan.s, "v": plan.v, "a": plan.a,
            "cost": plan.cost, "min_clearance": plan.min_clearance_m, "forbidden": plan.forbidden,
            "ref_xy": ref.xy, "ref_v": ref.speed, "ref_t": ref.t}


def stored_cases() -> list[tuple[str, dict, dict]]:
    """(name, inputs, expected outputs) of every stored case."""
    data = np.load(CASES, allow_pickle=False)
    names = sorted({k.split("/")[0] for k in data.files})
    out = []
    default_ref = PlanningConfig().with_prediction_dt(0.4).reference
    for name in names:
        g = {k.split("/", 1)[1]: data[k] for k in data.files if k.split("/")[0] == name}
        if name.startswith("random"):
            case = random_case(int(g["seed"]))
        else:
            paths = np.split(g["in_paths"], np.cumsum(g["in_lengths"])[:-1])
            case = {"paths": paths, "position": g["position"], "heading": float(g["heading"]),
                    "curvature": float(g["curvature"]), "speed": float(g["speed"]), "ref_speed": float(g["ref_speed"]),
                    "prediction": g["prediction"], "bounds": g["bounds"], "reference": default_ref,
                    "rideable": RideableConfig()}
        expected = {k: g[k] for k in ("chosen", "t", "s", "v", "a", "cost", "min_clearance", "forbidden", "ref_xy",
                                      "ref_v", "ref_t")}
        expected["ridden"] = np.split(g["ridden"], np.cumsum(g["ridden_lengths"])[:-1])
        out.append((name, case, expected))
    return out


@pytest.mark.skipif(not CASES.exists(), reason="no stored cases")
def test_plans_equal_those_of_the_replaced_code():
    cases = stored_cases()
    assert sum(name.startswith("random") for name, _, _ in cases) == N_RANDOM and len(cases) > N_RANDOM + 10
    worst = 0.0
    for name, case, expected in cases:
        got = run_case(case)
        assert len(got["ridden"]) == len(expected["ridden"]), name
        for a, b in zip(got["ridden"], expected["ridden"]):
            a = thin(a)
            assert a.shape == b.shape, name
            worst = max(worst, float(np.abs(a - b).max(initial=0.0)))
        assert got["chosen"] == int(expected["chosen"]), name
        assert got["forbidden"] == bool(expected["forbidden"]), name
        for key in ("t", "s", "v", "a", "ref_xy", "ref_v", "ref_t"):
            assert got[key].shape == expected[key].shape, (name, key)
            worst = max(worst, float(np.abs(got[key] - expected[key]).max(initial=0.0)))
        for key in ("cost", "min_clearance"):
            a, b = float(got[key]), float(expected[key])
            assert a == b or abs(a - b) <= 1e-9 * max(1.0, abs(b)), (name, key, a, b)
    assert worst <= 1e-9
