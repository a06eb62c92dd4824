"""Headless rendering (EGL) of the world to frames and MP4, with overlay markers.

``SceneRenderer`` wraps ``mujoco.Renderer`` with the CPU-friendly settings measured in
TOOLCHAIN_NOTES (no multisampling, no shadows, no reflections: about 10x faster on llvmpipe).
Markers (a predicted trajectory, a planned path, a goal) are extra geoms appended to the
renderer's ``mjvScene`` after ``update_scene``; they are drawn only, never simulated. Paths and dots are
opaque by default: on llvmpipe a translucent geom goes through the sorted blending pass, about 1.6x the
cost, and a crowd's predictions are a thousand dots. A frame of several views updates the scene and adds
the markers once, then only moves the camera for each view; the first view leaves out the markers outside it.
``VideoWriter`` streams frames to MP4 through mediapy with imageio-ffmpeg's ffmpeg binary.
Set ``MUJOCO_GL=egl`` before MuJoCo is first imported (the CLI and tests do).
"""

from __future__ import annotations

import functools
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402


@dataclass(frozen=True)
class RenderConfig:
    """Frame size, rate and the camera."""

    width: int = 640  # px
    height: int = 480  # px
    fps: float = 30.0  # frames per second of a video
    camera: str = "chase"  # a named camera ("chase", "top"), "follow" (behind the rider, turning with it),
    # or several joined by "+" ("chase+top": side by side, the frame is that many widths wide)
    shadows: bool = False  # about 10x slower on a CPU when True
    reflections: bool = False  # floor reflections (slower on a CPU)
    follow_distance: float = 4.5  # m, "follow" camera distance from the rider
    follow_elevation: float = -22.0  # deg, "follow" camera elevation (negative = looking down)
    follow_height: float = 0.9  # m, "follow" camera look-at height above the rear axle point
    crf: int = 20  # H.264 quality (lower = better, bigger file)
    preset: str = "veryfast"  # x264's speed preset: "veryfast" at crf 20 has the PSNR of "medium" (x264's own
    # default) at crf 23 at half ffmpeg's CPU a frame (a third larger file; BENCHMARKS.md, "Video speed")


@dataclass
class Overlay:
    """Markers to draw on top of the physics scene: filled by the loop, consumed by a render call."""

    paths: list = field(default_factory=list)  # (points (K, 2|3) [m], rgba, width [m])
    points: list = field(default_factory=list)  # (points (K, 2|3) [m], rgba, radius [m])
    goals: list = field(default_factory=list)  # (xy (2,) [m], rgba, radius [m])

    def add_path(self, points, rgba=(0.1, 0.4, 1.0, 1.0), width: float = 0.04) -> "Overlay":
        """A polyline (e.g. the planned path), drawn as capsules just above the ground."""
        self.paths.append((np.asarray(points, float), tuple(rgba), float(width)))
        return self

    def add_points(self, points, rgba=(1.0, 0.5, 0.0, 1.0), radius: float = 0.06) -> "Overlay":
        """Dots (e.g. a predicted trajectory, NaN rows skipped)."""
        self.points.append((np.asarray(points, float), tuple(rgba), float(radius)))
        return self

    def add_goal(self, xy, rgba=(0.1, 0.8, 0.2, 0.6), radius: float = 0.5) -> "Overlay":
        """A goal disc with a pole."""
        self.goals.append((np.asarray(xy, float), tuple(rgba), float(radius)))
        return self


_IDENTITY = np.eye(3).ravel()


def _lift(points: np.ndarray, z: float) -> np.ndarray:
    if points.ndim != 2 or points.shape[1] not in (2, 3):
        raise ValueError(f"overlay points must be (K, 2) or (K, 3), got {points.shape}")
    if points.shape[1] == 2:
        return np.column_stack([points, np.full(len(points), z)])
    return points


