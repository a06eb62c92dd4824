"""Rebuild tests/data/planning_fast_cases.npz (see tests/test_planning_fast.py) with the code on PYTHONPATH.

    ECAS_MJ_DATA=../shared/datasets/eth_ucy PYTHONPATH=<checkout at eefb9c6> python tests/make_planning_fast_cases.py
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
import test_planning_fast as t  # noqa: E402

import ecas_mj.planning.candidates as candidates  # noqa: E402
from ecas_mj.config import RunConfig, with_overrides  # noqa: E402
from ecas_mj.loop import run  # noqa: E402
from ecas_mj.planning.candidates import PlanningConfig  # noqa: E402
from ecas_mj.scenarios import benchmark_windows  # noqa: E402

RIDES = (("students003@70.4s", "oracle", 10), ("crowds_zara02@159.4s", "sr-lstm", 2), ("students003@36s", "sr-lstm", 2))
EVERY = 4  # every fourth re-plan of each ride


def record(window: str, predictor: str, per_scene: int) -> list[dict]:
    spec = next(w for w in benchmark_windows(per_scene=per_scene, seed=0) if w.label() == window)
    cases, pending = [], {}
    ride, choose = candidates.rideable_paths, candidates.choose_reference

    def ride_rec(paths, position, heading, curvature, config, speed):
        pending.update(paths=[np.array(p, float) for p in paths], position=np.array(position, float),
                       heading=float(heading), curvature=float(curvature), speed=float(speed), rideable=config)
        return ride(paths, position, heading, curvature, config, speed=speed)

    def choose_rec(paths, speed, prediction, config, start_speed, bounds):
        assert config == PlanningConfig().with_prediction_dt(0.4).reference and start_speed == pending["speed"]
        cases.append(dict(pending, ref_speed=float(speed), prediction=np.array(prediction, float),
                          bounds=np.array(bounds, float), reference=config))
        return choose(paths, speed, prediction, config, start_speed=start_speed, bounds=bounds)

    candidates.rideable_paths, candidates.choose_reference = ride_rec, choose_rec
    try:
        run(with_overrides(RunConfig(scenario=spec), {"prediction.model": predictor, "video.enabled": False}))
    finally:
        candidates.rideable_paths, candidates.choose_reference = ride, choose
    return cases[::EVERY]


def main() -> None:
    out = {}
    named = [(f"random{seed:03d}", t.random_case(seed), seed) for seed in range(t.N_RANDOM)]
    for window, predictor, per_scene in RIDES:
        named += [(f"{window}#{i:02d}", case, None) for i, case in enumerate(record(window, predictor, per_scene))]
    for name, case, seed in named:
        got = t.run_case(case)
        g = {k: np.asarray(v) for k, v in got.items() if k != "ridden"}
        ridden = [t.thin(p) for p in got["ridden"]]
        g["ridden"] = np.concatenate(ridden)
        g["ridden_lengths"] = np.array([len(p) for p in ridden])
        if seed is not None:
            g["seed"] = np.array(seed)
        else:
            g.update(in_paths=np.concatenate(case["paths"]), in_lengths=np.array([len(p) for p in case["paths"]]),
                     position=case["position"], heading=np.array(case["heading"]),
                     curvature=np.array(case["curvature"]), speed=np.array(case["speed"]),
                     ref_speed=np.array(case["ref_speed"]), prediction=case["prediction"], bounds=case["bounds"])
        out.update({f"{name}/{k}": v for k, v in g.items()})
    np.savez_compressed(t.CASES, **out)
    print(f"{len(named)} cases -> {t.CASES} ({t.CASES.stat().st_size / 1e3:.0f} kB)")


if __name__ == "__main__":
    main()
