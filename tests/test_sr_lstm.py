"""SR-LSTM: shapes, NaN handling, augmentation, neighbour use, checkpoints, a short training."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from ecas_mj.prediction.windows import WindowBatch
from ecas_mj.prediction.sr_lstm import SRLSTM, SRLSTMConfig, SRLSTMPredictor, candidate_pairs
from ecas_mj.prediction.sr_lstm_infer import SceneWeights, predict_scene, supports
from ecas_mj.prediction.train import (
    TrainConfig, WindowTensors, load_model, loss_terms, pack_batches, random_rotation, save_weights, train,
)

torch.set_num_threads(1)


def trained_like(refine_passes: int = 2, seed: int = 0) -> SRLSTM:
    """A model with random (non-zero) weights everywhere, so that every path is exercised."""
    torch.manual_seed(seed)
    model = SRLSTM(SRLSTMConfig(refine_passes=refine_passes))
    with torch.no_grad():
        for p in model.parameters():
            p.add_(0.3 * torch.randn_like(p))
    return model.eval()


def walkers(n: int, rng: np.random.Generator) -> np.ndarray:
    start = rng.uniform(-4, 4, size=(n, 1, 2))
    v = rng.normal(0, 0.5, size=(n, 1, 2))
    return start + v * np.arange(8)[None, :, None]


def test_shapes_and_nan_handling():
    rng = np.random.default_rng(0)
    h = walkers(6, rng)
    h[1, :5] = np.nan  # appears late
    h[2, :7] = np.nan  # seen once
    h[3, 6:] = np.nan  # left: not seen now
    out = SRLSTMPredictor(trained_like()).predict(h)
    assert out.shape == (6, 12, 2) and np.isfinite(out).all()
    bad = np.zeros((2, 8, 2))
    bad[0] = np.nan
    with pytest.raises(ValueError, match="no observation"):
        SRLSTMPredictor(trained_like()).predict(bad)


def test_untrained_model_is_constant_velocity():
    from ecas_mj.prediction.constant_velocity import ConstantVelocity

    h = walkers(5, np.random.default_rng(1))
    out = SRLSTMPredictor(SRLSTM(SRLSTMConfig())).predict(h)
    np.testing.assert_allclose(out, ConstantVelocity().predict(h), atol=1e-5)


def test_rotation_keeps_distances_and_rotates_truth():
    rng = np.random.default_rng(2)
    hist = torch.as_tensor(walkers(4, rng), dtype=torch.float32)
    fut = torch.as_tensor(walkers(4, rng)[:, :12 // 2].repeat(2, axis=1), dtype=torch.float32)
    h2, f2 = random_rotation(hist, fut, np.random.default_rng(3))
    d = lambda x: torch.linalg.vector_norm(x.reshape(-1, 1, 2) - x.reshape(1, -1, 2), dim=-1)  # noqa: E731
    torch.testing.assert_close(d(h2), d(hist), atol=1e-4, rtol=0)
    torch.testing.assert_close(d(f2), d(fut), atol=1e-4, rtol=0)
    # history and future rotate by the same angle: the history-to-future distances are kept too
    both, both2 = torch.cat([hist, fut], 1), torch.cat([h2, f2], 1)
    torch.testing.assert_close(d(both2), d(both), atol=1e-4, rtol=0)
    # and the angle is not zero
    assert not torch.allclose(h2, hist, atol=1e-3)


def scene_with_neighbour(offset_x: float) -> np.ndarray:
    """Pedestrian 0 walks along +x; pedestrian 1 walks beside it, ``offset_x`` m to the side."""
    t = np.arange(8)[:, None]
    a = np.array([0.0, 0.0]) + t * np.array([0.5, 0.0])
    b = np.array([0.0, offset_x]) + t * np.array([0.5, 0.0])
    return np.stack([a, b])


def test_refinement_uses_neighbours_within_radius_only():
    sr = SRLSTMPredictor(trained_like(2))
    alone = sr.predict(scene_with_neighbour(0.0)[:1])[0]
    near = sr.predict(scene_with_neighbour(1.0))[0]
    far = sr.predict(scene_with_neighbour(10.5))[0]
    assert np.abs(near - alone).max() > 1e-3  # a close neighbour changes the prediction
    np.testing.assert_allclose(far, alone, atol=2e-5)  # one beyond 10 m does not (float32 round-off only)
    # the vanilla LSTM ignores neighbours at any distance
    lstm = SRLSTMPredictor(trained_like(0))
    np.testing.assert_allclose(lstm.predict(scene_with_neighbour(1.0))[0], lstm.predict(scene_with_neighbour(0.0)[:1])[0], atol=2e-5)


def test_windows_do_not_interact():
    src, dst = candidate_pairs(torch.tensor([0, 0, 1, 1, 1, 2]))
    pairs = set(zip(src.tolist(), dst.tolist()))
    assert pairs == {(0, 1), (1, 0), (2, 3), (2, 4), (3, 2), (3, 4), (4, 2), (4, 3)}


def test_checkpoint_round_trip(tmp_path):
    model = trained_like(2, seed=4)
    path = tmp_path / "m.pt"
    save_weights(model, path, {"note": "test"})
    again = load_model(path)
    h = walkers(5, np.random.default_rng(5))
    np.testing.assert_allclose(SRLSTMPredictor(again).predict(h), SRLSTMPredictor(model).predict(h), atol=1e-6)
    assert (tmp_path / "m.json").is_file()


def synthetic_windows(n_windows: int, rng: np.random.Generator) -> WindowBatch:
    """Pairs of pedestrians walking with a constant deceleration: learnable, not constant velocity."""
    hist, fut, win = [], [], []
    for w in range(n_windows):
        for _ in range(2):
            p0 = rng.uniform(-3, 3, 2)
            v0 = rng.normal(0, 0.4, 2) + np.array([0.5, 0.0])
            t = np.arange(20)[:, None]
            track = p0 + v0 * t * (1 - 0.02 * t)
            hist.append(track[:8])
            fut.append(track[8:])
            win.append(w)
    return WindowBatch(np.array(hist), np.array(fut), np.ones(len(win), bool), np.array(win),
                       ("synthetic",) * n_windows, np.zeros(n_windows, np.int64))


def test_a_few_training_steps_lower_the_loss():
    rng = np.random.default_rng(6)
    data = WindowTensors.from_batch(synthetic_windows(64, rng))
    torch.manual_seed(0)
    model = SRLSTM(SRLSTMConfig(refine_passes=2))
    opt = torch.optim.Adam(model.parameters(), lr=3e-3)
    batches = pack_batches(np.arange(64), data.n_agents, 32)
    h, f, a, w = data.gather(np.arange(64))
    with torch.no_grad():
        before = loss_terms(model.eval(), h, f, a, w, 0.5)[1].item()
    model.train()
    for _ in range(8):
        for b in batches:
            hb, fb, ab, wb = data.gather(b)
            loss, _ = loss_terms(model, hb, fb, ab, wb, 0.5)
            opt.zero_grad()
            loss.backward()
            opt.step()
    with torch.no_grad():
        after = loss_terms(model.eval(), h, f, a, w, 0.5)[1].item()
    assert after < 0.8 * before, (before, after)


def test_train_resumes_from_checkpoint(data_dir, tmp_path):
    cfg = TrainConfig(model="lstm", split="zara1", epochs=1, window_stride=40)
    out = tmp_path / "lstm.pt"
    rec1 = train(cfg, out=out, data_dir=data_dir, progress=False, max_batches=3, evaluate_test=False)
    assert rec1["epochs"] == 1 and out.is_file() and out.with_suffix(".ckpt").is_file()
    cfg2 = TrainConfig(model="lstm", split="zara1", epochs=2, window_stride=40)
    with pytest.raises(ValueError, match="different training configuration"):
        train(cfg2, out=out, data_dir=data_dir, progress=False, max_batches=3, evaluate_test=False)
    # same configuration: the finished run resumes at its end and does no more epochs
    rec2 = train(cfg, out=out, data_dir=data_dir, progress=False, max_batches=3, evaluate_test=False)
    assert rec2["log"] == rec1["log"]


def crowd(n: int, rng: np.random.Generator) -> np.ndarray:
    """n walkers over 24 m x 24 m (some beyond the 10 m radius of others), with late, gone and standing ones."""
    start = rng.uniform(-12, 12, size=(n, 1, 2))
    v = rng.normal(0, 0.6, size=(n, 1, 2))
    h = start + v * np.arange(8)[None, :, None]
    h[: n // 4, : rng.integers(1, 7)] = np.nan  # appeared during the history
    h[n // 4 : n // 3, 6:] = np.nan  # not seen now
    h[n // 3 : n // 3 + 2] = h[n // 3 : n // 3 + 2, :1]  # standing
    return h


@pytest.mark.parametrize("refine_passes", [2, 0])
@pytest.mark.parametrize("n", [1, 2, 9, 40])
def test_compiled_predict_matches_the_torch_module(refine_passes, n):
    """predict() (the numba kernel, float32) is the torch module's roll-out (the training code, here in
    float64 as the reference) to 1e-4 m on random weights and scenes."""
    rng = np.random.default_rng(10 + n)
    model = trained_like(refine_passes, seed=n)
    with torch.no_grad():  # corrections of trained size: with the random output layer as it is, the walkers
        model.out.weight.mul_(0.1)  # fly 100 m in 12 steps, where float32 itself (torch's too) is 5e-4 m off
    fast = SRLSTMPredictor(model)
    reference = model.double()
    for _ in range(3):
        h = crowd(n, rng) if n > 2 else walkers(n, rng)
        with torch.inference_mode():
            ref = reference(torch.as_tensor(h, dtype=torch.float64), torch.zeros(n, dtype=torch.long))["future"].numpy()
        out = predict_scene(fast.scene_weights, h)
        np.testing.assert_allclose(out, ref, atol=1e-4, rtol=0)


def test_compiled_predict_matches_with_the_shipped_weights():
    """The shipped SR-LSTM through predict() and predict_windows() (the kernel) against its torch module."""
    from ecas_mj.prediction import load_predictor

    sr = load_predictor("sr-lstm", split="zara1")
    h = crowd(60, np.random.default_rng(3))
    with torch.inference_mode():
        ref = sr.model(torch.as_tensor(h, dtype=torch.float32), torch.zeros(60, dtype=torch.long))["future"].numpy()
    seen = ~np.isnan(h[:, -1, 0])  # (the others: constant velocity from where last seen, in both)
    np.testing.assert_allclose(sr.predict(h)[seen], ref[seen], atol=1e-4, rtol=0)
    # many windows: each on its own (split in two windows of 30, the second shifted away: no interaction)
    h2 = np.concatenate([h[:30], h[30:] + 100.0])
    both = sr.predict_windows(h2, np.repeat([0, 1], 30))
    np.testing.assert_allclose(both[:30], sr.predict(h[:30]), atol=1e-9, rtol=0)
    np.testing.assert_allclose(both[30:], sr.predict(h[30:] + 100.0), atol=1e-9, rtol=0)


def test_compiled_kernel_refuses_other_sizes():
    cfg = SRLSTMConfig(hidden=32)
    assert not supports(cfg)
    with pytest.raises(ValueError, match="built for"):
        SceneWeights.from_state({k: v.numpy() for k, v in SRLSTM(cfg).state_dict().items()}, cfg)
    # the predictor falls back to the torch module
    h = walkers(4, np.random.default_rng(0))
    out = SRLSTMPredictor(SRLSTM(cfg)).predict(h)
    assert out.shape == (4, 12, 2)


def test_time_resampling_stretches_the_steps():
    from ecas_mj.data import SceneTracks
    from ecas_mj.prediction.windows import resample_scene

    t = np.arange(30.0)
    pos = np.full((30, 2, 2), np.nan)
    pos[:, 0] = np.stack([0.3 * t, -0.1 * t], axis=1)  # a straight walk, 0.316 m per step
    pos[10:20, 1] = [1.0, 2.0]  # a pedestrian standing for 10 steps only
    scene = SceneTracks("s", None, 0, np.array([1, 2]), pos)
    out = resample_scene(scene, 10 / 6)
    steps = np.diff(out.positions[:, 0], axis=0)
    np.testing.assert_allclose(steps, np.tile([0.3 * 10 / 6, -0.1 * 10 / 6], (len(steps), 1)), atol=1e-12)
    assert out.n_steps == 18  # times 0, 1.67, ..., 28.3 steps
    seen = ~np.isnan(out.positions[:, 1, 0])
    # kept exactly where both neighbouring annotations exist: times 10.0 .. 18.3 -> steps 6..11
    assert seen.nonzero()[0].tolist() == [6, 7, 8, 9, 10, 11]
    np.testing.assert_allclose(out.positions[seen, 1], [[1.0, 2.0]] * 6)
    assert resample_scene(scene, 1.0) is scene


def test_a_freshly_compiled_kernel_predicts_as_a_cached_one(tmp_path):
    """The numba kernel's floating point may not depend on whether it was compiled in this process or
    loaded from the cache (no reassociation: fastmath=True made a machine's first run ride differently)."""
    import os
    import subprocess
    import sys

    script = tmp_path / "predict.py"
    script.write_text(
        "import sys, numpy as np\n"
        "from ecas_mj.prediction.registry import load_predictor\n"
        "rng = np.random.default_rng(0)\n"
        "h = np.cumsum(rng.normal(0, 0.3, size=(25, 8, 2)), axis=1) + rng.uniform(0, 12, size=(25, 1, 2))\n"
        "np.save(sys.argv[1], load_predictor('sr-lstm', split='zara1').predict(h))\n")
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba")}
    for name in ("cold", "warm"):
        subprocess.run([sys.executable, str(script), str(tmp_path / f"{name}.npy")], env=env, check=True, timeout=600)
    assert (np.load(tmp_path / "cold.npy") == np.load(tmp_path / "warm.npy")).all()