def overlay_geoms(overlay: Overlay, z: float = 0.03) -> tuple[list, np.ndarray, np.ndarray]:
    """The overlay's geoms in drawing order, each (type, size, pos, rgba, connector ends or None), and a bounding
    sphere of each: centres (K, 3) [m] and radii (K,) [m]."""
    capsule, sphere, cylinder = mujoco.mjtGeom.mjGEOM_CAPSULE, mujoco.mjtGeom.mjGEOM_SPHERE, mujoco.mjtGeom.mjGEOM_CYLINDER
    zero = np.zeros(3)
    geoms, centres, radii = [], [np.zeros((0, 3))], [np.zeros(0)]
    for pts, rgba, width in overlay.paths:
        p = _lift(pts, z)
        colour = np.asarray(rgba, np.float32)
        ok = np.isfinite(p[:-1]).all(axis=1) & np.isfinite(p[1:]).all(axis=1) & (np.abs(p[1:] - p[:-1]).max(axis=1) > 1e-8)
        a, b = p[:-1][ok], p[1:][ok]
        geoms += [(capsule, zero, zero, colour, (width / 2, a[i], b[i])) for i in range(len(a))]
        centres.append((a + b) / 2)
        radii.append(np.linalg.norm(b - a, axis=1) / 2 + width / 2)
    for pts, rgba, radius in overlay.points:
        p = _lift(pts, z + radius)
        p = p[np.isfinite(p).all(axis=1)]
        colour, size = np.asarray(rgba, np.float32), np.array([radius, 0.0, 0.0])
        geoms += [(sphere, size, q, colour, None) for q in p]
        centres.append(p)
        radii.append(np.full(len(p), radius))
    for xy, rgba, radius in overlay.goals:
        colour = np.asarray(rgba, np.float32)
        disc, pole = np.array([xy[0], xy[1], 0.01]), np.array([xy[0], xy[1], 0.75])
        geoms += [(cylinder, np.array([radius, radius, 0.01]), disc, colour, None),
                  (cylinder, np.array([0.03, 0.03, 0.75]), pole, colour, None)]
        centres.append(np.array([disc, pole]))
        radii.append(np.array([radius + 0.01, 0.76]))
    return geoms, np.concatenate(centres), np.concatenate(radii)


def in_view(camera: mujoco.MjvGLCamera, aspect: float, centres: np.ndarray, radii: np.ndarray,
            margin: float = 0.05) -> np.ndarray:
    """(K,) bool: which spheres may show in a perspective GL camera's view (width / height ``aspect``), with
    ``margin`` [m] to spare (an orthographic camera: all of them)."""
    if camera.orthographic or not len(centres):
        return np.ones(len(centres), bool)
    forward, up = np.asarray(camera.forward, float), np.asarray(camera.up, float)
    right = np.cross(forward, up)
    rel = centres - np.asarray(camera.pos, float)
    depth, across, height = rel @ forward, rel @ right, rel @ up
    near = camera.frustum_near
    half_w = camera.frustum_width if camera.frustum_width > 0 else 0.5 * aspect * (camera.frustum_top - camera.frustum_bottom)
    slope_x = (abs(camera.frustum_center) + half_w) / near  # half the view's width (height) a metre ahead
    slope_y = max(abs(camera.frustum_bottom), abs(camera.frustum_top)) / near
    reach = radii + margin
    return ((depth > near - reach) & (np.abs(across) - slope_x * depth <= reach * math.hypot(1.0, slope_x))
            & (np.abs(height) - slope_y * depth <= reach * math.hypot(1.0, slope_y)))


def add_geoms(scene: mujoco.MjvScene, geoms: list, which=None) -> int:
    """Append ``geoms`` (``overlay_geoms``; with ``which``, those of its indices) to an mjvScene, in order, until
    the scene is full; returns how many were added."""
    start = scene.ngeom
    for i in range(len(geoms)) if which is None else which:
        if scene.ngeom >= scene.maxgeom:
            break
        kind, size, pos, rgba, ends = geoms[i]
        g = scene.geoms[scene.ngeom]
        scene.ngeom += 1
        mujoco.mjv_initGeom(g, kind, size, pos, _IDENTITY, rgba)
        if ends is not None:
            mujoco.mjv_connector(g, kind, *ends)
    return scene.ngeom - start


