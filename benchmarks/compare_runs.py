"""Two closed-loop benchmark runs, ride by ride: which windows a change won and which it lost.

    python benchmarks/compare_runs.py BASE.json NEW.json

Both files are ``benchmarks/closed_loop.py --json`` outputs. Rides pair up by configuration, scenario
and seed; the table gives, per configuration, the successes, rides with a contact and falls on each
side, and how many rides the new run won (success where the base failed) and lost, then their names.
In a dense crowd a small change flips rides both ways: "won 7, lost 5" is not "+2". The same table
comes after a benchmark run given ``--against BASE.json``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ecas_mj.evaluation import format_pairing, pair_runs


def load_runs(path: Path) -> list[dict]:
    """The per-run metrics of a closed_loop.py --json file (a clear error for anything else)."""
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise SystemExit(f"{path}: cannot read a benchmark JSON ({err})")
    runs = data.get("runs") if isinstance(data, dict) else None
    if not isinstance(runs, list) or not all(isinstance(m, dict) for m in runs):
        raise SystemExit(f"{path}: no 'runs' list; expected the output of benchmarks/closed_loop.py --json")
    need = {"planner", "predictor", "controller", "scenario", "success", "collision", "outcome"}
    for i, m in enumerate(runs):
        missing = need - set(m) if "error" not in m else set()
        if missing:
            raise SystemExit(f"{path}: run {i} lacks {sorted(missing)}")
    return runs


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("base", type=Path)
    parser.add_argument("new", type=Path)
    args = parser.parse_args(argv)
    pairs = pair_runs(load_runs(args.base), load_runs(args.new))
    if not any(p["paired"] for p in pairs.values()):
        print(f"no ride of {args.new} pairs with one of {args.base} (same configuration, scenario and seed)",
              file=sys.stderr)
        return 1
    print(format_pairing(pairs, args.base.stem, args.new.stem))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
