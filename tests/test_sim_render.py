"""Headless rendering: frames are not blank, overlays draw, videos write; the replay CLI end to end."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from ecas_mj.sim.render import Overlay, RenderConfig, SceneRenderer, read_video_frame, write_video  # noqa: E402
from ecas_mj.sim.world import build_world  # noqa: E402


@pytest.fixture(scope="module")
def world():
    w = build_world((-2.0, -3.0, 10.0, 3.0), n_pedestrians=2)
    w.reset_scooter(0.0, 0.0, 0.0, speed=2.0)
    w.set_pedestrians(np.array([[4.0, 1.0], [6.0, -1.0]]), np.array([np.pi, 0.0]), np.array([True, True]))
    import mujoco

    mujoco.mj_forward(w.model, w.data)
    return w


@pytest.mark.parametrize("camera", ["chase", "top", "follow", "chase+top"])
def test_frames_are_not_blank(world, camera):
    with SceneRenderer(world.model, RenderConfig(width=320, height=240)) as r:
        img = r.render(world.data, camera, ego=world.ego_state())
        assert img.shape == (240, 320 * len(camera.split("+")), 3) and img.dtype == np.uint8
        assert img.std() > 15.0


@pytest.mark.parametrize("cameras", ["chase+top", "follow+top", "top+chase"])
def test_a_frame_of_several_views_is_the_views_side_by_side(world, cameras):
    """The scene and markers are built once per frame and each further view only moves the camera (and the
    headlight with it): the frame is, to the pixel, each view rendered on its own."""
    overlay = Overlay().add_path([[0, 0], [3, 1], [6, 0]]).add_points([[2, -1], [2.5, -1]]).add_goal([8, 0])
    with SceneRenderer(world.model, RenderConfig(width=160, height=120)) as r:
        ego = world.ego_state()
        for _ in range(2):  # a second frame: nothing is carried over from the first
            both = r.render(world.data, cameras, overlay=overlay, ego=ego)
            alone = [r.render(world.data, name, overlay=overlay, ego=ego) for name in cameras.split("+")]
            np.testing.assert_array_equal(both, np.concatenate(alone, axis=1))


def test_a_view_leaves_out_only_markers_it_cannot_see(world):
    """The first view draws only the markers inside its frustum: the same pixels as with every marker drawn."""
    from ecas_mj.sim.render import draw_overlay

    xy = np.stack(np.meshgrid(np.linspace(-10, 10, 21), np.linspace(-8, 8, 17)), axis=-1).reshape(-1, 2)
    overlay = Overlay().add_points(xy).add_path([[-2, -2], [-1, -2.5], [9, 2]]).add_goal([-1.5, 2.5])
    with SceneRenderer(world.model, RenderConfig(width=160, height=120, camera="follow")) as r:
        ego = world.ego_state()
        culled = r.render(world.data, overlay=overlay, ego=ego)
        drawn = r.scene.ngeom
        r._renderer.update_scene(world.data, camera=r._camera(world.data, "follow", ego))
        every = r.scene.ngeom + draw_overlay(r.scene, overlay)
        assert drawn < every - 100  # the markers behind the rider and beside the view are left out
        np.testing.assert_array_equal(culled, r._renderer.render())


def test_overlay_markers_are_drawn(world):
    overlay = Overlay().add_path([[0, 0], [3, 1], [6, 0]]).add_points([[2, -1], [2.5, -1], [np.nan, np.nan]]).add_goal([8, 0])
    with SceneRenderer(world.model, RenderConfig(width=320, height=240, camera="top")) as r:
        plain = r.render(world.data).astype(int)
        n_before = r.scene.ngeom
        marked = r.render(world.data, overlay=overlay).astype(int)
        assert r.scene.ngeom == n_before + 2 + 2 + 2  # 2 path segments, 2 finite points, goal disc + pole
    assert np.abs(marked - plain).sum(axis=2).astype(bool).mean() > 0.002


def test_video_round_trip(world, tmp_path):
    with SceneRenderer(world.model, RenderConfig(width=320, height=240)) as r:
        frames = [r.render(world.data) for _ in range(3)]
    path = write_video(tmp_path / "v.mp4", frames, fps=10)
    back = read_video_frame(path, 2)
    assert back.shape == frames[0].shape
    assert np.abs(back.astype(int) - frames[2].astype(int)).mean() < 8.0  # H.264 is lossy


def test_replay_cli_writes_a_video(data_dir, tmp_path):
    from ecas_mj.cli import main

    out = tmp_path / "zara1.mp4"
    rc = main(["replay", "--scene", "zara1", "--t0", "0", "--duration", "1", "--video", str(out),
               "--width", "320", "--height", "240", "--fps", "10", "--data-dir", str(data_dir)])
    assert rc == 0 and out.is_file()
    frame = read_video_frame(out, 5)
    assert frame.shape == (240, 640, 3) and frame.std() > 15.0


def test_hud_draws_the_legend_and_the_alert():
    from ecas_mj.sim.render import LEGEND, draw_hud

    frame = np.full((240, 320, 3), 90, np.uint8)
    plain = draw_hud(frame, ["t 1.00 s"])
    assert plain.shape == frame.shape and plain.dtype == np.uint8
    corner = plain[120:, :120].reshape(-1, 3).astype(int)
    for _, rgb in LEGEND:  # every swatch's colour in the bottom-left corner
        assert (np.abs(corner - np.array(rgb) * 255).max(axis=1) <= 2).any()
    assert (plain[:, 200:] == 90).all()  # nothing on the right without an alert
    contact = draw_hud(frame, ["t 1.00 s"], "contact")
    assert (contact[0, :] == [255, 0, 0]).all() and (contact[:, -1] == [255, 0, 0]).all()
