"""Shared by the benchmark scripts: how a table cell prints a value, progress bars, old code loaded from git."""

from __future__ import annotations


def fmt(v, nd: int = 2) -> str:
    """A table cell: '-' for None, yes/no for a bool, ``nd`` decimals for a float, else str()."""
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.{nd}f}"
    return str(v)


def progress(items, description: str, total: int | None = None):
    """``items``, with a progress bar on stderr (done of total, time left) when stderr is a terminal."""
    import sys

    from rich.console import Console
    from rich.progress import track

    console = Console(stderr=True)
    return track(items, description=description, total=total, console=console, disable=not sys.stderr.isatty(),
                 transient=True)


def module_at(rev: str, source: str, name: str):
    """The module ``source`` (a path in the repository, e.g. ``ecas_mj/planning/temporal.py``) as it was at git
    revision ``rev``, imported as a module of its own called ``name`` (the rest of the package it imports is
    today's): the "old" side of a benchmark that times old code against new. Its copy lives in the temporary
    directory and is rewritten only when it changes, so that numba's on-disk cache of its kernels survives."""
    import importlib.util
    import subprocess
    import sys
    import tempfile
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    text = subprocess.run(["git", "-C", str(root), "show", f"{rev}:{source}"], check=True, capture_output=True,
                          text=True).stdout
    copy = Path(tempfile.gettempdir()) / "ecas_mj_old_revisions" / f"{name}.py"
    copy.parent.mkdir(exist_ok=True)
    if not copy.exists() or copy.read_text() != text:
        copy.write_text(text)
    spec = importlib.util.spec_from_file_location(name, copy)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def percent(rate: float, interval) -> str:
    """A rate with its 95% interval, in percent: whole percents, or one decimal where whole ones would read as
    none or all (1 of 200 is 0.5%, not 0%)."""
    def cell(x: float) -> str:
        whole = f"{100 * x:.0f}"
        return f"{100 * x:.1f}" if (whole in ("0", "100") and 0.0 < x < 1.0) else whole
    return f"{cell(rate)}% [{cell(interval[0])}-{cell(interval[1])}]"


def environment() -> str:
    """What a closed-loop number depends on besides the code: the CPU and the versions of the packages that compute
    the rides (the same code rode some held-out rides differently on another session's install, BENCHMARKS
    "Held-out sets"). One line, for a benchmark's header and its JSON."""
    import platform
    from importlib.metadata import PackageNotFoundError, version

    cpu = platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next((line.split(":", 1)[1].strip() for line in f if line.startswith("model name")), cpu)
    except OSError:
        pass
    found = []
    for name in ("mujoco", "numpy", "numba", "casadi", "torch", "scipy", "pyrvo", "pysocialforce"):
        try:
            found.append(f"{name} {version(name)}")
        except PackageNotFoundError:
            pass
    return f"{cpu}; Python {platform.python_version()}; " + ", ".join(found)
