"""The batch picture: success per scene with intervals, closest approaches, failures listed."""

from __future__ import annotations

from ecas_mj.evaluation import plot_batch


def ride(scene, success, closest, outcome="goal"):
    return {"scenario": scene, "success": success, "min_distance_m": closest, "outcome": outcome,
            "n_collisions": int(not success)}


def test_the_batch_plot_is_drawn_and_lists_the_failures(tmp_path):
    runs = [ride("students003@1s", True, 0.6), ride("students003@9s", False, -0.05, "fallen"),
            ride("crossing", True, 0.5), ride("students003@1s", False, 0.02, "time limit")]
    keys = ["a", "a", "a", "b"]
    failures = plot_batch(runs, keys, tmp_path / "batch.png")
    assert (tmp_path / "batch.png").stat().st_size > 10_000
    assert failures == ["a students003@9s: fallen, 1 contact(s), closest -0.05 m",
                        "b students003@1s: time limit, 1 contact(s), closest 0.02 m"]
