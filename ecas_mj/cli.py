"""`ecas-mj`: the command line. Each subcommand parses, calls one library function and prints."""

from __future__ import annotations

import argparse
import importlib
import sys

from ecas_mj import __version__

# Modules that add subcommands: each has register(subparsers) and sets ``func`` on its parsers.
COMMAND_MODULES = (
    "ecas_mj.loop_cli",
    "ecas_mj.prediction.cli",
    "ecas_mj.control.cli",
    "ecas_mj.sim.cli",
    "ecas_mj.planning.cli",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ecas-mj",
        description="Active collision avoidance for e-scooters among pedestrians (MuJoCo, SR-LSTM, APF, MPC).",
    )
    parser.add_argument("--version", action="version", version=f"ecas-mj {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (ValueError, FileNotFoundError, KeyError) as err:
        # errors of input (bad file, bad option, missing data): one clear line, no traceback
        print(f"ecas-mj: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
