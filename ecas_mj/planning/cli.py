"""`ecas-mj plan ...`: plan one scenario (embedded or from a JSON file), print, plot, write JSON."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ecas_mj.data import DT, PRED_LEN
from ecas_mj.planning.registry import available_planners
from ecas_mj.scenarios import scenario_names


def register(subparsers: argparse._SubParsersAction) -> None:
    plan = subparsers.add_parser("plan", help="plan a path on the artificial potential field")
    which = plan.add_mutually_exclusive_group(required=True)
    which.add_argument("--scenario", choices=scenario_names(), help="one of the paper's embedded scenarios")
    which.add_argument("--scenario-file", type=Path, help="a JSON scenario file (README: Scenario files)")
    plan.add_argument("--planner", default="paper", choices=available_planners(),
                      help="paper: the eCAS walk on the grid field; temporal: the time-aware planner; straight: the baseline")
    plan.add_argument("--seed", type=int, default=0, help="seed of the random perturbations (escapes)")
    plan.add_argument("--plot", type=Path, default=None, help="write the figure (energy surfaces and scene) to this PNG")
    plan.add_argument("--json", type=Path, default=None, help="write the plan and its measures to this JSON file")
    plan.set_defaults(func=_plan)


def _plan(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.table import Table

    from ecas_mj.planning.evaluate import plan_scenario
    from ecas_mj.scenarios import get_scenario, load_scenario_file

    scenario = get_scenario(args.scenario) if args.scenario else load_scenario_file(args.scenario_file)
    result, summary = plan_scenario(scenario, args.planner, args.seed)
    console = Console()
    table = Table(title=f"{scenario.name}: {args.planner} planner, seed {args.seed}")
    table.add_column("measure")
    table.add_column("value", justify="right")
    clearance = summary["min_clearance_m"]
    rows = [
        ("reached goal", str(summary["reached_goal"])),
        ("iterations", str(summary["iterations"])),
        ("escapes (indirect points)", str(summary["escapes"])),
        ("path length \\[m]", f"{summary['path_length_m']:.2f} (straight {summary['straight_distance_m']:.2f})"),
        (f"min timed clearance at {scenario.speed:g} m/s \\[m]", "none" if clearance is None else f"{clearance:.2f}"),
        ("plan time \\[ms]", f"{summary['plan_time_ms']:.1f}"),
    ]
    for name, value in rows:
        table.add_row(name, value)
    console.print(table)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(summary, indent=1) + "\n")
        console.print(f"wrote {args.json}")
    if args.plot:
        from ecas_mj.planning.registry import default_config
        from ecas_mj.planning.plot import plot_plan

        plot_plan(scenario, result, args.planner, default_config(args.planner), scenario.prediction(0.0, PRED_LEN, DT),
                  args.plot, seed=args.seed)
        console.print(f"wrote {args.plot}")
    return 0
