"""`ecas-mj predict ...`: evaluate (and later train) pedestrian predictors."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ecas_mj.prediction.registry import available_predictors
from ecas_mj.data import SPLITS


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

    tr = sub.add_parser("train", help="train SR-LSTM or the vanilla LSTM on a split (checkpoints every epoch, resumes)")
    tr.add_argument("--model", default="sr-lstm", choices=["sr-lstm", "lstm"])
    tr.add_argument("--split", required=True, choices=list(SPLITS))
    tr.add_argument("--epochs", type=int, default=None, help="epochs (default: the TrainConfig default)")
    tr.add_argument("--out", type=Path, default=None, help="weights file (default: the shipped ecas_mj/prediction/weights/MODEL_SPLIT.pt)")
    tr.add_argument("--checkpoint", type=Path, default=None, help="resume file (default: OUT with suffix .ckpt)")
    tr.add_argument("--seed", type=int, default=0)
    tr.add_argument("--threads", type=int, default=1, help="torch threads (1 is fastest for this small model on 2 cores)")
    tr.add_argument("--data-dir", default=None, help="ETH/UCY directory (default: $ECAS_MJ_DATA)")
    tr.add_argument("--no-test", action="store_true", help="skip the final test-set scoring")
    tr.set_defaults(func=_train)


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


def _train(args: argparse.Namespace) -> int:
    import torch

    from ecas_mj.prediction.train import TrainConfig, train

    torch.set_num_threads(args.threads)
    cfg = TrainConfig(model=args.model, split=args.split, seed=args.seed)
    if args.epochs is not None:
        cfg = TrainConfig(**{**cfg.__dict__, "epochs": args.epochs})
    record = train(cfg, out=args.out, data_dir=args.data_dir, checkpoint=args.checkpoint, evaluate_test=not args.no_test)
    val = record["val"]
    print(f"{args.model} {args.split}: chosen epoch {record['chosen_epoch']}/{record['epochs']}, "
          f"val ADE/FDE {val['ade']:.3f}/{val['fde']:.3f} m, train time {record['train_seconds']:.0f} s")
    for key in ("test_min_agents_2", "test_min_agents_1"):
        if key in record:
            print(f"  {key}: ADE/FDE {record[key]['ade']:.3f}/{record[key]['fde']:.3f} m (n={record[key]['n']})")
    return 0
