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
