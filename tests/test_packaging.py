"""The package as users get it: a wheel built from the checkout, installed elsewhere, runs from outside it."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_a_wheel_installed_outside_the_checkout_runs_and_tracks(tmp_path):
    wheels, target, work = tmp_path / "wheels", tmp_path / "site", tmp_path / "work"
    work.mkdir()
    build = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w",
                            str(wheels), str(ROOT)], capture_output=True, text=True)
    assert build.returncode == 0, build.stderr[-2000:]
    wheel = next(wheels.glob("ecas_mj-*.whl"))
    install = subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "--no-index", "-q", "--target",
                              str(target), str(wheel)], capture_output=True, text=True)
    assert install.returncode == 0, install.stderr[-2000:]
    env = {**os.environ, "PYTHONPATH": str(target), "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}

    def ecas_mj(*args):
        return subprocess.run([sys.executable, "-m", "ecas_mj.cli", *args], cwd=work, env=env, capture_output=True,
                              text=True, timeout=600)

    where = subprocess.run([sys.executable, "-c", "import ecas_mj; print(ecas_mj.__file__)"], cwd=work, env=env,
                           capture_output=True, text=True)
    assert Path(where.stdout.strip()).is_relative_to(target), where.stdout  # the wheel's copy, not the checkout
    ran = ecas_mj("run", "--no-video", "--out", "run", "--json", "m.json")
    assert ran.returncode == 0, ran.stderr[-2000:]
    assert json.loads((work / "m.json").read_text())["outcome"] == "goal"
    tracked = ecas_mj("track", "--path", "lane-change", "--json", "t.json")
    assert tracked.returncode == 0, tracked.stderr[-2000:]
    assert json.loads((work / "t.json").read_text())["cross_track_rms_m"] < 0.05


def test_the_benchmarks_constraints_pin_every_dependency_inside_its_range():
    """benchmarks/constraints.txt (the versions BENCHMARKS.md was measured with) pins every runtime and dev
    dependency of pyproject.toml to one version its range admits: a dependency added without a pin, or a pin
    the range no longer allows, fails here."""
    import tomllib

    from packaging.requirements import Requirement
    from packaging.utils import canonicalize_name
    from packaging.version import Version

    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    required = [Requirement(r) for r in project["dependencies"]]
    required += [Requirement(r) for group in project["optional-dependencies"].values() for r in group]
    pins = {}
    for line in (ROOT / "benchmarks" / "constraints.txt").read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            name, _, version = line.partition("==")
            assert version, f"constraints.txt: {line!r} is not name==version"
            pins[canonicalize_name(name)] = Version(version)
    for req in required:
        name = canonicalize_name(req.name)
        assert name in pins, f"benchmarks/constraints.txt pins no version of {req.name}"
        assert req.specifier.contains(pins[name], prereleases=True), \
            f"benchmarks/constraints.txt pins {req.name}=={pins[name]}, outside pyproject's {req.specifier}"
