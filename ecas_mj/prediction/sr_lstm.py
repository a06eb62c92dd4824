"""SR-LSTM (Zhang et al., CVPR 2019): an LSTM whose cell states are refined from the neighbours'.

Notation of the paper (section 3): for pedestrian i at step t, the LSTM gives hidden state h_i,
cell state c_i and output gate o_i; the states-refinement (SR) module refines c_i from the hidden
states h_j of its neighbours j through *social-aware information selection*: a pedestrian-wise
attention a_ij and an element-wise motion gate g_ij, both conditioned on the relative position
p_i - p_j. With ``refine_passes = 0`` the same code path is the vanilla LSTM of the paper's
ablation.

Choices of ours, each documented where it is computed:
- Inputs are step offsets (velocities, m per 0.4 s), scaled by ``offset_scale``; the output is the
  *change* of the offset from the current one (so an output of zero is constant velocity). The
  output layer starts at zero, so an untrained model is exactly the constant-velocity predictor
  and training learns the corrections. The official code feeds positions relative to the last
  observed one and regresses positions.
- Training rolls the 12 predicted steps out on the model's own outputs (as it is tested) and
  minimises the mean Euclidean error of the predicted positions (the ADE it is scored on), plus
  the one-step offset error over the observed steps.
- All pedestrians of a batch are processed together; neighbour pairs are an edge list (i, j) of
  pedestrians of the same window, masked per step to those present and within ``radius``; the
  attention softmax runs over each i's edges with scatter operations. No Python loop over
  pedestrians. One scene instant (``predict``, the simulator's call) runs the same equations in the
  compiled kernel of ``sr_lstm_infer`` (numba, fused per pair), on this module's weights.
- Optional speed-normalised inputs (``speed_norm_floor`` > 0): offsets divided by each pedestrian's
  mean observed step length instead of ``offset_scale`` (measured; not used by the shipped weights).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from ecas_mj.data import OBS_LEN, PRED_LEN
from ecas_mj.prediction.base import check_history
from ecas_mj.prediction.constant_velocity import ConstantVelocity
from ecas_mj.prediction.sr_lstm_infer import SceneWeights, predict_scene, supports


@dataclass(frozen=True)
class SRLSTMConfig:
    """Sizes and constants of the model (the official configuration where it has one)."""

    hidden: int = 64  # LSTM hidden and cell size
    input_embed: int = 32  # offset embedding size
    rel_embed: int = 32  # relative-position embedding size
    attention_hidden: int = 32  # hidden units of the attention scorer
    refine_passes: int = 2  # SR passes per step (SR-LSTM-2); 0 = vanilla LSTM
    dropout: float = 0.1  # on the embeddings, training only
    radius: float = 10.0  # m, neighbours within |dx| <= radius and |dy| <= radius
    offset_scale: float = 0.5  # m per step, divides the input offsets (and scales the output)
    speed_norm_floor: float = 0.0  # m per step; > 0: each pedestrian's offsets are divided instead by
    # its own mean observed step length, at least this (speed-normalised inputs); 0 = off
    rel_scale: float = 5.0  # m, divides the relative positions before their embedding
    heading_frame: bool = True  # express each pedestrian's inputs, outputs and relative positions in
    # its own frame (x along its last observed direction of motion): rotation invariant by construction


class LSTMCell(nn.Module):
    """A standard LSTM cell that also returns its output gate (needed by the refinement)."""

    def __init__(self, inp: int, hidden: int):
        super().__init__()
        self.hidden = hidden
        self.linear = nn.Linear(inp + hidden, 4 * hidden)
        with torch.no_grad():  # forget-gate bias 1 (official initialisation)
            self.linear.bias.zero_()
            self.linear.bias[hidden : 2 * hidden] = 1.0

    def forward(self, x, h, c):
        gates = self.linear(torch.cat([x, h], dim=-1))
        i, f, g, o = gates.chunk(4, dim=-1)
        i, f, o = torch.sigmoid(i), torch.sigmoid(f), torch.sigmoid(o)
        c = f * c + i * torch.tanh(g)  # c_t = f ⊙ c_{t-1} + i ⊙ g
        h = o * torch.tanh(c)  # h_t = o ⊙ tanh(c_t)
        return h, c, o


class StatesRefinement(nn.Module):
    """One SR pass: c_i' = c_i + W_n Σ_j a_ij (g_ij ⊙ h_j),  h_i' = o_i ⊙ tanh(c_i')."""

    def __init__(self, cfg: SRLSTMConfig):
        super().__init__()
        hid, rel, att = cfg.hidden, cfg.rel_embed, cfg.attention_hidden
        self.hid = hid
        self.rel = nn.Linear(2, rel)  # r_ij = ReLU(W_r (p_i - p_j) + b_r)
        # The motion gate g_ij = σ(W_g [r_ij; h_i; h_j] + b_g) (64 units) and the attention score
        # e_ij = w_a · ReLU(W_a [r_ij; h_i; h_j] + b_a) (32 hidden units) both act on z_ij =
        # [r_ij; h_i; h_j]. Their matrices are split by the three parts of z_ij and stacked, so the
        # h_i and h_j parts are computed once per pedestrian and gathered per pair: identical
        # maths, far fewer per-pair operations.
        self.pair_r = nn.Linear(rel, hid + att)  # [W_g; W_a] acting on r_ij, with [b_g; b_a]
        self.pair_i = nn.Linear(hid, hid + att, bias=False)  # ... on h_i
        self.pair_j = nn.Linear(hid, hid + att, bias=False)  # ... on h_j
        self.att_out = nn.Linear(att, 1, bias=False)  # w_a
        self.message = nn.Linear(hid, hid, bias=False)  # W_n
        self.rel_scale = cfg.rel_scale

    def rel_features(self, rel: torch.Tensor) -> torch.Tensor:
        """(..., 2) p_i - p_j [m] -> (..., 64 + 32): the r_ij part of the gate and attention inputs,
        [W_g; W_a]_r r_ij + [b_g; b_a] with r_ij = ReLU(W_r (p_i - p_j) / rel_scale + b_r)."""
        return self.pair_r(torch.relu(self.rel(rel / self.rel_scale)))

    def forward(self, h, c, o, rel, src, dst):
        """h, c, o: (B, H); rel: (E, 2) p_i - p_j [m] of the active pairs j=src -> i=dst."""
        n = h.shape[0]
        if src.numel() == 0:
            return h, c
        pre = self.rel_features(rel) + self.pair_i(h)[dst] + self.pair_j(h)[src]  # (E, 64 + 32)
        g = torch.sigmoid(pre[:, : self.hid])  # motion gate g_ij, element-wise over the 64 units
        e = self.att_out(torch.relu(pre[:, self.hid :])).squeeze(-1)  # attention score e_ij
        # a_ij = exp(e_ij) / Σ_k exp(e_ik): softmax over the neighbours of i (scatter over dst)
        e_max = torch.full((n,), float("-inf"), dtype=e.dtype).scatter_reduce(0, dst, e, reduce="amax")
        w = torch.exp(e - e_max[dst])
        denom = torch.zeros(n, dtype=w.dtype).index_add(0, dst, w)
        a = w / denom[dst]
        pooled = torch.zeros_like(h).index_add(0, dst, a[:, None] * g * h[src])  # Σ_j a_ij g_ij ⊙ h_j
        c = c + self.message(pooled)  # refined cell state c_i'
        h = o * torch.tanh(c)  # refined hidden state h_i'
        return h, c


class SRLSTM(nn.Module):
    """SR-LSTM over a batch of windows; ``refine_passes = 0`` is the vanilla LSTM."""

    def __init__(self, cfg: SRLSTMConfig = SRLSTMConfig()):
        super().__init__()
        self.cfg = cfg
        self.embed = nn.Linear(2, cfg.input_embed)  # e_i = ReLU(W_e Δp_i + b_e)
        self.drop = nn.Dropout(cfg.dropout)
        self.cell = LSTMCell(cfg.input_embed, cfg.hidden)
        self.refine = nn.ModuleList([StatesRefinement(cfg) for _ in range(cfg.refine_passes)])
        self.out = nn.Linear(cfg.hidden, 2)  # Δv_{t+1} = W_o h_t'
        with torch.no_grad():  # start as constant velocity
            self.out.weight.zero_()
            self.out.bias.zero_()

    def _step(self, offset, pos, h, c, src, dst, active, frame, scale=None):
        """One step for everyone: world offset (B, 2) and position (B, 2) in, next world offset out.

        ``frame`` (B, 2, 2): columns are each pedestrian's local x and y axes in the world frame.
        ``scale`` (B, 1) m per step divides the offsets (default ``offset_scale``).
        Neighbours: the edge list ``src``/``dst`` masked by ``active``.
        """
        local = torch.bmm(offset[:, None, :], frame)[:, 0]  # R_i^T v_i
        scale = self.cfg.offset_scale if scale is None else scale
        x = torch.relu(self.embed(local / scale))  # e_i = ReLU(W_e v_i / s_i + b_e)
        if self.training:
            x = self.drop(x)
        h, c, o = self.cell(x, h, c)
        if self.refine:
            s, d = src[active], dst[active]  # only the pairs that are neighbours at this step
            rel = torch.einsum("eij,ei->ej", frame[d], pos[d] - pos[s])  # p_i - p_j in i's frame
            for sr in self.refine:
                h, c = sr(h, c, o, rel, s, d)
        delta = torch.bmm(frame, self.out(h)[:, :, None])[..., 0] * scale
        next_offset = offset + delta  # v_{t+1} = v_t + s_i R_i W_o h_i'
        return next_offset, h, c

    def forward(self, history: torch.Tensor, window: torch.Tensor, n_future: int = PRED_LEN):
        """history (B, 8, 2) m with NaN where absent, window (B,) int -> dict of

        ``future`` (B, n_future, 2) predicted positions [m] and ``obs_offsets`` (B, 7, 2), the one-step
        predictions of offsets 1..7 made at observed steps 0..6 (NaN-free; mask them yourself).
        """
        present, pos_all, offsets, frame, scale = self._inputs(history)
        if self.refine:
            src, dst = candidate_pairs(window)
        else:  # the vanilla LSTM has no neighbours
            src = dst = torch.zeros(0, dtype=torch.long)
        actives = {}

        def neighbours(t):
            if t not in actives:
                actives[t] = neighbour_mask(pos_all[:, t], present[:, t], src, dst, self.cfg.radius)
            return src, dst, actives[t]
        return self._roll(present, pos_all, offsets, frame, scale, neighbours, n_future)

    def _inputs(self, history: torch.Tensor):
        """history (B, 8, 2) -> present (B, 8), positions with 0 for NaN, step offsets (0 where a step
        is not observed at both ends), each pedestrian's heading frame (B, 2, 2) and offset scale."""
        b = history.shape[0]
        present = ~torch.isnan(history[..., 0])  # (B, 8)
        pos_all = torch.nan_to_num(history, nan=0.0)
        offsets = torch.zeros_like(pos_all)
        both = present[:, 1:] & present[:, :-1]
        offsets[:, 1:] = torch.where(both[..., None], pos_all[:, 1:] - pos_all[:, :-1], 0.0)
        frame = heading_frames(offsets, present) if self.cfg.heading_frame else (
            torch.eye(2, dtype=history.dtype).expand(b, 2, 2))
        return present, pos_all, offsets, frame, offset_scales(offsets, present, self.cfg)

    def _roll(self, present, pos_all, offsets, frame, scale, neighbours, n_future: int):
        """The recurrence over the 8 observed steps, then the ``n_future`` predicted ones fed back;
        ``neighbours(t)`` gives the step's (src, dst, active) for observed step t, and
        the prediction keeps the neighbour set of the last observed step, with relative positions
        from the predictions (as in the official code)."""
        b = pos_all.shape[0]
        h = pos_all.new_zeros(b, self.cfg.hidden)
        c = pos_all.new_zeros(b, self.cfg.hidden)
        obs_pred = []
        next_offset = offsets[:, 0]
        for t in range(OBS_LEN):
            src, dst, active = neighbours(t)
            nxt, h_new, c_new = self._step(offsets[:, t], pos_all[:, t], h, c, src, dst, active, frame, scale)
            keep = present[:, t : t + 1]
            h = torch.where(keep, h_new, h)
            c = torch.where(keep, c_new, c)
            next_offset = nxt
            if t < OBS_LEN - 1:
                obs_pred.append(nxt)
        src, dst, frozen = neighbours(OBS_LEN - 1)
        pos = pos_all[:, -1]
        future = []
        for k in range(n_future):
            pos = pos + next_offset
            future.append(pos)
            if k == n_future - 1:
                break
            next_offset, h, c = self._step(next_offset, pos, h, c, src, dst, frozen, frame, scale)
        return {"future": torch.stack(future, dim=1), "obs_offsets": torch.stack(obs_pred, dim=1)}


def offset_scales(offsets: torch.Tensor, present: torch.Tensor, cfg: SRLSTMConfig):
    """The m-per-step scale s_i of each pedestrian's offsets: ``offset_scale`` (a number) or, with
    speed normalisation, (B, 1) s_i = max(mean_k |v_i,k| over its real observed offsets, floor)."""
    if cfg.speed_norm_floor <= 0.0:
        return cfg.offset_scale
    both = (present[:, 1:] & present[:, :-1]).to(offsets.dtype)
    length = torch.linalg.vector_norm(offsets[:, 1:], dim=-1)
    mean = (length * both).sum(1) / both.sum(1).clamp_min(1.0)
    return mean.clamp_min(cfg.speed_norm_floor)[:, None]


def heading_frames(offsets: torch.Tensor, present: torch.Tensor, min_step: float = 0.02) -> torch.Tensor:
    """(B, 8, 2) offsets, (B, 8) presence -> (B, 2, 2) rotations whose first column is the direction
    of the last two observed offsets' sum; the world frame where the pedestrian moved less than
    ``min_step`` m (standing: no direction to trust)."""
    both = present[:, 1:] & present[:, :-1]  # offsets 1..7 that are real
    steps = torch.where(both[..., None], offsets[:, 1:], 0.0)
    # the last two real offsets of each pedestrian
    rank = torch.cumsum(both.flip(1).to(torch.int64), dim=1).flip(1)  # 1 = last real offset
    recent = ((rank >= 1) & (rank <= 2) & both)[..., None]
    direction = (steps * recent).sum(dim=1)
    norm = torch.linalg.vector_norm(direction, dim=-1, keepdim=True)
    moving = norm > min_step
    ux = torch.where(moving, direction / norm.clamp_min(1e-9), torch.tensor([1.0, 0.0], dtype=offsets.dtype))
    uy = torch.stack([-ux[:, 1], ux[:, 0]], dim=-1)
    return torch.stack([ux, uy], dim=-1)  # columns: local x, local y


def candidate_pairs(window: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """All ordered pairs (j -> i), i != j, of rows in the same window; rows of a window contiguous."""
    window = window.to(torch.long)
    if window.numel() == 0:
        empty = torch.zeros(0, dtype=torch.long)
        return empty, empty
    _, counts = torch.unique_consecutive(window, return_counts=True)
    starts = torch.cumsum(counts, 0) - counts
    src_parts, dst_parts = [], []
    # one vectorised block per distinct window size (few), not per pedestrian
    for size in torch.unique(counts).tolist():
        if size < 2:
            continue
        sel = starts[counts == size]
        ii, jj = torch.meshgrid(torch.arange(size), torch.arange(size), indexing="ij")
        off = ii != jj
        ii, jj = ii[off], jj[off]
        dst_parts.append((sel[:, None] + ii[None]).reshape(-1))
        src_parts.append((sel[:, None] + jj[None]).reshape(-1))
    if not src_parts:
        empty = torch.zeros(0, dtype=torch.long)
        return empty, empty
    return torch.cat(src_parts), torch.cat(dst_parts)


def neighbour_mask(pos, present, src, dst, radius: float) -> torch.Tensor:
    """(E,) bool: both present and |dx|, |dy| <= radius (the official neighbourhood)."""
    d = (pos[dst] - pos[src]).abs()
    return present[src] & present[dst] & (d[:, 0] <= radius) & (d[:, 1] <= radius)


def _chunks(window: np.ndarray, max_pairs: int) -> list[slice]:
    """Row slices of whole windows (rows contiguous per window) with at most ~max_pairs pairs each."""
    if window.size == 0:
        return []
    bounds = np.r_[0, np.flatnonzero(np.diff(window)) + 1, window.size]
    out, start, pairs = [], 0, 0
    for a, b in zip(bounds[:-1], bounds[1:]):
        n = int(b - a)
        if pairs and pairs + n * n > max_pairs:
            out.append(slice(start, int(a)))
            start, pairs = int(a), 0
        pairs += n * n
    out.append(slice(start, int(window.size)))
    return out


class SRLSTMPredictor:
    """The Predictor protocol on a trained SR-LSTM (inference mode, dropout off, 1 thread friendly).

    ``predict`` (one scene instant, the simulator's call) and ``predict_windows`` (many scenes, the
    evaluation's; one kernel call per window) run the compiled numba kernel of ``sr_lstm_infer`` on the
    model's weights: the same equations, within 1e-5 m of the torch module (tests/test_sr_lstm.py), 8x
    faster than the torch module's batched pass over all test windows (BENCHMARKS.md). A configuration the
    kernel is not compiled for runs the torch module."""

    def __init__(self, model: SRLSTM, name: str = "sr-lstm", max_pairs: int = 200_000):
        self.model = model.eval()
        self.name = name
        self.max_pairs = max_pairs  # neighbour pairs per torch forward pass when predicting many windows
        state = {k: v.detach().cpu().numpy() for k, v in model.state_dict().items()}
        self.scene_weights = SceneWeights.from_state(state, model.cfg) if supports(model.cfg) else None
        if self.scene_weights is not None:  # load (or compile) the kernel now, not in the first re-plan (0.5 s)
            predict_scene(self.scene_weights, np.zeros((1, OBS_LEN, 2)))
        # one thread: on 2 cores, two OpenMP threads spinning against the simulator on the other
        # core made each call 30x slower (TOOLCHAIN_NOTES.md); the model is far too small to gain
        torch.set_num_threads(1)

    def predict_windows(self, history: np.ndarray, window: np.ndarray) -> np.ndarray:
        """(M, 8, 2) world positions [m] of many scenes, ``window`` (M,) labels each row's scene (rows of a
        scene contiguous) -> (M, 12, 2); scenes never interact."""
        history = check_history(history)
        window = np.asarray(window)
        out = np.empty((history.shape[0], PRED_LEN, 2))
        if self.scene_weights is not None:
            bounds = np.r_[0, np.flatnonzero(np.diff(window)) + 1, window.size] if window.size else np.zeros(1, int)
            for a, b in zip(bounds[:-1], bounds[1:]):
                out[a:b] = predict_scene(self.scene_weights, history[a:b])
            return _extrapolate_gone(history, out)
        hist_t = torch.as_tensor(history, dtype=torch.float32)
        with torch.inference_mode():
            for rows in _chunks(window, self.max_pairs):  # bound the pair list (it grows with size^2)
                out[rows] = self.model(hist_t[rows], torch.as_tensor(window[rows]))["future"].numpy()
        return _extrapolate_gone(history, out)

    def predict(self, history: np.ndarray) -> np.ndarray:
        """(N, 8, 2) world positions [m], NaN where unobserved -> (N, 12, 2)."""
        history = check_history(history)
        if self.scene_weights is None:  # a configuration the kernel is not compiled for
            return self.predict_windows(history, np.zeros(history.shape[0], dtype=np.int64))
        return _extrapolate_gone(history, predict_scene(self.scene_weights, history))


def _extrapolate_gone(history: np.ndarray, out: np.ndarray) -> np.ndarray:
    """Rows not seen at the last step: constant velocity from where they were last seen."""
    gone = np.isnan(history[:, -1, 0])
    if gone.any():
        out[gone] = ConstantVelocity().predict(history[gone])
    return out
