"""ETH/UCY trajectory files -> tracks: the data's facts, scene names, leave-one-out splits and scene areas.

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
DT = 0.4  # s between consecutive annotations, the benchmark convention for every file; the step of every
# observed history and prediction in the package (perception, prediction, planning)
FRAME_STEP = 10  # frame ids between consecutive annotations
ETH_REAL_DT = DT * 10 / 6  # s; biwi_eth's ids are video frames re-interpolated every 10 (see PAPER_NOTES)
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


def file_dt(path: Path) -> float:
    """Real seconds per annotation step of a data file (``biwi_eth*``: 0.667 s, the others 0.4 s)."""
    stem = Path(path).stem
    for suffix in ("_train", "_val"):
        if stem.endswith(suffix):
            stem = stem[: -len(suffix)]
    return scene_dt(stem, real_time=True)


def split_test_dt(split: str) -> float:
    """Real seconds per step of a split's test scene(s) (ETH: 0.667 s, the others 0.4 s)."""
    steps = {scene_dt(s, real_time=True) for s in SPLIT_TEST_SCENES[split]}
    if len(steps) != 1:
        raise ValueError(f"split {split}: test scenes of different time steps {sorted(steps)}")
    return steps.pop()


def split_of_scene(scene: str) -> str | None:
    """The leave-one-out split whose test set holds ``scene`` (its models never saw it)."""
    name = canonical_scene(scene)
    for split, scenes in SPLIT_TEST_SCENES.items():
        if name in scenes:
            return split
    return None


# --- where each scene's pedestrians walk ----------------------------------------------------------
# The drivable area of each scene is a box in the data's world frame that covers where its pedestrians
# walk: the 2nd to 98th percentiles of all annotated positions of the scene file, rounded to 0.1 m
# (scene_areas measures it; SCENE_AREAS holds the result so no data is needed to know it). The scene maps
# of datasets/eth_ucy/scenes/ use other frames (axes swapped or mirrored, see its README) and cover only
# some scenes, so the trajectories are the reference.
# scene -> (xmin, ymin, xmax, ymax) [m], the 2nd-98th percentile box of its annotations
SCENE_AREAS = {
    "biwi_eth": (-3.9, 0.8, 13.3, 8.8),
    "biwi_hotel": (-1.7, -9.3, 3.8, 3.7),
    "crowds_zara01": (0.3, 2.6, 14.9, 8.1),
    "crowds_zara02": (0.1, 3.5, 14.9, 9.2),
    "crowds_zara03": (0.3, 2.0, 14.9, 9.0),
    "students001": (0.7, 0.6, 14.9, 13.2),
    "students003": (0.6, 1.1, 14.8, 13.0),
    "uni_examples": (0.5, 0.5, 14.9, 13.4),
}


def scene_areas(data_dir: str | os.PathLike | None = None) -> dict[str, tuple[float, float, float, float]]:
    """Measure SCENE_AREAS from the data (kept for re-checking the table)."""
    out = {}
    for name in SCENES:
        pos = read_scene_file(scene_file(name, "all", data_dir)).positions.reshape(-1, 2)
        pos = pos[~np.isnan(pos[:, 0])]
        lo, hi = np.percentile(pos, 2, axis=0), np.percentile(pos, 98, axis=0)
        out[name] = tuple(float(round(v, 1)) for v in (lo[0], lo[1], hi[0], hi[1]))
    return out
