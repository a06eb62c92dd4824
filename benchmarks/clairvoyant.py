"""A clairvoyant bound per replay window: the cleanest ride to the goal with the pedestrians' true future.

    ECAS_MJ_DATA=../shared/datasets/eth_ucy python benchmarks/clairvoyant.py --audit [--json runs/clairvoyant.json]
    python benchmarks/clairvoyant.py --per-scene 10 --seed 0 [--limit N] [--json OUT]
    python benchmarks/clairvoyant.py --audit --audit-rides      # also re-judge the audit's own rides
    python benchmarks/clairvoyant.py --skip-bound --track-rides DIR   # ride some audit rides on the MuJoCo scooter

For every window ``ecas_mj.scenarios.clairvoyant.clairvoyant_bound`` searches the whole ride (a
kinematic scooter on the rear axle with the real limits, free in heading, 0.25 s control stages in
0.05 s substeps) against the mocap poses the closed loop gives its pedestrians, and verifies the
ride it finds every 0.01 s on the full MuJoCo pose: found or not, best body-to-body clearance
(capped at 1 m), time to the goal line.

``--audit`` takes the windows of the independent audit (``--audit-dir``, default
../shared/audits/clairvoyant-2026-12-18: files ``scene@t0.PROFILE.json``), found among
``benchmark_windows(per_scene=10, seed=s)`` for s in 0..3, and compares with the audit's best
clearance over its profiles. ``--audit-rides`` integrates the audit's own controls with its model
(its README) and judges them with this module's clearance (lookup and full MuJoCo pose).
``--track-rides DIR`` writes audit rides as path files (x, y, speed) and rides them through the
project's tracker (``ecas_mj.testbench.tracking.track``: MPC and pure pursuit, MuJoCo plant, no
pedestrians), reporting the cross-track RMS and max.
"""

from __future__ import annotations

import argparse
import dataclasses
import glob
import json
import os
import time
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from ecas_mj.scenarios.clairvoyant import (BoundConfig, RideLimits, clairvoyant_bound, default_lookup,
                                           evaluate_ride, integrate)
from ecas_mj.scenarios.setup import build_setup
from ecas_mj.scenarios.windows import benchmark_windows

REPO = Path(__file__).resolve().parents[1]
AUDIT_DIR = REPO.parent / "shared" / "audits" / "clairvoyant-2026-12-18"
# the audit's limit profiles (its README): the ride model's limits under each
PROFILES = {
    "limits": RideLimits(),
    "gentle": RideLimits(kappa_max=0.38, lat_max=1.5),
    "conservative": RideLimits(kappa_max=0.38, lat_max=1.5, accel_min=-2.5, accel_max=1.0),
}
TRACK_RIDES = ("crowds_zara01@298.2s.limits", "crowds_zara02@286.6s.limits", "crowds_zara02@8.3s.limits",
               "students003@162.7s.limits", "students003@71.9s.limits", "biwi_eth@151.4s.limits")


def audit_files(audit_dir: Path) -> dict[str, dict[str, dict]]:
    """window label -> profile -> the audit's JSON."""
    out: dict[str, dict[str, dict]] = {}
    for f in sorted(glob.glob(str(audit_dir / "*.json"))):
        d = json.loads(Path(f).read_text())
        out.setdefault(d["window"], {})[d["profile"]] = d
    return out


def find_windows(labels, data_dir=None, seeds=range(4)) -> dict:
    """The ScenarioSpecs of ``labels`` (scene@t0) among benchmark_windows(per_scene=10, seed=s)."""
    want, found = set(labels), {}
    for seed in seeds:
        for spec in benchmark_windows(per_scene=10, seed=seed, data_dir=data_dir):
            if spec.label() in want and spec.label() not in found:
                found[spec.label()] = spec
        if len(found) == len(want):
            break
    return found


