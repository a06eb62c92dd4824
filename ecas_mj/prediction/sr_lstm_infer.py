"""SR-LSTM inference on one scene instant, compiled with numba (no torch): the equations of
``sr_lstm.SRLSTM`` for ``predict``, fused per pedestrian pair.

The torch module stays the reference and the training code; this module runs the same maths on its
weights (``SceneWeights.from_state``) in float32, in one compiled roll-out of the 8 observed and 11
fed-back steps, over each pedestrian's neighbour list only (|dx|, |dy| <= radius, both present; the
set frozen at the last observed step for the prediction, as in the official code). Per neighbour
pair (j -> i) one pass computes, without any (N, N, 96) intermediate:

    r_ij  = ReLU(W_r R_i^T (p_i - p_j) / rel_scale + b_r)                        (32)
    pre   = [W_g; W_a]_r r_ij + [b_g; b_a] + [W_g; W_a]_i h_i + [W_g; W_a]_j h_j   (64 + 32)
    g_ij  = sigmoid(pre[:64]),  e_ij = w_a . ReLU(pre[64:])
    m_i   = W_n sum_j softmax_j(e_ij) g_ij * h_j     (two sweeps over i's neighbours: e_ij, then g_ij and the sum)
    c_i'  = c_i + m_i,  h_i' = o_i * tanh(c_i')

``[W_g; W_a]_r r_ij + [b_g; b_a]`` is piecewise affine in the 2-D relative position: where the sign
pattern s of the 32 pre-activations of r_ij is the same, it is A_s rel_ij + a_s (rel_ij = R_i^T (p_i -
p_j) / rel_scale folded in) with A_s, a_s sums over the active units. The pattern's (A_s, a_s) is computed once, in float64, and cached for
the life of the predictor (32 lines cut the plane into at most 529 patterns), which replaces 3072
multiply-adds per pair and pass by 288. Sigmoid and tanh use an exp of our own (``_exp``: a degree-7
Taylor polynomial of exp(f ln 2) for f in [-1/2, 1/2] and the exponent bits; relative error about 1e-7),
inlined so that the loops calling it vectorise. The fast-math flags exclude reassociation (a kernel
compiled in the process would round differently from one loaded from numba's cache): the sums over a
vectorised index are written as explicit lanes, and the per-pedestrian products as rows (out[i, :] +=
a[i, k] w[k, :], the weights input-major). The pattern cache is the predictor's state (one predictor
per thread).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

from ecas_mj.data import OBS_LEN, PRED_LEN

F32 = np.float32
# The sizes the kernel is compiled for (SRLSTMConfig's, those of every shipped weight file): constants,
# because loops of a length known at compile time vectorise (measured 4x faster per pair than with the
# lengths read from the arrays).
HID = 64  # LSTM hidden and cell size
N_EMB = 32  # input embedding
N_REL = 32  # relative-position embedding (32 lines: the sign patterns)
N_ATT = 32  # attention hidden units (the score's sum is written for 32)
WIDTH = HID + N_ATT  # motion-gate and attention pre-activations per pair
CACHE_SLOTS = 2048  # open-addressing slots of the pattern cache (a power of two, > 2 x 529 patterns)
MAX_PATTERNS = 529  # sign patterns of 32 lines in the plane: at most 1 + 32 + 32 * 31 / 2 regions


def supports(cfg) -> bool:
    """Whether the kernel is compiled for this ``SRLSTMConfig`` (the shipped sizes, heading-frame inputs,
    a fixed offset scale)."""
    sizes = (cfg.hidden, cfg.input_embed, cfg.rel_embed, cfg.attention_hidden)
    return sizes == (HID, N_EMB, N_REL, N_ATT) and cfg.heading_frame and cfg.speed_norm_floor <= 0.0


@dataclass
class SceneWeights:
    """The model's weights laid out for the kernel (float32, every matrix input-major: (in, out)), plus the
    pattern cache (filled as patterns are met)."""

    radius: float  # m, the neighbourhood half-width
    embed_w: np.ndarray  # (2, 32): W_e^T / offset_scale
    embed_b: np.ndarray  # (32,)
    lstm_xh: np.ndarray  # (32 + H, 4H): the gates' matrix acting on [e; h], transposed (gate order i, f, g, o)
    lstm_b: np.ndarray  # (4H,)
    out_w: np.ndarray  # (H, 2): W_o^T * offset_scale
    out_b: np.ndarray  # (2,)
    rel_w: np.ndarray  # (P, 2, 32): W_r^T / rel_scale of each pass (float32: the sign pattern of r_ij)
    rel_b: np.ndarray  # (P, 32)
    pair_ij: np.ndarray  # (P, H, 2 (H + A)): [[W_g; W_a]_i; [W_g; W_a]_j]^T
    att: np.ndarray  # (P, A): w_a
    message: np.ndarray  # (P, H, H): W_n^T
    rel_w64: np.ndarray  # (P, 2, 32) float64 copies for the affine pieces (built inside the kernel on first use)
    rel_b64: np.ndarray  # (P, 32)
    pair_r64: np.ndarray  # (P, 32, H + A): [W_g; W_a]_r^T
    pair_b64: np.ndarray  # (P, H + A): [b_g; b_a]
    keys: np.ndarray  # (P, CACHE_SLOTS) int64: sign pattern + 1 of each hash slot, 0 = empty
    index: np.ndarray  # (P, CACHE_SLOTS) int64: the slot's row of ``affine``
    affine: np.ndarray  # (P, MAX_PATTERNS, 3, H + A): A_s[:, 0], A_s[:, 1], a_s of each pattern met, in order of
    # first use (the rows of the patterns met are contiguous)
    count: np.ndarray  # (P,) int64: rows of ``affine`` in use

    @classmethod
    def from_state(cls, state: dict, cfg) -> SceneWeights:
        """From an ``SRLSTM`` state dict (name -> array) and its ``SRLSTMConfig``."""
        if not supports(cfg):
            raise ValueError(f"the compiled SR-LSTM is built for hidden, input_embed, rel_embed, attention_hidden = "
                             f"{(HID, N_EMB, N_REL, N_ATT)}, heading-frame inputs and a fixed offset_scale; not {cfg}")
        s = {k: np.asarray(v, dtype=np.float64) for k, v in state.items()}
        hid, n_pass = cfg.hidden, cfg.refine_passes
        width = hid + cfg.attention_hidden
        lin = s["cell.linear.weight"]

        def per_pass(shape, fn, dtype=F32):
            """(P, *shape): fn(p) of every pass (an empty (0, *shape) for the vanilla LSTM)."""
            out = np.zeros((n_pass, *shape), dtype)
            for p in range(n_pass):
                out[p] = fn(lambda name: s[f"refine.{p}.{name}"])
            return out

        return cls(
            radius=float(cfg.radius),
            embed_w=np.ascontiguousarray((s["embed.weight"] / cfg.offset_scale).T, dtype=F32),
            embed_b=s["embed.bias"].astype(F32),
            lstm_xh=np.ascontiguousarray(lin.T, dtype=F32),
            lstm_b=s["cell.linear.bias"].astype(F32),
            out_w=np.ascontiguousarray(s["out.weight"].T * cfg.offset_scale, dtype=F32),
            out_b=(s["out.bias"] * cfg.offset_scale).astype(F32),
            rel_w=per_pass((2, cfg.rel_embed), lambda g: g("rel.weight").T / cfg.rel_scale),
            rel_b=per_pass((cfg.rel_embed,), lambda g: g("rel.bias")),
            pair_ij=per_pass((hid, 2 * width), lambda g: np.concatenate([g("pair_i.weight"), g("pair_j.weight")]).T),
            att=per_pass((cfg.attention_hidden,), lambda g: g("att_out.weight")[0]),
            message=per_pass((hid, hid), lambda g: g("message.weight").T),
            rel_w64=per_pass((2, cfg.rel_embed), lambda g: g("rel.weight").T / cfg.rel_scale, np.float64),
            rel_b64=per_pass((cfg.rel_embed,), lambda g: g("rel.bias"), np.float64),
            pair_r64=per_pass((cfg.rel_embed, width), lambda g: g("pair_r.weight").T, np.float64),
            pair_b64=per_pass((width,), lambda g: g("pair_r.bias"), np.float64),
            keys=np.zeros((n_pass, CACHE_SLOTS), np.int64),
            index=np.zeros((n_pass, CACHE_SLOTS), np.int64),
            affine=np.zeros((n_pass, MAX_PATTERNS, 3, width), F32),
            count=np.zeros(n_pass, np.int64),
        )


def scene_inputs(history: np.ndarray):
    """(N, 8, 2) world positions [m], NaN where absent -> presence (8, N), positions (8, N, 2) with 0 where
    absent, step offsets (N, 8, 2) (0 unless both ends observed) and the heading frame's axes ux, uy
    (N, 2), computed as ``SRLSTM._inputs`` and ``sr_lstm.heading_frames`` do."""
    present = ~np.isnan(history[..., 0])  # (N, 8)
    pos = np.nan_to_num(history, nan=0.0).astype(F32)
    both = present[:, 1:] & present[:, :-1]
    offsets = np.zeros_like(pos)
    offsets[:, 1:] = np.where(both[..., None], pos[:, 1:] - pos[:, :-1], F32(0.0))
    rank = np.cumsum(both[:, ::-1], axis=1)[:, ::-1]  # 1 = the last real offset
    recent = (rank >= 1) & (rank <= 2) & both  # the last two real offsets give the heading
    direction = (offsets[:, 1:] * recent[..., None]).sum(axis=1)
    norm = np.sqrt((direction * direction).sum(axis=-1, keepdims=True))
    ux = np.where(norm > 0.02, direction / np.maximum(norm, F32(1e-9)), np.array([1.0, 0.0], F32)).astype(F32)
    uy = np.stack([-ux[:, 1], ux[:, 0]], axis=-1)
    return (np.ascontiguousarray(present.T), np.ascontiguousarray(pos.transpose(1, 0, 2)), offsets,
            np.ascontiguousarray(ux), np.ascontiguousarray(uy))


def predict_scene(w: SceneWeights, history: np.ndarray) -> np.ndarray:
    """(N, 8, 2) world positions [m], NaN where unobserved (every row seen at least once) -> (N, 12, 2)
    float64 predicted positions; rows not seen at the last step are the model's roll-out too (the
    caller replaces them)."""
    present, pos, offsets, ux, uy = scene_inputs(history)
    out = np.empty((history.shape[0], PRED_LEN, 2), F32)
    _rollout(present, pos, offsets, ux, uy, F32(w.radius), w.embed_w, w.embed_b, w.lstm_xh, w.lstm_b, w.out_w,
             w.out_b, w.rel_w, w.rel_b, w.pair_ij, w.att, w.message, w.rel_w64, w.rel_b64, w.pair_r64, w.pair_b64,
             w.keys, w.index, w.affine, w.count, out)
    return out.astype(np.float64)


# --- the compiled kernel ------------------------------------------------------------------------
# LLVM's fast-math flags of every kernel function: all but reassociation, with which a kernel compiled in
# the process and one loaded from numba's cache summed in different orders (BENCHMARKS.md, "Tried and not
# kept"); so no loop below sums into one variable over a vectorised index (no reduction across lanes)
FASTMATH = {"nnan", "ninf", "nsz", "arcp", "contract", "afn"}
# float32 constants: a Python float in a numba expression would promote the arithmetic to float64
ZERO, ONE, TWO = F32(0.0), F32(1.0), F32(2.0)
EXP_LO, EXP_HI = F32(-80.0), F32(80.0)
LOG2E, LN2 = F32(1.4426950408889634), F32(0.6931471805599453)
# 1 / k! for the Taylor series of exp(f ln 2), |f| <= 1/2
T2, T3, T4, T5, T6, T7 = (F32(1.0 / 2.0), F32(1.0 / 6.0), F32(1.0 / 24.0), F32(1.0 / 120.0), F32(1.0 / 720.0),
                          F32(1.0 / 5040.0))


@intrinsic
def _float_bits(typingctx, bits):
    """The float32 whose bit pattern is the int32 ``bits`` (an LLVM bitcast, no instruction: it vectorises)."""
    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.FloatType())
    return types.float32(types.int32), codegen


@njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def _exp(x):
    """exp(x), x clamped to [-80, 80]: 2^m 2^f with m the nearest integer to x log2(e); 2^f = exp(f ln 2) by
    its Taylor series to degree 7 (|f ln 2| <= 0.347: relative error < 1e-8 before float32 rounding), times
    2^m made from its exponent bits (m + 127 in [11, 243]: a normal float, so the product is 2^f with m added
    to its exponent). Inlined (numba's inline="always") into the loops that call it, which then vectorise:
    one loop computes a gate's pre-activation, its sigmoid and what it is summed into, with no buffer."""
    y = min(max(x, EXP_LO), EXP_HI) * LOG2E
    m = np.floor(y + F32(0.5))
    f = (y - m) * LN2
    p = ONE + f * (ONE + f * (T2 + f * (T3 + f * (T4 + f * (T5 + f * (T6 + f * T7))))))
    return p * _float_bits(np.int32((np.int32(m) + np.int32(127)) << np.int32(23)))


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _matmul_into(a, w, out, n):
    """out[:n] += a[:n] @ w, w (K, Q) input-major, K even: blocks of 4 rows and 2 k, each row's
    out[i, :] += a[i, k] w[k, :] + a[i, k + 1] w[k + 1, :] the contiguous inner loop, which vectorises over q
    with the a's broadcast and no sum across vector lanes (so no reassociation, which the kernel may not use:
    the 4 x 2 register blocks of dot products over k this replaces then ran one k at a time, 3.5-4.5x
    slower); two k a pass halve the stores of out, which bound the one-k form (1.5-2x)."""
    k_dim, q_dim = w.shape
    i = 0
    while i + 3 < n:
        for k in range(0, k_dim, 2):
            a0, a1, a2, a3 = a[i, k], a[i + 1, k], a[i + 2, k], a[i + 3, k]
            b0, b1, b2, b3 = a[i, k + 1], a[i + 1, k + 1], a[i + 2, k + 1], a[i + 3, k + 1]
            for q in range(q_dim):
                u, v = w[k, q], w[k + 1, q]
                out[i, q] += a0 * u + b0 * v
                out[i + 1, q] += a1 * u + b1 * v
                out[i + 2, q] += a2 * u + b2 * v
                out[i + 3, q] += a3 * u + b3 * v
        i += 4
    while i < n:
        for k in range(0, k_dim, 2):
            a0, b0 = a[i, k], a[i, k + 1]
            for q in range(q_dim):
                out[i, q] += a0 * w[k, q] + b0 * w[k + 1, q]
        i += 1


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _neighbours(pos, present, radius, ptr, idx):
    """CSR neighbour lists (ptr (N + 1,), idx) of one step: j != i, both present, |dx|, |dy| <= radius."""
    n = pos.shape[0]
    e = 0
    for i in range(n):
        ptr[i] = e
        if present[i]:
            for j in range(n):
                if j != i and present[j] and abs(pos[i, 0] - pos[j, 0]) <= radius and abs(pos[i, 1] - pos[j, 1]) <= radius:
                    idx[e] = j
                    e += 1
    ptr[n] = e


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _fill_slot(p, code, s, keys, index, affine, count, rel64, relb64, pr64, prb64):
    """Hash slot s of pass p for sign pattern ``code`` (bit k set: unit k of r_ij active), with a new row of
    ``affine``: A_s = sum over the active k of pair_r[k] (x) rel_w[:, k], a_s = sum of pair_r[k] rel_b[k] + pair_b."""
    r = count[p]
    if r >= affine.shape[1]:
        raise ValueError("more sign patterns than 32 lines can make: the pattern cache is corrupt")
    for o in range(WIDTH):
        a0, a1, a2 = 0.0, 0.0, prb64[p, o]
        for k in range(N_REL):
            if (code >> k) & 1:
                a0 += pr64[p, k, o] * rel64[p, 0, k]
                a1 += pr64[p, k, o] * rel64[p, 1, k]
                a2 += pr64[p, k, o] * relb64[p, k]
        affine[p, r, 0, o] = a0
        affine[p, r, 1, o] = a1
        affine[p, r, 2, o] = a2
    index[p, s] = r
    count[p] = r + 1
    keys[p, s] = code + 1


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _refine(p, h, c, o, pos, ux, uy, ptr, idx, pair_ij, rel_w, rel_b, att, message, keys, index, affine, count, rel64, relb64,
            pr64, prb64, hij, pooled, acc, terms, slot, rel, score, num, last_code, last_row):
    """One states-refinement pass of every pedestrian over its neighbour list (ptr, idx): c += W_n pooled,
    h = o tanh(c), in place. last_code / last_row (P, entries of idx) remember the pattern and row each
    neighbour entry had the step before: a pattern's row never changes, and a pair moving 0.4 m mostly keeps
    its pattern, so the hash probe (a chain of dependent loads) is skipped then (7% of a call at 70)."""
    n = h.shape[0]
    mask = keys.shape[1] - 1
    hij[:n] = ZERO
    _matmul_into(h, pair_ij[p], hij, n)  # [W_g; W_a]_i h_i and [W_g; W_a]_j h_j of everyone
    pooled[:n] = ZERO
    for i in range(n):
        lo, d = ptr[i], ptr[i + 1] - ptr[i]
        if d == 0:
            continue
        for e in range(d):  # sweep 1: relative position in i's frame, its sign pattern's row, the attention score
            j = idx[lo + e]
            dx = pos[i, 0] - pos[j, 0]
            dy = pos[i, 1] - pos[j, 1]
            rx = dx * ux[i, 0] + dy * ux[i, 1]
            ry = dx * uy[i, 0] + dy * uy[i, 1]
            code = 0
            for k in range(N_REL):  # the sign pattern (branch-free: the signs are unpredictable)
                code |= np.int64(rel_w[p, 0, k] * rx + rel_w[p, 1, k] * ry + rel_b[p, k] > ZERO) << k
            if code == last_code[p, lo + e]:  # the pattern this pair had the step before: its row known
                s = last_row[p, lo + e]
            else:
                s = (code * 2654435761) & mask  # open addressing; at most 529 patterns (32 lines in the plane)
                while keys[p, s] != code + 1:
                    if keys[p, s] == 0:
                        _fill_slot(p, code, s, keys, index, affine, count, rel64, relb64, pr64, prb64)
                        break
                    s = (s + 1) & mask
                s = index[p, s]
                last_code[p, lo + e] = code
                last_row[p, lo + e] = s
            slot[e] = s
            rel[e, 0] = rx
            rel[e, 1] = ry
            for q in range(N_ATT):  # the terms of e_ij = w_a . ReLU(A_s rel + a_s + W_a,i h_i + W_a,j h_j) (rows HID:)
                terms[q] = max(affine[p, s, 0, HID + q] * rx + affine[p, s, 1, HID + q] * ry + affine[p, s, 2, HID + q]
                               + hij[i, HID + q] + hij[j, WIDTH + HID + q], ZERO) * att[p, q]
            for q in range(8):  # their sum in a fixed order: 8 lanes of every 8th term (elementwise, so it
                terms[q] = (terms[q] + terms[q + 8]) + (terms[q + 16] + terms[q + 24])  # vectorises), then the 8
            score[e] = ((terms[0] + terms[4]) + (terms[2] + terms[6])) + ((terms[1] + terms[5]) + (terms[3] + terms[7]))
        top = score[0]
        for e in range(1, d):
            top = max(top, score[e])
        total = ZERO
        for e in range(d):  # softmax numerators
            num[e] = _exp(score[e] - top)
            total += num[e]
        inv = ONE / total
        for e in range(d):  # sweep 2: sum_j a_ij g_ij h_j, g_ij = 1 / (1 + exp(-pre)) with pre's first HID rows,
            # the pre-activation, its sigmoid and the sum in one loop over the HID units (the exp inlined)
            j = idx[lo + e]
            s = slot[e]
            rx, ry = rel[e, 0], rel[e, 1]
            a = num[e] * inv
            for q in range(HID):
                pre = (affine[p, s, 0, q] * rx + affine[p, s, 1, q] * ry + affine[p, s, 2, q]
                       + hij[i, q] + hij[j, WIDTH + q])
                acc[q] += a * h[j, q] / (ONE + _exp(-pre))
        for q in range(HID):
            pooled[i, q] = acc[q]
            acc[q] = ZERO
    _matmul_into(pooled, message[p], c, n)  # c_i' = c_i + W_n sum_j a_ij g_ij h_j
    _tanh_times(c, o, h)  # h_i' = o_i tanh(c_i')


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _tanh_times(c, o, h):
    """h = o * tanh(c) elementwise, tanh(x) = 2 / (1 + exp(-2x)) - 1."""
    for i in range(c.shape[0]):
        for q in range(HID):
            h[i, q] = o[i, q] * (TWO / (ONE + _exp(-TWO * c[i, q])) - ONE)


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _lstm(xh, lstm_xh, lstm_b, gates, c, h, o):
    """gates = W [e; h] + b (torch's order i, f, g, o) -> c = f c + i g, o, h = o tanh(c) (in place)."""
    n = c.shape[0]
    for i in range(n):
        for q in range(4 * HID):
            gates[i, q] = lstm_b[q]
    _matmul_into(xh, lstm_xh, gates, n)
    for i in range(n):  # sigmoid(x) = 1 / (1 + exp(-x)), tanh(x) = 2 sigmoid(2x) - 1
        for q in range(HID):
            ig = ONE / (ONE + _exp(-gates[i, q]))
            fg = ONE / (ONE + _exp(-gates[i, HID + q]))
            gg = TWO / (ONE + _exp(-TWO * gates[i, 2 * HID + q])) - ONE
            c[i, q] = fg * c[i, q] + ig * gg
            o[i, q] = ONE / (ONE + _exp(-gates[i, 3 * HID + q]))
    _tanh_times(c, o, h)


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _rollout(present, pos, offsets, ux, uy, radius, embed_w, embed_b, lstm_xh, lstm_b, out_w, out_b, rel_w, rel_b,
             pair_ij, att, message, rel64, relb64, pr64, prb64, keys, index, affine, count, out):
    """The 8 observed steps (h, c kept where a pedestrian is absent), then 11 steps on the model's own
    offsets with the neighbour lists of the last observed step; out (N, 12, 2) positions."""
    n = pos.shape[1]
    n_pass = rel_w.shape[0]
    h = np.zeros((n, HID), np.float32)  # the state carried from step to step
    c = np.zeros((n, HID), np.float32)
    hs = np.zeros((n, HID), np.float32)  # this step's
    cs = np.zeros((n, HID), np.float32)
    o = np.zeros((n, HID), np.float32)
    xh = np.zeros((n, N_EMB + HID), np.float32)
    gates = np.zeros((n, 4 * HID), np.float32)
    hij = np.zeros((n, 2 * WIDTH), np.float32)
    pooled = np.zeros((n, HID), np.float32)
    acc = np.zeros(HID, np.float32)
    terms = np.zeros(N_ATT, np.float32)
    slot = np.zeros(max(n, 1), np.int64)
    rel = np.zeros((max(n, 1), 2), np.float32)
    score = np.zeros(max(n, 1), np.float32)
    num = np.zeros(max(n, 1), np.float32)
    ptr = np.zeros(n + 1, np.int64)
    idx = np.zeros(max(n * (n - 1), 1), np.int64)
    last_code = np.full((n_pass, max(n * (n - 1), 1)), -1, np.int64)  # per pass and neighbour entry
    last_row = np.zeros((n_pass, max(n * (n - 1), 1)), np.int64)
    vel = offsets[:, OBS_LEN - 1].copy()  # the offset of the step about to be taken
    cur = pos[OBS_LEN - 1].copy()  # positions now
    for t in range(OBS_LEN + PRED_LEN - 1):
        observed = t < OBS_LEN
        if observed:
            _neighbours(pos[t], present[t], radius, ptr, idx)  # frozen after the last observed step
            here = pos[t]
        else:  # the position reached by the last prediction
            for i in range(n):
                cur[i, 0] += vel[i, 0]
                cur[i, 1] += vel[i, 1]
                out[i, t - OBS_LEN, 0] = cur[i, 0]
                out[i, t - OBS_LEN, 1] = cur[i, 1]
            here = cur
        for i in range(n):  # e_i = ReLU(W_e R_i^T v_i / s + b_e), next to h_i
            vx = offsets[i, t, 0] if observed else vel[i, 0]
            vy = offsets[i, t, 1] if observed else vel[i, 1]
            lx = vx * ux[i, 0] + vy * ux[i, 1]
            ly = vx * uy[i, 0] + vy * uy[i, 1]
            for k in range(N_EMB):
                xh[i, k] = max(embed_w[0, k] * lx + embed_w[1, k] * ly + embed_b[k], ZERO)
            for k in range(HID):
                xh[i, N_EMB + k] = h[i, k]
        cs[:] = c
        _lstm(xh, lstm_xh, lstm_b, gates, cs, hs, o)
        for p in range(n_pass):
            _refine(p, hs, cs, o, here, ux, uy, ptr, idx, pair_ij, rel_w, rel_b, att, message, keys, index, affine, count, rel64,
                    relb64, pr64, prb64, hij, pooled, acc, terms, slot, rel, score, num, last_code, last_row)
        for i in range(n):  # absent during an observed step: the state stays
            if not observed or present[t, i]:
                for q in range(HID):
                    h[i, q] = hs[i, q]
                    c[i, q] = cs[i, q]
        if t >= OBS_LEN - 1:  # next offset v + s R_i (W_o h + b_o), from this step's states
            for i in range(n):
                dx, dy = out_b[0], out_b[1]
                for k in range(HID):
                    dx += hs[i, k] * out_w[k, 0]
                    dy += hs[i, k] * out_w[k, 1]
                vel[i, 0] += dx * ux[i, 0] + dy * uy[i, 0]
                vel[i, 1] += dx * ux[i, 1] + dy * uy[i, 1]
    for i in range(n):
        out[i, PRED_LEN - 1, 0] = cur[i, 0] + vel[i, 0]
        out[i, PRED_LEN - 1, 1] = cur[i, 1] + vel[i, 1]
