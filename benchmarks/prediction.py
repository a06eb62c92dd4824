"""ADE/FDE of the predictors on the ETH/UCY leave-one-out test windows, both protocols, timed.

    python benchmarks/prediction.py [--models cv cv-avg2 lstm sr-lstm] [--data-dir D] [--json FILE]

Prints one markdown table per protocol (Social-GAN windows with >= 2 agents; every window with an
agent, Schöller et al. 2020) with the published reference rows beside ours, and the wall time of
each model's evaluation of all five splits.
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import torch

from ecas_mj.prediction.registry import available_predictors
from ecas_mj.data import SPLITS
from ecas_mj.prediction.evaluate import evaluate
from _table import progress  # noqa: E402  (benchmarks/_table.py; run as python benchmarks/NAME.py)

# published reference rows (PAPER_NOTES.md / SR_LSTM_NOTES.md), ADE/FDE [m]
REFERENCE = {
    2: {
        "SR-LSTM-2, published (CVPR 2019, own data)": {"eth": (0.63, 1.25), "hotel": (0.37, 0.74), "univ": (0.51, 1.10),
                                                      "zara1": (0.41, 0.90), "zara2": (0.32, 0.70), "avg": (0.45, 0.94)},
    },
    1: {
        "constant velocity, Schöller et al. 2020": {"eth": (1.08, 2.28), "hotel": (0.32, 0.61), "univ": (0.52, 1.17),
                                                    "zara1": (0.43, 0.95), "zara2": (0.32, 0.72), "avg": (0.53, 1.15)},
    },
}


def row(name: str, cells: dict) -> str:
    vals = [f"{cells[s][0]:.3f}/{cells[s][1]:.3f}" if s in cells else "" for s in (*SPLITS, "avg")]
    return f"| {name} | " + " | ".join(vals) + " |"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--models", nargs="+", default=[m for m in ("cv", "cv-avg2", "lstm", "sr-lstm") if m in available_predictors()])
    parser.add_argument("--data-dir", default=None)
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    torch.set_num_threads(1)

    results: dict = {}
    print(f"machine: {platform.processor() or platform.machine()}, {torch.get_num_threads()} torch thread(s); "
          f"date {time.strftime('%Y-%m-%d')}")
    for min_agents in (2, 1):
        label = "Social-GAN windows (>= 2 agents a window)" if min_agents == 2 else "every window with an agent (--min-agents 1)"
        print(f"\n### {label}\n")
        print("| model | " + " | ".join(s.upper() for s in SPLITS) + " | AVG | n | time [s] |")
        print("| --- |" + " --- |" * (len(SPLITS) + 3))
        for model in progress(args.models, f"models (>= {min_agents} agents)"):
            r = evaluate(model, min_agents=min_agents, data_dir=args.data_dir)
            results[f"{model}@{min_agents}"] = r
            cells = {s: (v["ade"], v["fde"]) for s, v in r["splits"].items()}
            cells["avg"] = (r["avg"]["ade"], r["avg"]["fde"])
            n = "/".join(str(v["n"]) for v in r["splits"].values())
            print(row(model, cells)[:-1] + f"| {n} | {r['seconds']:.2f} |")
        for name, cells in REFERENCE.get(min_agents, {}).items():
            print(row(name, cells) + " | |")
    if args.json:
        args.json.write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()
