"""Identify the control model's parameters from the MuJoCo scooter and check its 2 s open-loop prediction.

    python scripts/identify_vehicle.py            # writes ecas_mj/control/vehicle_params.json
    python scripts/identify_vehicle.py --check-only

The experiments and fits are in ecas_mj/testbench/identification.py. The record written next to the
parameters holds this command, the date, the commit, the fit residuals per speed and the check.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from ecas_mj.testbench.identification import identify, open_loop_check
from ecas_mj.control.vehicle_model import PARAMS_FILE, VehicleParams, load_schedule, load_vehicle_params, save_vehicle_params


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--speeds", type=float, nargs="+", default=[2.0, 3.0, 4.0, 5.0], help="m/s of the steering experiments")
    ap.add_argument("--lateral-accels", type=float, nargs="+", default=[0.0],
                    help="m/s^2 of the steady turns the steering response is identified about (0: straight ahead)")
    ap.add_argument("--duration", type=float, default=24.0, help="s of random steering steps per operating point")
    ap.add_argument("--segments", type=int, default=40, help="random 2 s segments of the open-loop check")
    ap.add_argument("--out", type=Path, default=PARAMS_FILE)
    ap.add_argument("--check-only", action="store_true", help="only check the parameters in --out")
    args = ap.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    start = time.perf_counter()
    if args.check_only:
        params, schedule, record = load_vehicle_params(args.out), load_schedule(args.out), None
    else:
        params, schedule, record = identify(rng, speeds=tuple(args.speeds), lateral_accels=tuple(args.lateral_accels),
                                            duration=args.duration)
    print(f"identified (all speeds): {params}")
    axes = "speed" if schedule is None or len(schedule.lateral_accels) == 1 else "speed and lateral acceleration"
    models = {f"identified, scheduled by {axes} (what the MPC uses)": schedule,
              "identified, one set (all speeds, straight)": params,
              "kinematic bicycle (no filters, geometric wheelbase)": VehicleParams(wheelbase=params.wheelbase)}
    models = {k: m for k, m in models.items() if m is not None}
    check = open_loop_check(models, np.random.default_rng(args.seed + 1), segments=args.segments)
    print("\n| model | 2 s position error mean [m] | median | p95 | max | max within 2 s | heading error mean at 2 s [rad] |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for name, c in check.items():
        print(f"| {name} | {c['final_mean_m']:.3f} | {c['final_median_m']:.3f} | {c['final_p95_m']:.3f} | {c['final_max_m']:.3f} | "
              f"{c['window_max_m']:.3f} | {c['heading_final_mean_rad']:.4f} |")
    if record is not None:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=False).stdout.strip()
        record.update({
            "command": "python scripts/identify_vehicle.py " + " ".join(argv if argv is not None else sys.argv[1:]),
            "date": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
            "commit": commit,
            "source": "ecas_mj/assets/scooter/scooter.xml with ecas_mj/sim/rider.py (LowLevelConfig defaults), physics 2 ms, demands at 20 Hz",
            "open_loop_check": check,
            "seconds": round(time.perf_counter() - start, 1),
        })
        path = save_vehicle_params(params, record, args.out, schedule)
        print(f"\nwrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
