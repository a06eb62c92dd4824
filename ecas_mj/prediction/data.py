"""ETH/UCY trajectory files -> tracks, leave-one-out splits and 20-frame windows.

This is the only module that knows the Social-GAN text format: one annotation a line,
``frame  pedestrian_id  x  y`` (tab-separated, metres in the scene's world frame), frame ids on a
grid of 10 per annotation step.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

# --- facts of the data, written down once -------------------------------------------------------
DT = 0.4  # s between consecutive annotations, the benchmark convention for every file
FRAME_STEP = 10  # frame ids between consecutive annotations
ETH_REAL_DT = 0.4 * 10 / 6  # s; biwi_eth's ids are video frames re-interpolated every 10 (see PAPER_NOTES)
OBS_LEN = 8  # observed annotations (3.2 s)
PRED_LEN = 12  # predicted annotations (4.8 s)
SEQ_LEN = OBS_LEN + PRED_LEN

ENV_VAR = "ECAS_MJ_DATA"

SCENES = (
    "biwi_eth",
    "biwi_hotel",
    "crowds_zara01",
    "crowds_zara02",
    "crowds_zara03",
    "students001",
    "students003",
    "uni_examples",
)
# split name -> the scenes it tests on; it trains and validates on every other scene.
SPLIT_TEST_SCENES = {
    "eth": ("biwi_eth",),
    "hotel": ("biwi_hotel",),
    "univ": ("students001", "students003"),
    "zara1": ("crowds_zara01",),
    "zara2": ("crowds_zara02",),
}
SPLITS = tuple(SPLIT_TEST_SCENES)
# split names accepted where one scene file is meant (replay, closed loop)
SCENE_ALIASES = {
    "eth": "biwi_eth",
    "hotel": "biwi_hotel",
    "zara1": "crowds_zara01",
    "zara2": "crowds_zara02",
    "zara3": "crowds_zara03",
    "univ": "students003",
}
PARTS = ("train", "val", "test")

_HOW_TO_GET = (
    "Point --data-dir or the {env} environment variable at an ETH/UCY copy in the Social-GAN text "
    "format (folders all_data/, train/, val/), e.g. export {env}=../shared/datasets/eth_ucy. "
    "The files are redistributed by the Social-GAN and Trajectron++ repositories "
    "(Trajectron++: experiments/pedestrians/raw/raw/)."
)


class DataFormatError(ValueError):
    """A trajectory file that does not follow the format; the message names file and line."""


class DataNotFoundError(FileNotFoundError):
    """The data directory or one of its files is missing; the message says how to get it."""


# --- where the data lives -----------------------------------------------------------------------
def resolve_data_dir(data_dir: str | os.PathLike | None = None) -> Path:
    """The ETH/UCY directory: ``data_dir`` if given, else ``$ECAS_MJ_DATA``; checked to exist."""
    source = "--data-dir"
    if data_dir is None:
        data_dir = os.environ.get(ENV_VAR)
        source = ENV_VAR
    if not data_dir:
        raise DataNotFoundError("no ETH/UCY data directory given. " + _HOW_TO_GET.format(env=ENV_VAR))
    path = Path(data_dir).expanduser()
    if not (path / "all_data").is_dir():
        raise DataNotFoundError(
            f"{source}={path}: no all_data/ folder there (not an ETH/UCY data directory). "
            + _HOW_TO_GET.format(env=ENV_VAR)
        )
    return path


def canonical_scene(scene: str) -> str:
    """A scene file's name (``crowds_zara01``) from itself or a split alias (``zara1``)."""
    name = SCENE_ALIASES.get(scene, scene)
    if name not in SCENES:
        known = ", ".join(SCENES) + "; aliases: " + ", ".join(f"{a}={s}" for a, s in SCENE_ALIASES.items())
        raise ValueError(f"unknown scene {scene!r}; expected one of {known}")
    return name


def scene_dt(scene: str, real_time: bool = False) -> float:
    """Seconds per annotation step: 0.4 s, or for ``biwi_eth`` in real time 0.667 s."""
    return ETH_REAL_DT if real_time and canonical_scene(scene) == "biwi_eth" else DT


def scene_file(scene: str, part: str = "all", data_dir: str | os.PathLike | None = None) -> Path:
    """Path of a scene's file: ``part`` is ``all`` (every annotation), ``train`` or ``val``."""
    root = resolve_data_dir(data_dir)
    name = canonical_scene(scene)
    if part == "all":
        path = root / "all_data" / f"{name}.txt"
    elif part in ("train", "val"):
        path = root / part / f"{name}_{part}.txt"
    else:
        raise ValueError(f"unknown part {part!r}; expected 'all', 'train' or 'val'")
    if not path.is_file():
        raise DataNotFoundError(f"{path}: file missing from the data directory. " + _HOW_TO_GET.format(env=ENV_VAR))
    return path


def split_files(split: str, part: str, data_dir: str | os.PathLike | None = None) -> list[Path]:
    """The files of a leave-one-out split: ``part`` is ``train``, ``val`` or ``test``."""
    if split not in SPLIT_TEST_SCENES:
        raise ValueError(f"unknown split {split!r}; expected one of {', '.join(SPLITS)}")
    if part not in PARTS:
        raise ValueError(f"unknown part {part!r}; expected one of {', '.join(PARTS)}")
    test = SPLIT_TEST_SCENES[split]
    if part == "test":
        return [scene_file(s, "all", data_dir) for s in test]
    return [scene_file(s, part, data_dir) for s in SCENES if s not in test]


