"""Render docs/scooter_world.png, the README's picture: zara1 replayed, chase and top cameras, mid-ride.

Run: ``ECAS_MJ_DATA=../shared/datasets/eth_ucy python scripts/render_readme_picture.py``
"""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import mediapy  # noqa: E402

from ecas_mj.sim.drive import DriveConfig, run_drive  # noqa: E402
from ecas_mj.sim.render import RenderConfig, read_video_frame  # noqa: E402

OUT = Path(__file__).resolve().parents[1] / "docs" / "scooter_world.png"


def main() -> int:
    with tempfile.TemporaryDirectory() as tmp:
        video = os.path.join(tmp, "v.mp4")
        cfg = DriveConfig(scene="zara1", t0=0.0, duration=10.0, video=video,
                          render=RenderConfig(width=480, height=360, fps=10, camera="chase+top", crf=12))
        result = run_drive(cfg)
        frame = read_video_frame(video, result.frames // 2)  # mid-ride: the scooter crosses the scene
    OUT.parent.mkdir(parents=True, exist_ok=True)
    mediapy.write_image(OUT, frame)
    print(f"wrote {OUT} ({OUT.stat().st_size / 1024:.0f} KB, {frame.shape[1]}x{frame.shape[0]})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
