"""Fault injection: the default's rides under imperfect perception and failing stages, beside perfect ones.

Two parts, through ``ecas_mj.evaluation.run_many`` (every ride logs its faults and the loop's responses in
metrics.json: ``faults``, ``fault_responses``):

- **examples**: the README's one-crosser scenario file and the paper's two scenarios with 0.1 m of
  perception noise and 20% misses, seeds 0-9 (issue 22's bar: no fall without a contact);
- **conditions**: the closed-loop benchmark's rides (``benchmark_windows(per_scene, seed)`` + the paper's
  two scenarios) under each condition of ``CONDITIONS``: perception noise, misses, occlusion bursts,
  latency, a predictor that raises, answers NaN or arrives a re-plan late, a planner that raises, MPC
  solves that fail (``ecas_mj.faults``; stage faults from 1 s for 2 s of run time).

Run: ``ECAS_MJ_DATA=../shared/datasets/eth_ucy python benchmarks/faults.py [--per-scene 10] [--workers 2]
[--parts examples conditions] [--conditions NAME ...] [--results FILE.jsonl] [--json FILE] [--table-from FILE]``
(the full 52-ride table is about 16 conditions x 2 min on two workers).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

from ecas_mj.config import RunConfig, with_overrides
from ecas_mj.evaluation import run_many, summarise
from ecas_mj.scenarios import ScenarioSpec, benchmark_windows
from _table import environment, percent  # noqa: E402  (benchmarks/_table.py; run as python benchmarks/NAME.py)

ONE_CROSSER = {"name": "one crosser", "bounds": {"x": [0, 30], "y": [0, 6]}, "start": [1.5, 3], "goal": [28.5, 3],
               "speed": 4.0, "pedestrians": [[[0, 12, 0.5], [4.8, 12, 5.3]]]}  # README "Scenario files"
CONDITIONS = {  # name -> overrides of the default configuration
    "perfect": {},
    "noise 0.05 m": {"perception.noise_std": 0.05},
    "noise 0.1 m": {"perception.noise_std": 0.1},
    "noise 0.2 m": {"perception.noise_std": 0.2},
    "misses 20%": {"perception.miss_prob": 0.2},
    "noise 0.1 m + misses 20%": {"perception.noise_std": 0.1, "perception.miss_prob": 0.2},
    "occlusions (5%/step, 1 s)": {"perception.occlusion_prob": 0.05, "perception.occlusion_s": 1.0},
    "occlusions (5%/step, 0.5 s)": {"perception.occlusion_prob": 0.05, "perception.occlusion_s": 0.5},
    "latency 0.1 s": {"perception.latency_s": 0.1},
    "latency 0.3 s": {"perception.latency_s": 0.3},
    "predictor raises": {"faults.predictor": "raise"},
    "predictor NaN": {"faults.predictor": "nan"},
    "predictor late": {"faults.predictor": "late"},
    "planner raises": {"faults.planner": "raise"},
    "MPC fails 10 steps": {"faults.mpc_fail_steps": 10},
    "MPC fails 40 steps": {"faults.mpc_fail_steps": 40},
}


def rate(s: dict, key: str, interval: str) -> str:
    return percent(s[key], s[interval])


def table(metrics: list[dict], keys: list[str], order: list[str]) -> str:
    lines = ["| condition | rides | success [95%] | at fault [95%] | contacts (rides) | falls | falls without contact "
             "| TTC < 0.95 s | within 0.5 m mean [s] | uncomfortable mean [s] | emergency brakes (rides) "
             "| closest approach p5 [m] | side flips per ride | responses logged |", "|" + "---|" * 14]
    for name in order:
        ms = [m for m, k in zip(metrics, keys) if k == name]
        s = summarise(ms)
        ok = [m for m in ms if "error" not in m]
        if not ok:
            lines.append(f"| {name} | {len(ms)} | all failed |" + " |" * 11)
            continue
        responses: dict = {}
        for m in ok:
            for r, n in (m.get("fault_responses") or {}).items():
                responses[r] = responses.get(r, 0) + n
        text = ", ".join(f"{r} {n}" for r, n in sorted(responses.items())) or "-"
        errors = f" ({s['errors']} errors)" if s["errors"] else ""
        lines.append(f"| {name} | {s['runs']}{errors} | "
                     f"{rate(s, 'success_rate', 'success_interval')} | {rate(s, 'at_fault_rate', 'at_fault_interval')} | "
                     f"{sum(bool(m['collision']) for m in ok)} | {sum(m['outcome'] == 'fallen' for m in ok)} | "
                     f"{s['falls_without_contact']} | {100 * s['ttc_violation_rate']:.0f}% | {s['intrusion_mean_s']:.2f} | "
                     f"{s['uncomfortable_mean_s']:.1f} | {sum(m['emergency_brakes'] > 0 for m in ok)} | "
                     f"{s['min_distance_p5_m']:.2f} | {s['side_flips_mean']:.1f} | {text} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--per-scene", type=int, default=10, help="replay windows per scene for the conditions")
    ap.add_argument("--seed", type=int, default=0, help="window seed")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--parts", nargs="+", choices=["examples", "conditions"], default=["examples", "conditions"])
    ap.add_argument("--conditions", nargs="+", default=list(CONDITIONS), metavar="NAME",
                    help="conditions to ride (default all): " + ", ".join(CONDITIONS).replace("%", "%%"))
    ap.add_argument("--results", type=Path, default=None, metavar="FILE.jsonl", help="stream and resume the rides")
    ap.add_argument("--json", type=Path, default=None, help="write every ride's metrics here")
    ap.add_argument("--table-from", type=Path, default=None, metavar="RUN.json",
                    help="print the table of an earlier run's --json (this version's columns) and stop")
    args = ap.parse_args(argv)
    if args.table_from is not None:
        saved = json.loads(args.table_from.read_text())
        print(table(saved["runs"], saved["keys"], list(dict.fromkeys(saved["keys"]))))
        return 0
    unknown = [c for c in args.conditions if c not in CONDITIONS]
    if unknown:
        ap.error(f"--conditions: unknown {unknown}; known: {list(CONDITIONS)}")
    configs, keys = [], []
    tmp = Path(tempfile.mkdtemp(prefix="ecas_faults_"))
    if "examples" in args.parts:
        crosser = tmp / "one_crosser.json"
        crosser.write_text(json.dumps(ONE_CROSSER))
        for label, spec in (("example: one crosser", ScenarioSpec(name=None, file=str(crosser))),
                            ("example: parallel", ScenarioSpec(name="parallel")),
                            ("example: crossing", ScenarioSpec(name="crossing"))):
            for seed in range(10):
                configs.append(with_overrides(RunConfig(scenario=spec, seed=seed), {
                    "perception.noise_std": 0.1, "perception.miss_prob": 0.2, "video.enabled": False}))
                keys.append(label + " (noise 0.1 m, misses 20%)")
    if "conditions" in args.parts:
        scenarios = benchmark_windows(per_scene=args.per_scene, seed=args.seed) + [
            ScenarioSpec(name="parallel"), ScenarioSpec(name="crossing")]
        for name in args.conditions:
            for spec in scenarios:
                configs.append(with_overrides(RunConfig(scenario=spec), {**CONDITIONS[name], "video.enabled": False}))
                keys.append(name)
    env = environment()  # the CPU and package versions: printed and written with the rides
    print(f"{len(configs)} rides on {args.workers} workers; date {time.strftime('%Y-%m-%d %H:%M')}\n{env}", flush=True)
    t0 = time.perf_counter()
    metrics = run_many(configs, workers=args.workers, results_path=args.results)
    print(f"all rides: {time.perf_counter() - t0:.0f} s\n")
    print(table(metrics, keys, list(dict.fromkeys(keys))))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"keys": keys, "environment": env, "runs": metrics}, default=str) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