def audit_ride(spec, audit: dict, lookup, config: BoundConfig) -> dict:
    """The audit's own ride (its controls, its model under its profile) judged with our clearance."""
    setup = build_setup(spec)
    start, goal = np.asarray(audit["start"], float), np.asarray(audit["goal"], float)
    yaw = float(np.arctan2(*(goal - start)[::-1]))
    cfg = dataclasses.replace(config, limits=PROFILES[audit["profile"]])
    ev = evaluate_ride(setup, np.array([*start, yaw, 3.0, 0.0]), np.asarray(audit["controls_accel_mps2_curvrate_per_m_s"]),
                       float(audit["time_limit_s"]), lookup, cfg)
    return {"ride": f"{audit['window']}.{audit['profile']}", "audit_m": audit["best_body_clearance_m"],
            "ours_mujoco_m": ev["body_clearance_m"], "ours_lookup_m": ev["lookup_clearance_m"],
            "audit_cross_s": audit["crosses_line_at_s"], "ours_cross_s": ev["crosses_line_at_s"],
            "reached": ev["reached"], "inside": ev["inside"], "worst_t_s": ev["worst_t_s"]}


def write_path_file(audit: dict, path: Path, min_speed: float = 0.3) -> Path:
    """The audit's ride as a path file: x, y, speed every 0.05 s of the ride up to the goal line (points
    closer than 2 cm merged; a speed under ``min_speed`` raised to it, or the reference stalls)."""
    start, goal = np.asarray(audit["start"], float), np.asarray(audit["goal"], float)
    yaw = float(np.arctan2(*(goal - start)[::-1]))
    states = integrate(np.array([*start, yaw, 3.0, 0.0]), np.asarray(audit["controls_accel_mps2_curvrate_per_m_s"]),
                       lim=PROFILES[audit["profile"]])
    u = (goal - start) / np.hypot(*(goal - start))
    past = np.nonzero((states[:, :2] - goal) @ u >= 0)[0]
    states = states[: (past[0] + 1 if past.size else len(states))]
    rows = [states[0]]
    for s in states[1:]:
        if np.hypot(*(s[:2] - rows[-1][:2])) >= 0.02:
            rows.append(s)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w") as f:
        f.write("x,y,speed\n")
        for s in rows:
            f.write(f"{s[0]:.4f},{s[1]:.4f},{max(float(s[3]), min_speed):.4f}\n")
    return path