def draw_overlay(scene: mujoco.MjvScene, overlay: Overlay, z: float = 0.03) -> int:
    """Append the overlay's markers to an mjvScene; returns how many geoms were added (until the scene is full)."""
    return add_geoms(scene, overlay_geoms(overlay, z)[0])


class SceneRenderer:
    """Renders a world's model/data to RGB frames (H, W, 3) uint8."""

    def __init__(self, model: mujoco.MjModel, config: RenderConfig = RenderConfig(), max_geom: int = 4000):
        off_w, off_h = int(model.vis.global_.offwidth), int(model.vis.global_.offheight)
        if config.width > off_w or config.height > off_h:
            raise ValueError(f"render size {config.width}x{config.height} exceeds the model's offscreen buffer "
                             f"{off_w}x{off_h} (WorldConfig.offscreen_size)")
        self.model = model
        self.config = config
        self._renderer = mujoco.Renderer(model, height=config.height, width=config.width, max_geom=max_geom)
        flags = self._renderer.scene.flags
        flags[mujoco.mjtRndFlag.mjRND_SHADOW] = int(config.shadows)
        flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = int(config.reflections)
        self._follow = mujoco.MjvCamera()
        self._follow.type = mujoco.mjtCamera.mjCAMERA_FREE
        self._follow.distance = config.follow_distance
        self._follow.elevation = config.follow_elevation
        self._follow_yaw = None
        self._fixed: dict[str, mujoco.MjvCamera] = {}  # named camera -> its MjvCamera

    @property
    def scene(self) -> mujoco.MjvScene:
        return self._renderer.scene

    def _camera(self, data: mujoco.MjData, camera: str, ego=None) -> mujoco.MjvCamera:
        """The MjvCamera of a named camera (made once per name) or of the follow camera (moved to the ego)."""
        if camera != "follow":
            if camera not in self._fixed:
                cam_id = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
                if cam_id < 0:
                    names = [self.model.camera(i).name for i in range(self.model.ncam)]
                    raise ValueError(f"no camera {camera!r} in the model; cameras: {names} or 'follow'")
                view = mujoco.MjvCamera()
                view.type, view.fixedcamid = mujoco.mjtCamera.mjCAMERA_FIXED, cam_id
                self._fixed[camera] = view
            return self._fixed[camera]
        if ego is None:
            raise ValueError("the 'follow' camera needs the ego state (render(..., ego=world.ego_state()))")
        # low-pass the heading so the view does not swing with every steering correction
        if self._follow_yaw is None:
            self._follow_yaw = ego.yaw
        self._follow_yaw += 0.15 * math.remainder(ego.yaw - self._follow_yaw, 2 * math.pi)
        self._follow.lookat[:] = [ego.x, ego.y, self.config.follow_height]
        self._follow.azimuth = math.degrees(self._follow_yaw)
        return self._follow

    def frame_size(self, camera: str | None = None) -> tuple[int, int]:
        """(width, height) [px] of the frames ``render`` returns for ``camera``."""
        n = len((camera or self.config.camera).split("+"))
        return self.config.width * n, self.config.height

    def render(self, data: mujoco.MjData, camera: str | None = None, overlay: Overlay | None = None, ego=None) -> np.ndarray:
        """One frame (H, W, 3) uint8 from ``camera`` (default: the config's) with the overlay's markers drawn in.
        Several views ("a+b"): the scene and its markers are built once, each view only moves the camera. The
        first view leaves out the markers wholly outside it (the follow view of a crowd sees a fifth of its
        predicted dots; llvmpipe's cost is per geom drawn): the same pixels."""
        views = []
        names = (camera or self.config.camera).split("+")
        scene = self._renderer.scene
        for k, name in enumerate(names):
            cam = self._camera(data, name, ego)
            if k == 0:
                self._renderer.update_scene(data, camera=cam)
                if overlay is not None:  # the first view's markers first; the others' after, left out of its view
                    geoms, centres, radii = overlay_geoms(overlay)
                    seen = in_view(scene.camera[0], self.config.width / self.config.height, centres, radii)
                    add_geoms(scene, geoms, np.flatnonzero(seen))
                    first = scene.ngeom
                    if len(names) > 1:
                        add_geoms(scene, geoms, np.flatnonzero(~seen))
                    every, scene.ngeom = scene.ngeom, first
            else:
                if overlay is not None:
                    scene.ngeom = every
                mujoco.mjv_updateCamera(self.model, data, cam, scene)
                mujoco.mjv_makeLights(self.model, data, scene)  # the headlight follows the camera
            views.append(self._renderer.render())
        return views[0] if len(views) == 1 else np.concatenate(views, axis=1)

    def close(self) -> None:
        self._renderer.close()

    def __enter__(self) -> "SceneRenderer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