# --- one file -> tracks -------------------------------------------------------------------------
@dataclass(frozen=True)
class SceneTracks:
    """Every annotation of one file on a dense (time step x pedestrian) grid.

    ``positions[k, j]`` is pedestrian ``ped_ids[j]`` at frame ``frame0 + FRAME_STEP * k``,
    world-frame metres, NaN where that pedestrian is not annotated.
    """

    name: str  # scene file's stem, e.g. "crowds_zara01_train"
    path: Path
    frame0: int  # first frame id of the file
    ped_ids: np.ndarray  # (P,) int pedestrian ids as in the file
    positions: np.ndarray  # (F, P, 2) world-frame positions [m], NaN where absent

    @property
    def n_steps(self) -> int:
        return self.positions.shape[0]

    @property
    def present(self) -> np.ndarray:
        """(F, P) bool: annotated at that step."""
        return ~np.isnan(self.positions[..., 0])

    def frame_ids(self) -> np.ndarray:
        """(F,) frame id of each step."""
        return self.frame0 + FRAME_STEP * np.arange(self.n_steps)

    def track(self, ped_id: int) -> tuple[np.ndarray, np.ndarray]:
        """One pedestrian: (steps (K,) int, positions (K, 2) [m]) where annotated."""
        matches = np.nonzero(self.ped_ids == ped_id)[0]
        if matches.size == 0:
            raise KeyError(f"{self.path}: no pedestrian {ped_id}")
        col = self.positions[:, matches[0]]
        steps = np.nonzero(~np.isnan(col[:, 0]))[0]
        return steps, col[steps]


def _parse_number(text: str, path: Path, lineno: int, column: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise DataFormatError(f"{path}:{lineno}: {column} {text!r} is not a number") from None
    if not np.isfinite(value):
        raise DataFormatError(f"{path}:{lineno}: {column} {text!r} is not a finite number")
    return value


def _parse_integer(text: str, path: Path, lineno: int, column: str) -> int:
    value = _parse_number(text, path, lineno, column)
    if value != round(value):
        raise DataFormatError(f"{path}:{lineno}: {column} {text!r} is not a whole number")
    return int(round(value))


def read_scene_file(path: str | os.PathLike) -> SceneTracks:
    """Parse one Social-GAN-format file, checking every line.

    Raises DataFormatError naming the file and line for a wrong column count, a non-number, a
    duplicate (frame, pedestrian) or a frame id off the 10-frame grid; DataNotFoundError if the
    file is missing.
    """
    path = Path(path)
    if not path.is_file():
        raise DataNotFoundError(f"{path}: no such trajectory file")
    frames: list[int] = []
    peds: list[int] = []
    xy: list[tuple[float, float]] = []
    seen: dict[tuple[int, int], int] = {}
    with path.open("r", encoding="utf-8") as handle:
        for lineno, line in enumerate(handle, start=1):
            if not line.strip():
                continue
            fields = line.split()
            if len(fields) != 4:
                raise DataFormatError(
                    f"{path}:{lineno}: expected 4 tab-separated columns (frame, pedestrian, x, y), got {len(fields)}"
                )
            frame = _parse_integer(fields[0], path, lineno, "frame id")
            ped = _parse_integer(fields[1], path, lineno, "pedestrian id")
            x = _parse_number(fields[2], path, lineno, "x")
            y = _parse_number(fields[3], path, lineno, "y")
            if frames and (frame - frames[0]) % FRAME_STEP != 0:
                raise DataFormatError(
                    f"{path}:{lineno}: frame id {frame} is not on the {FRAME_STEP}-frame grid of the file "
                    f"(first frame {frames[0]}); annotations must be {FRAME_STEP} frame ids apart"
                )
            key = (frame, ped)
            if key in seen:
                raise DataFormatError(
                    f"{path}:{lineno}: duplicate annotation of pedestrian {ped} at frame {frame} "
                    f"(first at line {seen[key]})"
                )
            seen[key] = lineno
            frames.append(frame)
            peds.append(ped)
            xy.append((x, y))
    if not frames:
        raise DataFormatError(f"{path}: no annotations (empty file)")
    frame_arr = np.asarray(frames, dtype=np.int64)
    frame0 = int(frame_arr.min())
    step = (frame_arr - frame0) // FRAME_STEP
    ped_ids, ped_col = np.unique(np.asarray(peds, dtype=np.int64), return_inverse=True)
    positions = np.full((int(step.max()) + 1, ped_ids.size, 2), np.nan)
    positions[step, ped_col] = np.asarray(xy)
    stem = path.stem
    return SceneTracks(name=stem, path=path, frame0=frame0, ped_ids=ped_ids, positions=positions)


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


def file_dt(path: Path) -> float:
    """Real seconds per annotation step of a data file (``biwi_eth*``: 0.667 s, the others 0.4 s)."""
    stem = Path(path).stem
    for suffix in ("_train", "_val"):
        if stem.endswith(suffix):
            stem = stem[: -len(suffix)]
    return scene_dt(stem, real_time=True)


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


def split_test_dt(split: str) -> float:
    """Real seconds per step of a split's test scene(s) (ETH: 0.667 s, the others 0.4 s)."""
    steps = {scene_dt(s, real_time=True) for s in SPLIT_TEST_SCENES[split]}
    if len(steps) != 1:
        raise ValueError(f"split {split}: test scenes of different time steps {sorted(steps)}")
    return steps.pop()
