"""Batches of runs: results streamed to a JSON-lines file as rides finish, a rerun resumes, rates with intervals."""

from __future__ import annotations

import json

import pytest

from ecas_mj import evaluation
from ecas_mj.config import with_overrides
from test_loop import small_config  # (tests/ is on the path)


def configs(tmp_path):
    base = small_config(tmp_path, [[[0.0, 30.0, 30.0], [1.0, 30.0, 30.5]]], planner="straight", time_limit=0.5)
    return [with_overrides(base, {"seed": s}) for s in range(3)]


def test_results_stream_to_a_file_and_a_rerun_rides_only_what_is_missing(tmp_path, monkeypatch):
    path = tmp_path / "results.jsonl"
    cfgs = configs(tmp_path)
    first = evaluation.run_many(cfgs[:2], workers=1, results_path=path, progress=False)
    lines = path.read_text().splitlines()
    assert len(lines) == 2 and [json.loads(x)["metrics"]["seed"] for x in lines] == [0, 1]
    ridden = []
    real = evaluation._run_one
    monkeypatch.setattr(evaluation, "_run_one", lambda d: ridden.append(d["seed"]) or real(d))
    with open(path, "a") as f:  # a batch killed while writing leaves a torn last line: it is ridden again
        f.write('{"key": "torn')
    again = evaluation.run_many(cfgs, workers=1, results_path=path, progress=False)
    assert ridden == [2]  # only the new ride
    assert [m["seed"] for m in again] == [0, 1, 2] and again[:2] == first
    bad = tmp_path / "bad.jsonl"
    bad.write_text("not json\n{}\n")
    with pytest.raises(ValueError, match="bad.jsonl:1: not a results line"):
        evaluation.run_many(cfgs, workers=1, results_path=bad, progress=False)


def test_wilson_intervals():
    lo, hi = evaluation.wilson(48, 52)
    assert lo == pytest.approx(0.8182, abs=1e-3) and hi == pytest.approx(0.9697, abs=1e-3)
    assert evaluation.wilson(0, 10)[0] == 0.0 and evaluation.wilson(10, 10)[1] == 1.0
