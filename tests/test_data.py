"""The ETH/UCY data layer: parsing errors, dense tracks, the window rules, splits."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ecas_mj import data
from ecas_mj.data import DataFormatError, DataNotFoundError, read_scene_file
from ecas_mj.prediction.windows import make_windows


def write(tmp_path: Path, text: str, name: str = "scene.txt") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    "text, line, fragment",
    [
        ("0\t1\t1.0\t2.0\n10\t1\t1.5\n", 2, "expected 4 tab-separated columns"),
        ("0\t1\t1.0\t2.0\n10\t1\tabc\t2.0\n", 2, "x 'abc' is not a number"),
        ("0\t1\t1.0\t2.0\n10\tone\t1.0\t2.0\n", 2, "pedestrian id 'one' is not a number"),
        ("0\t1\t1.0\t2.0\n10\t1\t1.0\tnan\n", 2, "not a finite number"),
        ("0\t1\t1.0\t2.0\n10\t1\t1.0\t2.0\n0\t1\t3.0\t2.0\n", 3, "duplicate annotation of pedestrian 1 at frame 0 (first at line 1)"),
        ("0\t1\t1.0\t2.0\n15\t1\t1.0\t2.0\n", 2, "frame id 15 is not on the 10-frame grid"),
        ("0\t1\t1.0\t2.0\n10.5\t1\t1.0\t2.0\n", 2, "frame id '10.5' is not a whole number"),
    ],
)
def test_bad_file_names_file_and_line(tmp_path, text, line, fragment):
    path = write(tmp_path, text)
    with pytest.raises(DataFormatError) as err:
        read_scene_file(path)
    message = str(err.value)
    assert message.startswith(f"{path}:{line}:"), message
    assert fragment in message


def test_empty_and_missing_files(tmp_path):
    with pytest.raises(DataFormatError, match="empty file"):
        read_scene_file(write(tmp_path, "\n\n"))
    with pytest.raises(DataNotFoundError, match="no such trajectory file"):
        read_scene_file(tmp_path / "absent.txt")


def test_missing_data_dir_says_how_to_get_it(tmp_path, monkeypatch):
    monkeypatch.delenv(data.ENV_VAR, raising=False)
    with pytest.raises(DataNotFoundError, match="ECAS_MJ_DATA"):
        data.resolve_data_dir(None)
    with pytest.raises(DataNotFoundError, match="no all_data/ folder"):
        data.resolve_data_dir(tmp_path)
    monkeypatch.setenv(data.ENV_VAR, str(tmp_path))
    with pytest.raises(DataNotFoundError, match=f"{data.ENV_VAR}={tmp_path}"):
        data.resolve_data_dir(None)


def test_dense_tracks_keep_every_annotation(tmp_path):
    path = write(tmp_path, "100\t7\t1.0\t2.0\n110\t7\t1.5\t2.5\n130\t3\t-1.0\t0.0\n130\t7\t2.5\t3.5\n")
    scene = read_scene_file(path)
    assert scene.frame0 == 100 and scene.n_steps == 4
    np.testing.assert_array_equal(scene.ped_ids, [3, 7])
    steps, xy = scene.track(7)
    np.testing.assert_array_equal(steps, [0, 1, 3])  # step 2 (frame 120) is a real gap
    np.testing.assert_allclose(xy, [[1.0, 2.0], [1.5, 2.5], [2.5, 3.5]])
    np.testing.assert_array_equal(scene.frame_ids(), [100, 110, 120, 130])


def synthetic_scene(tmp_path: Path) -> Path:
    """Three pedestrians on frames 0..(n-1)*10:
    ped 1: steps 0..24 (25 steps); ped 2: steps 3..22 (exactly 20); ped 3: steps 10..14 (short)."""
    lines = []
    for ped, (first, last) in {1: (0, 24), 2: (3, 22), 3: (10, 14)}.items():
        for k in range(first, last + 1):
            lines.append((k * 10, ped, 0.1 * k + ped, float(ped)))
    lines.sort()
    return write(tmp_path, "".join(f"{f}\t{p}\t{x:.3f}\t{y:.3f}\n" for f, p, x, y in lines))


def test_window_rules(tmp_path):
    scene = read_scene_file(synthetic_scene(tmp_path))
    one = make_windows(scene, min_agents=1)
    # windows start at steps 0..5 (25 steps); ped 1 is an agent in all six
    assert one.n_windows == 6
    np.testing.assert_array_equal(one.start_frame, [0, 10, 20, 30, 40, 50])
    # ped 2 is an agent only in the window starting at step 3
    two = make_windows(scene, min_agents=2)
    assert two.n_windows == 1 and two.start_frame[0] == 30
    assert two.n_agents == 2
    # ped 3 (steps 10..14) is observed in window 3's steps 3..10, so it is a neighbour there
    rows = two.window_slices()[0]
    assert rows.stop - rows.start == 3
    neighbour = ~two.is_agent[rows]
    assert neighbour.sum() == 1
    hist = two.history[rows][neighbour][0]
    assert np.isnan(hist[:7]).all() and not np.isnan(hist[7]).any()  # seen at the last observed step only
    np.testing.assert_allclose(hist[7], [0.1 * 10 + 3, 3.0], atol=1e-9)
    # ground truth of an agent is the next 12 annotations
    agent_rows = np.nonzero(two.is_agent[rows])[0]
    np.testing.assert_allclose(two.future[rows][agent_rows[0], :, 0], 0.1 * np.arange(11, 23) + 1, atol=1e-9)
    # a pedestrian seen only in the predicted part is not in the scene: window 0 has ped 1 and ped 2
    # (ped 2 from step 3), and not ped 3 (first seen at step 10 > 7)
    first = one.window_slices()[0]
    assert first.stop - first.start == 2


def test_min_agents_validation(tmp_path):
    scene = read_scene_file(synthetic_scene(tmp_path))
    with pytest.raises(ValueError, match="at least 1"):
        make_windows(scene, min_agents=0)


def test_short_file_has_no_windows(tmp_path):
    scene = read_scene_file(write(tmp_path, "0\t1\t0\t0\n10\t1\t1\t0\n"))
    assert make_windows(scene).n_windows == 0


def test_scene_names_and_aliases():
    assert data.canonical_scene("zara1") == "crowds_zara01"
    assert data.canonical_scene("univ") == "students003"
    assert data.canonical_scene("biwi_hotel") == "biwi_hotel"
    with pytest.raises(ValueError, match="unknown scene 'mall'"):
        data.canonical_scene("mall")
    assert data.scene_dt("eth", real_time=True) == pytest.approx(0.6667, abs=1e-4)
    assert data.scene_dt("eth") == 0.4 and data.scene_dt("zara1", real_time=True) == 0.4


def test_split_files(data_dir):
    test = data.split_files("univ", "test", data_dir)
    assert [p.name for p in test] == ["students001.txt", "students003.txt"]
    train = data.split_files("univ", "train", data_dir)
    assert "uni_examples_train.txt" in [p.name for p in train]
    assert not any("students00" in p.name for p in train)
    assert len(data.split_files("eth", "val", data_dir)) == 7
    with pytest.raises(ValueError, match="unknown split"):
        data.split_files("mall", "test", data_dir)


def test_real_files_parse_and_train_val_partition_all(data_dir):
    for name in data.SCENES:
        whole = read_scene_file(data_dir / "all_data" / f"{name}.txt")
        train = read_scene_file(data_dir / "train" / f"{name}_train.txt")
        val = read_scene_file(data_dir / "val" / f"{name}_val.txt")
        n = lambda s: int(s.present.sum())  # noqa: E731
        assert n(whole) == n(train) + n(val), name
