"""`ecas-mj predict ...`: evaluate (and later train) pedestrian predictors."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ecas_mj.prediction.base import available_predictors
from ecas_mj.prediction.data import SPLITS


def register(subparsers: argparse._SubParsersAction) -> None:
    predict = subparsers.add_parser("predict", help="pedestrian trajectory prediction")
    sub = predict.add_subparsers(dest="predict_command", required=True)
    ev = sub.add_parser("eval", help="ADE/FDE on the ETH/UCY leave-one-out test scenes")
    ev.add_argument("--model", default="cv", choices=available_predictors())
    ev.add_argument("--split", default="all", choices=[*SPLITS, "all"])
    ev.add_argument("--part", default="test", choices=["test", "val"], help="score on the test files (default) or the val files")
    ev.add_argument("--min-agents", type=int, default=2, help="keep windows with at least this many agents (2: Social-GAN, 1: Schöller et al.)")
    ev.add_argument("--data-dir", default=None, help="ETH/UCY directory (default: $ECAS_MJ_DATA)")
    ev.add_argument("--json", type=Path, default=None, help="also write the results to this JSON file")
    ev.set_defaults(func=_eval)


def _eval(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.table import Table

    from ecas_mj.prediction.evaluate import evaluate

    splits = list(SPLITS) if args.split == "all" else [args.split]
    console = Console()
    with console.status(f"evaluating {args.model} on {', '.join(splits)} ..."):
        result = evaluate(args.model, splits, min_agents=args.min_agents, data_dir=args.data_dir, part=args.part)
    table = Table(title=f"{args.model}: ADE/FDE \\[m], {args.part} windows with >= {args.min_agents} agents")
    for col in ("split", "ADE", "FDE", "n", "time [s]"):
        table.add_column(col, justify="left" if col == "split" else "right")
    for name, r in result["splits"].items():
        table.add_row(name, f"{r['ade']:.3f}", f"{r['fde']:.3f}", str(r["n"]), f"{r['seconds']:.2f}")
    table.add_row("avg", f"{result['avg']['ade']:.3f}", f"{result['avg']['fde']:.3f}", "", f"{result['seconds']:.2f}", style="bold")
    console.print(table)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=2) + "\n")
        console.print(f"wrote {args.json}")
    return 0