def track_rides(audits: dict, out_dir: Path, console: Console) -> list[dict]:
    from ecas_mj.testbench.tracking import track

    rows = []
    for name in TRACK_RIDES:
        label, profile = name.rsplit(".", 1)
        if label not in audits or profile not in audits[label]:
            continue
        f = write_path_file(audits[label][profile], out_dir / f"{name}.csv")
        for controller in ("mpc", "pure-pursuit"):
            t = time.perf_counter()
            r = track(f, controller=controller, speed=3.0, plant="mujoco")
            rows.append({"ride": name, "controller": controller, "cross_track_rms_m": r.cross_track_rms_m,
                         "cross_track_max_m": r.cross_track_max_m, "speed_rms_mps": r.speed_rms_mps,
                         "completed": r.completed, "reason": r.reason, "seconds": time.perf_counter() - t})
            console.print(f"  {name} {controller}: RMS {r.cross_track_rms_m:.3f} m, max {r.cross_track_max_m:.3f} m, "
                          f"{r.reason}")
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--audit", action="store_true", help="the audit's windows (else benchmark_windows)")
    ap.add_argument("--audit-dir", type=Path, default=AUDIT_DIR)
    ap.add_argument("--audit-rides", action="store_true", help="also judge the audit's own rides with our clearance")
    ap.add_argument("--track-rides", type=Path, default=None, metavar="DIR",
                    help="write some audit rides as path files here and ride them with the MPC and pure pursuit")
    ap.add_argument("--skip-bound", action="store_true", help="no search (only --audit-rides / --track-rides)")
    ap.add_argument("--per-scene", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--limit", type=int, default=None, help="only the first N windows")
    ap.add_argument("--windows", nargs="*", default=None, help="only these labels (scene@t0)")
    ap.add_argument("--beam", type=int, default=BoundConfig.beam)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    console = Console() if os.isatty(1) else Console(width=200)
    data_dir = os.environ.get("ECAS_MJ_DATA")
    config = BoundConfig(beam=args.beam)
    audits = audit_files(args.audit_dir) if (args.audit or args.audit_rides or args.track_rides) else {}
    if args.skip_bound:
        specs = []
    elif args.audit:
        specs = find_windows(audits, data_dir)
        missing = sorted(set(audits) - set(specs))
        if missing:
            console.print(f"[yellow]not among benchmark_windows seeds 0-3: {missing}")
        specs = [specs[k] for k in sorted(specs)]
    else:
        specs = benchmark_windows(per_scene=args.per_scene, seed=args.seed, data_dir=data_dir)
    if args.windows:
        specs = [s for s in specs if s.label() in set(args.windows)]
    if args.limit:
        specs = specs[: args.limit]
    console.print("distance lookup: loading (built once and cached: about 40 s) ...")
    lookup = default_lookup()
    results = []
    with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                  console=console) as progress:
        task = progress.add_task("clairvoyant bound", total=len(specs))
        for spec in specs:
            progress.update(task, description=f"clairvoyant bound {spec.label()}")
            r = clairvoyant_bound(spec, config, lookup)
            if args.audit and spec.label() in audits:
                r["audit_best_m"] = max(a["best_body_clearance_m"] for a in audits[spec.label()].values())
                r["audit_limits_m"] = audits[spec.label()].get("limits", {}).get("best_body_clearance_m")
            results.append(r)
            progress.advance(task)
    table = Table(title=f"clairvoyant bound ({len(results)} windows, beam {config.beam})")
    for col in ("window", "found", "clearance m", "lookup m", "time to goal s", "limit s", "v min..max",
                "lateral m", "run s") + (("audit m", "ours - audit") if args.audit else ()):
        table.add_column(col, justify="right" if col != "window" else "left")
    for r in results:
        cells = [r["label"], "yes" if r["found"] else "none found"]
        if r["found"]:
            cells += [f"{r['best_clearance_m']:.3f}", f"{r['search_clearance_m']:.3f}", f"{r['time_to_goal_s']:.2f}",
                      f"{r['time_limit_s']:.1f}", f"{r['v_min_mps']:.1f}..{r['v_max_mps']:.1f}",
                      f"{r['max_lateral_m']:.2f}"]
        else:
            cells += ["-", "-", "-", f"{r['time_limit_s']:.1f}", "-", "-"]
        cells.append(f"{r['seconds']:.1f}")
        if args.audit:
            a = r.get("audit_best_m")
            ours = r["best_clearance_m"] if r["found"] else None
            cells += [f"{a:.3f}" if a is not None else "-",
                      f"{ours - a:+.3f}" if (a is not None and ours is not None) else "-"]
        table.add_row(*cells)
    if specs:
        console.print(table)
    out = {"config": dataclasses.asdict(config), "windows": results,
           "command": "python benchmarks/clairvoyant.py " + " ".join(argv if argv is not None else os.sys.argv[1:])}
    if args.audit_rides:
        specs_all = find_windows(audits, data_dir)
        rides = []
        for label, profiles in sorted(audits.items()):
            for profile, a in sorted(profiles.items()):
                rides.append(audit_ride(specs_all[label], a, lookup, config))
        t = Table(title="the audit's rides judged with our clearance")
        for col in ("ride", "audit m", "ours MuJoCo m", "ours lookup m", "audit cross s", "ours cross s", "in area"):
            t.add_column(col, justify="right" if col != "ride" else "left")
        for r in rides:
            t.add_row(r["ride"], f"{r['audit_m']:.3f}", f"{r['ours_mujoco_m']:.3f}", f"{r['ours_lookup_m']:.3f}",
                      f"{r['audit_cross_s']:.2f}", f"{r['ours_cross_s']:.2f}" if r["ours_cross_s"] else "-",
                      "yes" if r["inside"] else "no")
        console.print(t)
        out["audit_rides"] = rides
    if args.track_rides:
        out["tracking"] = track_rides(audits, args.track_rides, console)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(out, indent=1, default=float) + "\n")
        console.print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
