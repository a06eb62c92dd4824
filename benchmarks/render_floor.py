"""The renderer's floor: what one view costs MuJoCo's renderer on this machine (llvmpipe through EGL on a CPU).

    ECAS_MJ_DATA=../shared/datasets/eth_ucy python benchmarks/render_floor.py [--threads unset 0 1 2] [--rounds 3]
        [--ride students003@80.4s] [--frame 50] [--frames 20] [--size 480 360] [--json runs/render_floor.json]

Three scenes, each at ``--size`` a view: "empty" (a model of one plane and one box), "arena" (a ride's world,
scooter and rider, without its pedestrians or overlay; also "arena, floor grid 0.05 m", its floor's render grid
as it was before, ``sim/world.py``) and "crowd" (the same frame of the ride with its pedestrians and the loop's
overlay: plan, predicted dots, footprint, goal). The ride runs with its video to frame ``--frame`` (the frames
before are neither rendered nor written) and its state is kept (``copy.copy`` of MjData, the loop's Overlay).
Each view is timed as ``mjr_render`` + reading the pixels, ``--frames`` times, in two ways:
``mujoco.Renderer.render`` (which also flips the image into a new array) and a raw ``MjrContext``
(``mjr_render`` + ``mjr_readPixels`` into a kept buffer); the scene's update (``mjv_updateScene`` and the
overlay's geoms) apart; and the frame of two views (follow + top) as the loop renders it
(``SceneRenderer.render``) and in one pass (two viewports of one 2w x h buffer, one read of the pixels). Last,
the loop's whole video path on the crowd frame (``VideoRecorder.frame``: the views, the HUD, the frame written
to ffmpeg) and ffmpeg's CPU a frame. ``LP_NUM_THREADS`` (llvmpipe's rasteriser threads, read when the first GL
display is made) is set per child process: "unset" leaves llvmpipe's default (one per core), 0 rasterises in
the calling thread; the settings alternate, ``--rounds`` children each, and a cell is the median / the fastest
of all their frames.
"""

from __future__ import annotations

import argparse
import json
import os
import pickle
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

EMPTY = """<mujoco><visual><global offwidth="1280" offheight="720"/><quality offsamples="0"/></visual>
<worldbody><light directional="true" pos="0 0 5" dir="0 0 -1"/><geom type="plane" size="5 5 0.1" rgba=".6 .6 .6 1"/>
<geom type="box" pos="0 0 0.5" size="0.5 0.5 0.5" rgba=".8 .3 .3 1"/>
<camera name="top" pos="0 0 12" xyaxes="1 0 0 0 1 0" fovy="45"/></worldbody></mujoco>"""


def snapshot(ride: str, frame: int, path: Path) -> None:
    """Run ``ride`` with its video to frame ``frame`` and pickle its model, data, overlay and ego state there."""
    import copy

    from ecas_mj import loop
    from ecas_mj.config import RunConfig, with_overrides
    from ecas_mj.scenarios import benchmark_windows
    from ecas_mj.sim import render

    if "@" in ride:
        cfg = RunConfig(scenario=next(w for w in benchmark_windows(per_scene=10, seed=0) if w.label() == ride))
    else:
        cfg = with_overrides(RunConfig(), {"scenario.name": ride})

    class Taken(Exception):
        pass

    def frame_at(self, data, overlay=None, ego=None, draw=None):
        if self.frames == frame:
            raise Taken(self.renderer.model, copy.copy(data), overlay, ego)
        self.frames += 1  # the frames before: neither rendered nor written

    render.VideoRecorder.frame = frame_at
    with tempfile.TemporaryDirectory() as tmp:
        try:
            loop.run(cfg, video_path=f"{tmp}/video.mp4")
        except Taken as taken:
            model, data, overlay, ego = taken.args
        else:
            raise SystemExit(f"{ride} ended before video frame {frame}")
    path.write_bytes(pickle.dumps({"model": model, "data": data, "overlay": overlay, "ego": ego,
                                   "camera": cfg.video.render.camera}))