LEGEND = (("plan", (0.1, 0.4, 1.0)), ("predictions", (1.0, 0.5, 0.0)), ("footprint", (0.9, 0.1, 0.9)),
          ("goal", (0.1, 0.8, 0.2)), ("contact", (1.0, 0.0, 0.0)))  # the overlay colours (Overlay calls in the loop)


@functools.lru_cache(maxsize=8)
def _hud_font(size: int):
    """The HUD's font at ``size`` px (DejaVu Sans, else PIL's default), loaded once."""
    from PIL import ImageFont

    try:
        return ImageFont.truetype("DejaVuSans.ttf", size)
    except OSError:
        return ImageFont.load_default()


@functools.lru_cache(maxsize=8)
def _legend_stamp(size: int, legend: tuple) -> np.ndarray:
    """(h, w, 4) uint8 RGBA: the HUD's legend (a swatch and a name per overlay colour) on a clear background."""
    from PIL import Image, ImageDraw

    font = _hud_font(size)
    width = size + 8 + max(int(ImageDraw.Draw(Image.new("RGBA", (1, 1))).textlength(name, font=font)) for name, _ in legend)
    image = Image.new("RGBA", (width + 4, (size + 6) * len(legend)), (0, 0, 0, 0))
    draw = ImageDraw.Draw(image)
    y = 0
    for name, rgb in legend:
        colour = tuple(int(255 * c) for c in rgb) + (255,)
        draw.rectangle((0, y + 2, size - 2, y + size), fill=colour, outline=(0, 0, 0, 255))
        draw.text((size + 4, y), name, fill=(255, 255, 255, 255), font=font, stroke_width=2, stroke_fill=(0, 0, 0, 255))
        y += size + 6
    return np.asarray(image)


