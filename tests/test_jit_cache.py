"""The MPC's compiled functions (control/jit_cache.py): compiled once, then taken from the cache; the same solves."""

from __future__ import annotations

import os
import stat

import casadi as ca
import numpy as np
import pytest

from ecas_mj.control import jit_cache
from ecas_mj.control.kinematic_sim import KinematicSim
from ecas_mj.control.mpc import MPCConfig
from ecas_mj.control.paths import builtin_path
from ecas_mj.control.registry import load_tracker
from ecas_mj.control.tracking import TrackingConfig, run_tracking

pytestmark = pytest.mark.skipif(not jit_cache.available(), reason="no C compiler (gcc) for CasADi's JIT")


def _jitted(x, expr, name):
    return ca.Function(name, [x], [expr], {"jit": True, "compiler": "shell", "jit_temp_suffix": False,
                                           "jit_options": {"compiler": jit_cache.compiler_command(), "flags": ["-O1"]}})


def test_a_source_compiles_once_then_comes_from_the_cache(tmp_path, monkeypatch):
    calls = tmp_path / "calls.txt"
    cc = tmp_path / "cc.sh"
    cc.write_text(f'#!/bin/sh\necho "$@" >> {calls}\nexec gcc "$@"\n')
    cc.chmod(cc.stat().st_mode | stat.S_IEXEC)
    monkeypatch.setenv("ECAS_MJ_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv("CC", str(cc))
    monkeypatch.chdir(tmp_path)
    x = ca.SX.sym("x", 2)
    first = _jitted(x, ca.sin(x[0]) * x[1], "ecas_jit_test")([0.3, 2.0])
    second = _jitted(x, ca.sin(x[0]) * x[1], "ecas_jit_test")([0.3, 2.0])
    other = _jitted(x, ca.cos(x[0]) * x[1], "ecas_jit_test")([0.3, 2.0])
    assert float(first) == float(second) == pytest.approx(np.sin(0.3) * 2.0)
    assert float(other) == pytest.approx(np.cos(0.3) * 2.0)
    compiles = [line for line in calls.read_text().splitlines() if " -c " in f" {line} "]
    assert len(compiles) == 2  # the second build of the same source did not compile
    assert len(list((tmp_path / "cache" / "casadi-jit").glob("*.o"))) == 2
    assert not list((tmp_path / "cache" / "casadi-jit").glob("*.tmp"))


def test_the_compiled_mpc_solves_as_the_interpreted_one():
    """The shipped MPC on the lane change (kinematic plant): the same commands, compiled or not."""
    rides = {}
    for jit in (False, True):
        tracker = load_tracker("mpc", config=MPCConfig(jit=jit))
        plant = KinematicSim(tracker.params)
        result = run_tracking(tracker, plant, builtin_path("lane-change", 3.0), "lane-change", "kinematic",
                              TrackingConfig())
        rides[jit] = np.array([result.trajectory["steer"], result.trajectory["accel"]], float)  # the demands
    assert rides[False].shape == rides[True].shape
    np.testing.assert_allclose(rides[True], rides[False], atol=1e-8)
    assert os.listdir(jit_cache.cache_dir())
