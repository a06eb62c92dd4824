"""A run directory holds one run's files: written as a whole, never mixed, refused while another run writes it,
left as it was (and the partial output marked) when a run is interrupted."""

from __future__ import annotations

import json
import os

import pytest

from ecas_mj import evaluation
from ecas_mj.cli import main
from test_loop import small_config  # (tests/ is on the path: pytest rootdir-relative imports)


def quick(tmp_path, **kw):
    return small_config(tmp_path, [[[0.0, 30.0, 30.0], [1.0, 30.0, 30.5]]], planner="straight", time_limit=0.5, **kw)


def test_a_rerun_replaces_the_directory_as_a_whole(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "video.mp4").write_bytes(b"an older run's video")
    evaluation.run_to_dir(quick(tmp_path), out)  # no video this time
    assert not (out / "video.mp4").exists()  # nothing stale beside the new metrics
    assert {p.name for p in out.iterdir()} == {"metrics.json", "config.json", "trajectory.csv", "summary.png"}
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".run.")]  # no partial, lock or old copy left


def test_an_interrupted_run_leaves_the_old_directory_and_marks_the_partial_one(tmp_path, monkeypatch):
    out = tmp_path / "run"
    evaluation.run_to_dir(quick(tmp_path), out)
    before = (out / "metrics.json").read_text()

    def interrupted(cfg, video_path=None, progress=None):
        (video_path.parent / "video.mp4").write_bytes(b"half a video")
        raise KeyboardInterrupt("signal SIGTERM")

    monkeypatch.setattr(evaluation, "run", interrupted)
    with pytest.raises(KeyboardInterrupt):
        evaluation.run_to_dir(quick(tmp_path, control__mpc__w_speed=20.0), out)
    assert (out / "metrics.json").read_text() == before and not (out / "video.mp4").exists()
    partial = [p for p in tmp_path.iterdir() if p.name.startswith(".run.partial-")]
    assert len(partial) == 1 and "SIGTERM" in (partial[0] / "INTERRUPTED").read_text()
    assert not (tmp_path / ".run.lock").exists()


def test_a_directory_another_run_is_writing_is_refused(tmp_path, capsys):
    out = tmp_path / "run"
    (tmp_path / ".run.lock").write_text(str(os.getppid()))  # a live process holds it
    with pytest.raises(ValueError, match="another run .* is writing it"):
        evaluation.run_to_dir(quick(tmp_path), out)
    assert main(["run", "--no-video", "--out", str(out), "--scenario-file", quick(tmp_path).scenario.file]) == 2
    assert "is writing it" in capsys.readouterr().err
    (tmp_path / ".run.lock").write_text("999999999")  # its writer is gone: the lock is taken over
    evaluation.run_to_dir(quick(tmp_path), out)
    assert json.loads((out / "metrics.json").read_text())["outcome"] == "time limit"


def test_output_paths_are_checked_before_the_ride(tmp_path, capsys, monkeypatch):
    (tmp_path / "file").write_text("")
    monkeypatch.setattr(evaluation, "run", lambda *a, **k: pytest.fail("simulated before checking the outputs"))
    assert main(["run", "--no-video", "--out", str(tmp_path / "file" / "run")]) == 2
    assert main(["run", "--no-video", "--out", str(tmp_path / "ok"), "--json", str(tmp_path / "file" / "m.json")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all(line.startswith("ecas-mj: error: cannot write") for line in err)