def draw_hud(frame: np.ndarray, lines: list[str], alert: str | None = None, legend=LEGEND) -> np.ndarray:
    """The frame with text drawn on it: ``lines`` top left, the legend bottom left, and, with ``alert``
    ("contact" or "near miss"), a red (contact) or amber border and the word top right."""
    from PIL import Image, ImageDraw

    image = Image.fromarray(frame)
    draw = ImageDraw.Draw(image)
    size = max(12, frame.shape[0] // 24)
    font = _hud_font(size)
    x, y = 8, 6
    for line in lines:
        draw.text((x, y), line, fill=(255, 255, 255), font=font, stroke_width=2, stroke_fill=(0, 0, 0))
        y += size + 4
    stamp = _legend_stamp(size, tuple(legend))  # the same every frame: drawn once, blended in
    y = frame.shape[0] - stamp.shape[0] - 4
    if 0 <= y and x + stamp.shape[1] <= frame.shape[1]:
        under = np.asarray(image.crop((x, y, x + stamp.shape[1], y + stamp.shape[0])), dtype=np.float32)
        alpha = stamp[..., 3:].astype(np.float32) / 255.0
        image.paste(Image.fromarray((under * (1.0 - alpha) + stamp[..., :3] * alpha + 0.5).astype(np.uint8)), (x, y))
    if alert is not None:
        colour = (255, 0, 0) if alert == "contact" else (255, 170, 0)
        w, h = image.size
        for k in range(4):
            draw.rectangle((k, k, w - 1 - k, h - 1 - k), outline=colour)
        label = alert.upper()
        box = draw.textbbox((0, 0), label, font=font)
        draw.text((w - (box[2] - box[0]) - 10, 6), label, fill=colour, font=font, stroke_width=2, stroke_fill=(0, 0, 0))
    return np.asarray(image)


def _use_bundled_ffmpeg() -> None:
    import imageio_ffmpeg
    import mediapy

    mediapy.set_ffmpeg(imageio_ffmpeg.get_ffmpeg_exe())


class VideoWriter:
    """Streams RGB frames to an H.264 MP4 (context manager)."""

    def __init__(self, path: str | os.PathLike, width: int, height: int, fps: float, crf: int = RenderConfig.crf,
                 preset: str = RenderConfig.preset):
        import mediapy

        _use_bundled_ffmpeg()
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._writer = mediapy.VideoWriter(self.path, shape=(height, width), fps=fps, crf=crf,
                                           ffmpeg_args=["-preset", preset])
        self.frames = 0

    def __enter__(self) -> "VideoWriter":
        self._writer.__enter__()
        return self

    def add(self, frame: np.ndarray) -> None:
        self._writer.add_image(frame)
        self.frames += 1

    def __exit__(self, *exc) -> None:
        self._writer.__exit__(*exc)


class VideoRecorder:
    """The one video path of every command: a renderer and an MP4 writer, one ``frame`` per call, and the
    wall and CPU time spent rendering and encoding (what the real-time factors leave out)."""

    def __init__(self, model, config: RenderConfig, path: str | os.PathLike):
        self.renderer = SceneRenderer(model, config)
        width, height = self.renderer.frame_size()
        self.writer = VideoWriter(path, width, height, config.fps, config.crf, config.preset)
        self.writer.__enter__()
        self.path = self.writer.path
        self.wall_s = self.cpu_s = 0.0
        self.frames = 0  # written so far

    def frame(self, data, overlay: "Overlay | None" = None, ego=None, draw=None) -> None:
        """Render one frame, ``draw(image) -> image`` on it if given (a HUD), and write it."""
        wall, cpu = time.perf_counter(), time.process_time()
        image = self.renderer.render(data, overlay=overlay, ego=ego)
        self.writer.add(draw(image) if draw is not None else image)
        self.frames += 1
        self.wall_s += time.perf_counter() - wall
        self.cpu_s += time.process_time() - cpu

    def close(self) -> None:
        if self.writer is None:
            return
        wall = time.perf_counter()
        self.writer.__exit__(None, None, None)
        self.renderer.close()
        self.writer = None
        self.wall_s += time.perf_counter() - wall

    def __enter__(self) -> "VideoRecorder":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def write_video(path: str | os.PathLike, frames, fps: float, crf: int = RenderConfig.crf,
                preset: str = RenderConfig.preset) -> Path:
    """Write a list of (H, W, 3) uint8 frames to MP4."""
    frames = list(frames)
    if not frames:
        raise ValueError(f"{path}: no frames to write")
    h, w = frames[0].shape[:2]
    with VideoWriter(path, w, h, fps, crf, preset) as out:
        for f in frames:
            out.add(f)
    return Path(path)


def read_video_frame(path: str | os.PathLike, index: int = 0) -> np.ndarray:
    """Frame ``index`` of a video (imageio-ffmpeg's reader: mediapy.read_video fails with imageio-ffmpeg 0.8)."""
    import imageio_ffmpeg

    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    w, h = meta["size"]
    try:
        for i, raw in enumerate(reader):
            if i == index:
                return np.frombuffer(raw, dtype=np.uint8).reshape(h, w, 3).copy()
    finally:
        reader.close()
    raise IndexError(f"{path}: has fewer than {index + 1} frames")
