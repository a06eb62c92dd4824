"""Video speed: frames rendered and encoded per wall second, the code on the path against an older revision.

    ECAS_MJ_DATA=../shared/datasets/eth_ucy python benchmarks/video.py [--old REV] [--rides crossing students003@80.4s]
        [--repeats 1] [--json runs/video.json]

Each ride (an embedded scenario by name, or a closed-loop benchmark window ``scene@t0`` of
``benchmark_windows(per_scene=10, seed=0)``) runs with the default configuration and its default video
(``video.render``: follow + top views, 480 x 360 each, 20 frames per simulated second), once with the code on
the path ("new") and once with the package as it was at git revision ``--old`` ("old", checked out with
``git worktree`` into a temporary folder), each in its own process, the two alternating; then once without
video. The loop's own timers split the time: ``video_time`` is the wall time spent rendering, drawing the
HUD and handing frames to ffmpeg (``sim.render.VideoRecorder``), so "frames per wall s" is frames over that
time, and "loop with video" is simulated seconds per wall second of the whole ride with its video.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from _table import progress  # noqa: E402  (benchmarks/_table.py; run as python benchmarks/NAME.py)

ROOT = Path(__file__).resolve().parents[1]

CHILD = r"""
import json, sys, tempfile, time
from ecas_mj.config import RunConfig, with_overrides
from ecas_mj.loop import run
from ecas_mj.scenarios import benchmark_windows
name, video = sys.argv[1], sys.argv[2] == "1"
if "@" in name:
    cfg = RunConfig(scenario=next(w for w in benchmark_windows(per_scene=10, seed=0) if w.label() == name))
else:
    cfg = with_overrides(RunConfig(), {"scenario.name": name})
cfg = with_overrides(cfg, {"video.enabled": video})
run(with_overrides(RunConfig(), {"scenario.name": "crossing", "episode.time_limit": 0.5, "video.enabled": False}))
with tempfile.TemporaryDirectory() as tmp:
    wall = time.perf_counter()
    r = run(cfg, video_path=f"{tmp}/video.mp4" if video else None)
    total = time.perf_counter() - wall
    frames = 0
    if video:
        import imageio_ffmpeg
        frames = imageio_ffmpeg.count_frames_and_secs(f"{tmp}/video.mp4")[0]
    w, h = cfg.video.render.width * len(cfg.video.render.camera.split("+")), cfg.video.render.height
print("RESULT " + json.dumps({"sim_s": r.sim_time, "total_wall_s": total, "video_wall_s": r.video_time,
                              "frames": frames, "size": f"{w}x{h}", "outcome": r.outcome}))
"""


def ride(code: Path, name: str, video: bool) -> dict:
    """One ride in a fresh process with ``code`` first on the path."""
    env = dict(os.environ, PYTHONPATH=str(code), MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    out = subprocess.run([sys.executable, "-c", CHILD, name, "1" if video else "0"], env=env, capture_output=True,
                         text=True, cwd=code)
    lines = [x for x in out.stdout.splitlines() if x.startswith("RESULT ")]
    if out.returncode != 0 or not lines:
        raise SystemExit(f"ride {name} ({code}) failed:\n{out.stderr[-2000:]}")
    return json.loads(lines[-1][len("RESULT "):])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--old", default="a8898ba", help="git revision of the old code")
    parser.add_argument("--rides", nargs="+", default=["crossing", "students003@80.4s"])
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    started = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    with tempfile.TemporaryDirectory() as tmp:
        old = Path(tmp) / "old"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(old), args.old], check=True,
                       capture_output=True)
        try:
            results = []
            jobs = [(r, v) for r in args.rides for _ in range(args.repeats) for v in ("old", "new")]
            jobs += [(r, "no video") for r in args.rides]
            for name, version in progress(jobs, "rides"):
                code = old if version == "old" else ROOT
                results.append({"ride": name, "version": version, **ride(code, name, version != "no video")})
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(old)], check=False)
    print(f"\n{started}, old = {args.old}\n")
    print("| ride | code | frame size | frames | video wall [ms / frame] | frames per wall s | simulated s of video "
          "per wall s | ride with video [x real time] | outcome |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for name in args.rides:
        for version in ("old", "new", "no video"):
            rows = [r for r in results if r["ride"] == name and r["version"] == version]
            if not rows:
                continue
            frames = np.mean([r["frames"] for r in rows])
            vwall = np.mean([r["video_wall_s"] for r in rows])
            rtf = np.mean([r["sim_s"] / r["total_wall_s"] for r in rows])
            if version == "no video":
                print(f"| {name} | new, no video | - | - | - | - | - | {rtf:.2f} | {rows[0]['outcome']} |")
                continue
            print(f"| {name} | {version} | {rows[0]['size']} | {frames:.0f} | {1e3 * vwall / frames:.1f} | "
                  f"{frames / vwall:.1f} | {np.mean([r['sim_s'] for r in rows]) / vwall:.2f} | {rtf:.2f} | "
                  f"{rows[0]['outcome']} |")
    if args.json:
        Path(args.json).write_text(json.dumps({"started": started, "old": args.old, "results": results}, indent=1))


if __name__ == "__main__":
    main()
