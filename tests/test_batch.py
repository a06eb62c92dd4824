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


TIMING = ("_ms", "time", "realtime")


def same_rides(a: list[dict], b: list[dict]) -> bool:
    strip = lambda m: {k: v for k, v in m.items() if not any(t in k for t in TIMING)}  # noqa: E731
    return [strip(m) for m in a] == [strip(m) for m in b]


def test_ray_gives_the_same_rides_as_the_pool(tmp_path):
    pytest.importorskip("ray")
    cfgs = configs(tmp_path)[:2]
    pool = evaluation.run_many(cfgs, workers=1, progress=False)  # (in this process: the same code path per ride)
    on_ray = evaluation.run_many(cfgs, workers=2, progress=False, backend="ray", results_path=tmp_path / "ray.jsonl")
    assert same_rides(pool, on_ray) and len((tmp_path / "ray.jsonl").read_text().splitlines()) == 2
    with pytest.raises(ValueError, match="backend must be one of"):
        evaluation.run_many(cfgs, backend="spark")
