"""Per-split choice between two weight sets on val files only (never the test files).

    python benchmarks/prediction_select.py --old DIR --new DIR [--models lstm sr-lstm] [--splits ...]

The rule, declared before it was run: for each model and split, of the two weight files
``DIR/<model>_<split>.pt`` (old and new), ship the one with the lower val ADE on that split's val
files resampled to the real time step of the split's test scene -- exactly the val set the
training code picks checkpoints on (train.py: ``val_at_test_dt``; ETH split: val files at 0.667 s
steps, other splits: every val file at 0.4 s, biwi_eth_val taken back from 0.667 s), >= 2 agents a
window, the same windows for both, scored by train.evaluate_model. A tie (equal to 1e-6 m) keeps
new. The val files at their own time steps (biwi_eth_val at 0.667 s) are printed beside it for
information only; they do not decide. Prints a markdown table and a JSON line per model/split
(``--json FILE`` writes them all).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import torch

from ecas_mj.data import split_test_dt
from ecas_mj.prediction.windows import load_split
from ecas_mj.prediction.train import WindowTensors, evaluate_model, load_model
from _table import progress  # noqa: E402  (benchmarks/_table.py; run as python benchmarks/NAME.py)

SPLITS = ("eth", "hotel", "univ", "zara1", "zara2")
RULE = ("lower val ADE on the split's val files at the test scene's time step "
        "(train.py val_at_test_dt: the val set the checkpoints are picked on), >= 2 agents a window, "
        "same windows for both; tie keeps new")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--old", type=Path, required=True, help="folder of the old weight files")
    parser.add_argument("--new", type=Path, required=True, help="folder of the new weight files")
    parser.add_argument("--models", nargs="*", default=["lstm", "sr-lstm"])
    parser.add_argument("--splits", nargs="*", default=list(SPLITS))
    parser.add_argument("--data-dir", default=None)
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    torch.set_num_threads(1)
    results = []
    print(f"val files only; ADE/FDE [m]; date {time.strftime('%Y-%m-%d %H:%M %Z')}\n")
    print("| model | split | val windows (agents) | old, at test dt | new, at test dt | chosen | old, own steps | new, own steps |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for split in progress(args.splits, "splits"):
        at_dt = WindowTensors.from_batch(load_split(split, "val", args.data_dir, 2, (1.0,), split_test_dt(split)))
        own = WindowTensors.from_batch(load_split(split, "val", args.data_dir, 2, (1.0,), None))
        for name in args.models:
            old_m, new_m = load_model(args.old / f"{name}_{split}.pt"), load_model(args.new / f"{name}_{split}.pt")
            o, n = evaluate_model(old_m, at_dt), evaluate_model(new_m, at_dt)
            oo, no = evaluate_model(old_m, own), evaluate_model(new_m, own)
            assert o["n"] == n["n"], f"{name} {split}: different val agent counts {o['n']} and {n['n']}"
            chosen = "old" if o["ade"] < n["ade"] - 1e-6 else "new"
            row = {"model": name, "split": split, "rule": RULE, "val_dt_s": split_test_dt(split),
                   "val_windows": int(len(at_dt.starts)), "val_agents": o["n"],
                   "val_ade_old": o["ade"], "val_fde_old": o["fde"], "val_ade_new": n["ade"], "val_fde_new": n["fde"],
                   "chosen": chosen,
                   "own_steps": {"val_agents": oo["n"], "ade_old": oo["ade"], "fde_old": oo["fde"],
                                 "ade_new": no["ade"], "fde_new": no["fde"]}}
            results.append(row)
            print(f"| {name} | {split} | {row['val_windows']} ({o['n']}) | {o['ade']:.4f}/{o['fde']:.4f} | "
                  f"{n['ade']:.4f}/{n['fde']:.4f} | **{chosen}** | {oo['ade']:.4f}/{oo['fde']:.4f} ({oo['n']}) | "
                  f"{no['ade']:.4f}/{no['fde']:.4f} |", flush=True)
    for row in results:
        print(json.dumps(row))
    if args.json is not None:
        args.json.write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()