def child(snap: Path, frames: int, width: int, height: int) -> dict:
    """Every measurement's times [ms] (a list of ``frames``) in this process (its LP_NUM_THREADS already set)."""
    import mujoco
    import numpy as np

    import resource

    from ecas_mj.sim.render import RenderConfig, SceneRenderer, VideoRecorder, draw_hud, draw_overlay

    state = pickle.loads(snap.read_bytes())
    model, data, overlay, ego = state["model"], state["data"], state["overlay"], state["ego"]
    empty = mujoco.MjModel.from_xml_string(EMPTY)
    empty_data = mujoco.MjData(empty)
    mujoco.mj_forward(empty, empty_data)
    mujoco.mj_forward(model, data)
    floor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    grid = float(model.geom_size[floor, 2])
    views = state["camera"].split("+")
    out = {}

    def times_ms(fn) -> list:
        fn()  # warm
        times = []
        for _ in range(frames):
            t = time.perf_counter()
            fn()
            times.append((time.perf_counter() - t) * 1e3)
        return times

    cfg = RenderConfig(width=width, height=height, camera=state["camera"])
    for scene_name in ("empty", "arena, floor grid 0.05 m", "arena", "crowd"):
        m, d = (empty, empty_data) if scene_name == "empty" else (model, data)
        names = ["top", "top"] if scene_name == "empty" else views
        peds, marks = int(scene_name == "crowd"), overlay if scene_name == "crowd" else None
        if m is model:  # the plane's render grid is read when the context is made
            model.geom_size[floor, 2] = 0.05 if "0.05" in scene_name else grid
        with SceneRenderer(m, cfg) as r:
            inner = r._renderer
            opt = inner._scene_option
            opt.geomgroup[1] = peds  # the pedestrians are geom group 1
            cams = [r._camera(d, name, ego) for name in names]
            for k, cam in enumerate(cams):
                mujoco.mjv_updateScene(m, d, opt, None, cam, mujoco.mjtCatBit.mjCAT_ALL, inner.scene)
                if marks is not None:
                    draw_overlay(inner.scene, marks)
                out[f"{scene_name}: geoms"] = inner.scene.ngeom
                out[f"{scene_name}: view {names[k]}, mujoco.Renderer.render"] = times_ms(inner.render)
                rect = mujoco.MjrRect(0, 0, width, height)
                buf = np.empty((height, width, 3), np.uint8)

                def raw():
                    mujoco.mjr_render(rect, inner.scene, inner._mjr_context)
                    mujoco.mjr_readPixels(buf, None, rect, inner._mjr_context)

                out[f"{scene_name}: view {names[k]}, raw MjrContext"] = times_ms(raw)
            if m is empty:
                continue

            def update():
                mujoco.mjv_updateScene(m, d, opt, None, cams[0], mujoco.mjtCatBit.mjCAT_ALL, inner.scene)
                if marks is not None:
                    draw_overlay(inner.scene, marks)

            out[f"{scene_name}: scene update (+ overlay)"] = times_ms(update)
            out[f"{scene_name}: frame of {len(views)} views, SceneRenderer.render"] = times_ms(
                lambda: r.render(d, overlay=marks, ego=ego))
        # the views in one pass: two viewports of one buffer, one read
        with mujoco.Renderer(m, height=height, width=len(views) * width, max_geom=4000) as wide:
            scn, ctx, opt = wide.scene, wide._mjr_context, wide._scene_option
            scn.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = scn.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
            opt.geomgroup[1] = peds
            rects = [mujoco.MjrRect(k * width, 0, width, height) for k in range(len(views))]
            whole = mujoco.MjrRect(0, 0, len(views) * width, height)
            buf = np.empty((height, len(views) * width, 3), np.uint8)

            def one_pass():
                for k, cam in enumerate(cams):
                    if k == 0:
                        mujoco.mjv_updateScene(m, d, opt, None, cam, mujoco.mjtCatBit.mjCAT_ALL, scn)
                        if marks is not None:
                            draw_overlay(scn, marks)
                    else:
                        mujoco.mjv_updateCamera(m, d, cam, scn)
                        mujoco.mjv_makeLights(m, d, scn)
                    mujoco.mjr_render(rects[k], scn, ctx)
                mujoco.mjr_readPixels(buf, None, whole, ctx)

            out[f"{scene_name}: frame of {len(views)} views, one pass (viewports, one read)"] = times_ms(one_pass)
    model.geom_size[floor, 2] = grid
    # the loop's whole video path: both views, the HUD and the frame handed to ffmpeg (its CPU: the encoder's)
    with tempfile.TemporaryDirectory() as tmp, VideoRecorder(model, cfg, Path(tmp) / "video.mp4") as video:
        hud = ["t 12.34 s   10.8 km/h (3.00 m/s)", "closest body 1.23 m", "contacts 0"]
        children = resource.getrusage(resource.RUSAGE_CHILDREN)
        out["crowd: VideoRecorder.frame (views, HUD, ffmpeg)"] = times_ms(
            lambda: video.frame(data, overlay=overlay, ego=ego, draw=lambda image: draw_hud(image, hud)))
        video.close()
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        out["crowd: ffmpeg's CPU a frame"] = [1e3 * (after.ru_utime + after.ru_stime - children.ru_utime
                                                     - children.ru_stime) / (frames + 1)]
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--threads", nargs="+", default=["unset", "0", "1", "2"])
    parser.add_argument("--rounds", type=int, default=3, help="child processes per setting, the settings alternating")
    parser.add_argument("--ride", default="students003@80.4s")
    parser.add_argument("--frame", type=int, default=50)
    parser.add_argument("--frames", type=int, default=20)
    parser.add_argument("--size", type=int, nargs=2, default=[480, 360])
    parser.add_argument("--json", default=None)
    parser.add_argument("--child", default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        print("RESULT " + json.dumps(child(Path(args.child), args.frames, *args.size)))
        return
    started = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    with tempfile.TemporaryDirectory() as tmp:
        snap = Path(tmp) / "snapshot.pkl"
        snapshot(args.ride, args.frame, snap)
        results = {t: {} for t in args.threads}
        for _ in range(args.rounds):
            for threads in args.threads:
                env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
                env.pop("LP_NUM_THREADS", None)
                if threads != "unset":
                    env["LP_NUM_THREADS"] = threads
                cmd = [sys.executable, __file__, "--child", str(snap), "--frames", str(args.frames), "--size",
                       *map(str, args.size)]
                out = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=ROOT)
                lines = [x for x in out.stdout.splitlines() if x.startswith("RESULT ")]
                if out.returncode != 0 or not lines:
                    raise SystemExit(f"child (LP_NUM_THREADS={threads}) failed:\n{out.stderr[-2000:]}")
                for key, value in json.loads(lines[-1][len("RESULT "):]).items():
                    results[threads][key] = value if isinstance(value, int) else results[threads].get(key, []) + value
    print(f"\n{started}, {args.ride} video frame {args.frame}, {args.size[0]} x {args.size[1]} a view; median / "
          f"fastest of {args.rounds} x {args.frames} [ms]\n")
    keys = list(results[args.threads[0]])
    print("| measured | " + " | ".join(f"LP_NUM_THREADS={t}" for t in args.threads) + " |")
    print("| --- |" + " --- |" * len(args.threads))
    for key in keys:
        cells = [results[t][key] for t in args.threads]
        print(f"| {key} | " + " | ".join(str(c) if isinstance(c, int) else f"{np.median(c):.1f} / {np.min(c):.1f}"
                                         for c in cells) + " |")
    if args.json:
        Path(args.json).write_text(json.dumps({"started": started, "args": vars(args), "results": results}, indent=1))


if __name__ == "__main__":
    main()
