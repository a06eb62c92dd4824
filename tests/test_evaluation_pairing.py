"""Two benchmark runs paired ride by ride (evaluation.pair_runs / format_pairing, benchmarks/compare_runs.py)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from ecas_mj.evaluation import config_key, format_pairing, pair_runs

ROOT = Path(__file__).resolve().parents[1]


def ride(scenario, success, outcome="goal", planner="temporal", predictor="sr-lstm", speed_mode="timed", seed=0,
         closest=0.5):
    return {"planner": planner, "predictor": predictor, "controller": "mpc", "speed_mode": speed_mode, "seed": seed,
            "scenario": scenario, "success": success, "collision": outcome == "fallen", "outcome": outcome,
            "n_collisions": int(outcome == "fallen"), "min_distance_m": closest}


def test_rides_pair_by_configuration_scenario_and_seed():
    base = [ride("a@1s", True), ride("b@2s", False, "fallen"), ride("c@3s", True), ride("d@4s", True),
            ride("a@1s", False, "fallen", predictor="oracle"), {"scenario": "e@5s", "error": "boom"}]
    new = [ride("a@1s", False, "fallen"), ride("b@2s", True), ride("c@3s", True), ride("x@9s", True),
           ride("a@1s", True, predictor="oracle"), ride("a@1s", True, speed_mode="constant")]
    pairs = pair_runs(base, new)
    p = pairs["temporal+sr-lstm+mpc"]
    assert p["paired"] == 3 and p["base_successes"] == 2 and p["new_successes"] == 2
    assert p["won"] == ["b@2s"] and p["lost"] == ["a@1s"]  # the same count, two rides flipped
    assert (p["base_collisions"], p["new_collisions"], p["base_falls"], p["new_falls"]) == (1, 1, 1, 1)
    assert (p["only_base"], p["only_new"]) == (1, 1)  # d@4s and x@9s
    assert pairs["temporal+oracle+mpc"]["won"] == ["a@1s"]
    constant = pairs["temporal+sr-lstm+mpc+constant"]  # another speed mode: another configuration, unpaired
    assert (constant["paired"], constant["only_base"], constant["only_new"]) == (0, 0, 1)
    assert config_key(ride("a", True, speed_mode="proximity")) == "temporal+sr-lstm+mpc+proximity"
    table = format_pairing(pairs, "before", "after")
    assert p["identical"] == 1 and p["differ"] == ["a@1s", "b@2s"]  # c@3s rode the same ride
    assert "| temporal+sr-lstm+mpc | 3 | 1 | 2 -> 2 | 1 | 1 | 1 -> 1 | 1 -> 1 | 1 / 1 |" in table
    assert "not identical (outcome, contacts or closest approach) a@1s, b@2s" in table
    # the same outcome but another closest approach is not the same ride
    moved = pair_runs([ride("a@1s", True)], [ride("a@1s", True, closest=0.51)])["temporal+sr-lstm+mpc"]
    assert moved["identical"] == 0 and moved["differ"] == ["a@1s"] and not moved["won"] and not moved["lost"]
    assert "temporal+sr-lstm+mpc: won b@2s; lost a@1s" in table
    # a different seed is a different ride
    assert pair_runs([ride("a@1s", True)], [ride("a@1s", True, seed=1)])["temporal+sr-lstm+mpc"]["paired"] == 0


def test_compare_runs_script_prints_the_pairing_and_refuses_other_files(tmp_path):
    base, new, bad = tmp_path / "base.json", tmp_path / "new.json", tmp_path / "bad.json"
    base.write_text(json.dumps({"runs": [ride("a@1s", True), ride("b@2s", False, "fallen")]}))
    new.write_text(json.dumps({"runs": [ride("a@1s", True), ride("b@2s", True)]}))
    bad.write_text(json.dumps({"summary": {}}))
    script = str(ROOT / "benchmarks" / "compare_runs.py")
    out = subprocess.run([sys.executable, script, str(base), str(new)], capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    assert "| temporal+sr-lstm+mpc | 2 | 1 | 1 -> 2 | 1 | 0 |" in out.stdout and "won b@2s; lost -" in out.stdout
    refused = subprocess.run([sys.executable, script, str(base), str(bad)], capture_output=True, text=True, cwd=ROOT)
    assert refused.returncode != 0 and "no 'runs' list" in refused.stderr
