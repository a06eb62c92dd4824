"""ecas_mj: an active collision-avoidance system for e-scooters among pedestrians, in MuJoCo."""

import os as _os

# Headless rendering through EGL unless the user chose otherwise; must precede any mujoco import
# (otherwise MuJoCo's GLFW backend warns about a missing DISPLAY).
_os.environ.setdefault("MUJOCO_GL", "egl")

__version__ = "0.1.0"
