"""ETH/UCY tracks -> 20-step windows for training and evaluating the predictors (time-resampled if asked)."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ecas_mj.data.eth_ucy import FRAME_STEP, OBS_LEN, PRED_LEN, SEQ_LEN, SceneTracks, file_dt, read_scene_file, split_files


def resample_scene(scene: SceneTracks, stretch: float) -> SceneTracks:
    """The same tracks sampled every ``stretch`` annotation steps (a time-scale change).

    Step k of the result is the original track at time t_k = k * stretch steps, linearly
    interpolated between the annotations floor(t_k) and floor(t_k) + 1:
        p'(k) = (1 - a) p(floor(t_k)) + a p(floor(t_k) + 1),  a = t_k - floor(t_k),
    NaN where either annotation is missing (where a = 0 only p(floor(t_k)) is needed). With
    stretch = 10/6 this is exactly how ``biwi_eth.txt`` was made from its 0.4 s annotation (its
    steps are 0.667 s), so a 0.4 s training scene resampled so looks like ETH's timing: people move
    ``stretch`` times further per step and turn more per step; stretch = 0.6 takes ``biwi_eth``
    back to 0.4 s steps. ``stretch`` = 1 returns the scene.
    """
    if not stretch > 0.0:
        raise ValueError(f"{scene.path}: stretch must be positive, got {stretch}")
    if abs(stretch - 1.0) < 1e-12:
        return scene
    pos = scene.positions
    n = int(np.floor((pos.shape[0] - 1) / stretch)) + 1
    t = np.arange(n) * stretch
    i0 = np.minimum(np.floor(t + 1e-9).astype(np.int64), pos.shape[0] - 1)
    a = np.clip(t - i0, 0.0, 1.0)
    i1 = np.minimum(i0 + 1, pos.shape[0] - 1)
    p0, p1 = pos[i0], pos[i1]
    exact = (a < 1e-9)[:, None, None]
    # where a == 0 the missing p1 must not poison the result
    out = np.where(exact, p0, (1.0 - a)[:, None, None] * p0 + a[:, None, None] * p1)
    name = f"{scene.name}@x{stretch:.3g}"
    return SceneTracks(name=name, path=scene.path, frame0=scene.frame0, ped_ids=scene.ped_ids, positions=out)


# --- windows ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class WindowBatch:
    """Pedestrian windows of one or more files, flattened over windows.

    Row ``m`` is one pedestrian of window ``window[m]``; the rows of a window are its scene: every
    pedestrian annotated at some observed step. Agents (annotated at all 20 steps) are the ones
    scored; the others are neighbours, NaN where not annotated.
    """

    history: np.ndarray  # (M, OBS_LEN, 2) world-frame positions [m], NaN where not annotated
    future: np.ndarray  # (M, PRED_LEN, 2) world-frame positions [m], NaN where not annotated
    is_agent: np.ndarray  # (M,) bool, annotated in all SEQ_LEN steps
    window: np.ndarray  # (M,) int, window index in 0..n_windows-1, rows of one window contiguous
    source: tuple[str, ...]  # per window: the file it came from
    start_frame: np.ndarray  # (n_windows,) int, first frame id of each window

    @property
    def n_windows(self) -> int:
        return len(self.source)

    @property
    def n_agents(self) -> int:
        return int(self.is_agent.sum())

    def window_slices(self) -> list[slice]:
        """Row range of each window (rows are contiguous per window)."""
        bounds = np.searchsorted(self.window, np.arange(self.n_windows + 1))
        return [slice(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:])]

    @staticmethod
    def concatenate(batches: list["WindowBatch"]) -> "WindowBatch":
        offsets = np.cumsum([0] + [b.n_windows for b in batches])
        return WindowBatch(
            history=np.concatenate([b.history for b in batches]),
            future=np.concatenate([b.future for b in batches]),
            is_agent=np.concatenate([b.is_agent for b in batches]),
            window=np.concatenate([b.window + o for b, o in zip(batches, offsets)]),
            source=tuple(s for b in batches for s in b.source),
            start_frame=np.concatenate([b.start_frame for b in batches]),
        )


def make_windows(scene: SceneTracks, min_agents: int = 2) -> WindowBatch:
    """All 20-step windows of a file, sliding by one step, with at least ``min_agents`` agents.

    ``min_agents=2`` is Social-GAN's rule (most published results); ``min_agents=1`` keeps every
    window with an agent (Schöller et al. 2020). Windows are consecutive in time (20 steps of
    0.4 s); a step where nobody is annotated is a real gap, not skipped.
    """
    if min_agents < 1:
        raise ValueError(f"min_agents must be at least 1, got {min_agents}")
    present = scene.present  # (F, P)
    n_steps, n_peds = present.shape
    n_win = n_steps - SEQ_LEN + 1
    empty = WindowBatch(
        history=np.zeros((0, OBS_LEN, 2)),
        future=np.zeros((0, PRED_LEN, 2)),
        is_agent=np.zeros(0, bool),
        window=np.zeros(0, np.int64),
        source=(),
        start_frame=np.zeros(0, np.int64),
    )
    if n_win <= 0:
        return empty
    counts = np.concatenate([np.zeros((1, n_peds), np.int64), np.cumsum(present, axis=0)])
    agent = (counts[SEQ_LEN : SEQ_LEN + n_win] - counts[:n_win]) == SEQ_LEN  # (W, P)
    observed = (counts[OBS_LEN : OBS_LEN + n_win] - counts[:n_win]) > 0  # (W, P)
    keep = agent.sum(axis=1) >= min_agents
    win_idx, ped_idx = np.nonzero(observed & keep[:, None])  # row-major: contiguous per window
    if win_idx.size == 0:
        return empty
    steps = win_idx[:, None] + np.arange(SEQ_LEN)[None, :]  # (M, 20)
    seq = scene.positions[steps, ped_idx[:, None]]  # (M, 20, 2)
    kept = np.nonzero(keep)[0]
    renumber = np.full(n_win, -1)
    renumber[kept] = np.arange(kept.size)
    return WindowBatch(
        history=seq[:, :OBS_LEN],
        future=seq[:, OBS_LEN:],
        is_agent=agent[win_idx, ped_idx],
        window=renumber[win_idx],
        source=(scene.name,) * kept.size,
        start_frame=scene.frame0 + FRAME_STEP * kept,
    )


def load_windows(
    paths: list[Path], min_agents: int = 2, stretches: tuple[float, ...] = (1.0,), time_step: float | None = None
) -> WindowBatch:
    """Windows of several files, concatenated (windows never span two files).

    ``time_step`` [s]: first resample every file to this real step (stretch = time_step / its real
    step, file_dt), so that files of different frame rates look alike; then, with ``stretches``
    other than (1,), take the windows of each file resampled in time by each factor (resample_scene).
    """
    scenes = [read_scene_file(p) for p in paths]
    if time_step is not None:
        scenes = [resample_scene(s, time_step / file_dt(p)) for s, p in zip(scenes, paths)]
    return WindowBatch.concatenate([make_windows(resample_scene(s, k), min_agents) for k in stretches for s in scenes])


def load_split(
    split: str, part: str, data_dir: str | os.PathLike | None = None, min_agents: int = 2,
    stretches: tuple[float, ...] = (1.0,), time_step: float | None = None,
) -> WindowBatch:
    """Windows of one part (train/val/test) of a leave-one-out split (``stretches``, ``time_step``:
    load_windows)."""
    return load_windows(split_files(split, part, data_dir), min_agents, stretches, time_step)
