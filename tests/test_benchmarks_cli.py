"""Every benchmark script starts as BENCHMARKS.md runs it (``python benchmarks/NAME.py``) and answers ``--help``."""

from __future__ import annotations

import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"


def test_every_benchmark_answers_help():
    scripts = sorted(p for p in BENCHMARKS.glob("*.py") if not p.name.startswith("_"))
    assert len(scripts) > 10

    def ask(script: Path):
        return script.name, subprocess.run([sys.executable, str(script), "--help"], capture_output=True, text=True,
                                           cwd=BENCHMARKS.parent, timeout=300)

    with ThreadPoolExecutor(max_workers=2) as pool:
        answers = list(pool.map(ask, scripts))
    broken = {name: out.stderr.strip().splitlines()[-1:] for name, out in answers
              if out.returncode != 0 or "usage:" not in out.stdout}
    assert not broken, broken


def test_a_rare_event_does_not_read_as_none_in_a_table():
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    try:
        from _table import percent
    finally:
        sys.path.pop(0)
    assert percent(1 / 200, (0.001, 0.028)) == "0.5% [0.1-3]"  # one at-fault ride of 200 is not "0%"
    assert percent(0.0, (0.0, 0.019)) == "0% [0-2]" and percent(1.0, (0.98, 1.0)) == "100% [98-100]"
    assert percent(0.95, (0.912, 0.973)) == "95% [91-97]"
