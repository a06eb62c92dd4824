"""Run directories (metrics, config, trajectory, video, summary), batches of runs, and two batches compared ride by ride."""

from __future__ import annotations

import csv
import json
import math
import os
import shutil
import sys
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Callable, Iterable

import numpy as np

from ecas_mj.config import RunConfig, from_dict, to_dict
from ecas_mj.loop import RunResult, run

# --- the run directory ------------------------------------------------------------------------
def run_to_dir(cfg: RunConfig, out_dir: str | Path, progress=None) -> RunResult:
    """One run written to its directory: video.mp4 (when ``cfg.video.enabled``), metrics.json, config.json,
    trajectory.csv and summary.png.

    The directory is written as a whole: the run goes into a hidden sibling (``.DIR.partial-PID``) that
    replaces DIR only once every file is in it, so DIR holds one run's files and no stale ones. A run
    already writing DIR is refused (ValueError). An interrupted or failed run leaves DIR as it was and
    the sibling with an INTERRUPTED file saying why."""
    out = Path(out_dir)
    out.parent.mkdir(parents=True, exist_ok=True)
    with _DirectoryLock(out):
        partial = out.parent / f".{out.name}.partial-{os.getpid()}"
        shutil.rmtree(partial, ignore_errors=True)
        partial.mkdir()
        try:
            result = run(cfg, video_path=partial / "video.mp4", progress=progress)
            write_outputs(result, partial)
        except BaseException as err:  # KeyboardInterrupt and SIGTERM (the CLI raises it) included
            (partial / "INTERRUPTED").write_text(f"{type(err).__name__}: {err}\n")
            raise
        if out.exists():
            old = out.parent / f".{out.name}.old-{os.getpid()}"
            out.rename(old)
            partial.rename(out)
            shutil.rmtree(old, ignore_errors=True)
        else:
            partial.rename(out)
    return result


class _DirectoryLock:
    """``.DIR.lock`` beside DIR while a run writes it (holding the writer's pid; a dead writer's lock is taken over)."""

    def __init__(self, out: Path):
        self.out, self.path = out, out.parent / f".{out.name}.lock"

    def __enter__(self) -> "_DirectoryLock":
        for _ in range(2):
            try:
                fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
            except FileExistsError:
                if self._holder_alive():
                    raise ValueError(f"{self.out}: another run (pid {self.path.read_text().strip()}) is writing it; "
                                     f"choose another --out or wait") from None
                self.path.unlink(missing_ok=True)  # its writer is gone
                continue
            os.write(fd, str(os.getpid()).encode())
            os.close(fd)
            return self
        raise ValueError(f"{self.out}: cannot take the lock {self.path}")

    def _holder_alive(self) -> bool:
        try:
            pid = int(self.path.read_text().strip())
            os.kill(pid, 0)
        except (ValueError, OSError):
            return False
        return True

    def __exit__(self, *exc) -> None:
        self.path.unlink(missing_ok=True)


def write_json(path: str | Path, data) -> None:
    """``data`` as JSON at ``path``, atomically (a reader sees the old file or the new one, never half)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    tmp.write_text(json.dumps(data, indent=2) + "\n")
    tmp.replace(path)


def write_outputs(result: RunResult, out: Path) -> None:
    """metrics.json, config.json, trajectory.csv and summary.png (video.mp4 is streamed by the loop)."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "metrics.json").write_text(json.dumps(result.metrics, indent=2) + "\n")
    (out / "config.json").write_text(json.dumps(to_dict(result.config), indent=2) + "\n")
    r = result.records
    cols = ["t", "x", "y", "yaw", "speed", "roll", "steer", "accel_cmd", "steer_cmd", "cross_track",
            "min_distance", "nearest_centre", "tracker_mode"]
    with (out / "trajectory.csv").open("w", newline="") as handle:
        w = csv.writer(handle)
        w.writerow(["t_s", "x_m", "y_m", "yaw_rad", "speed_mps", "roll_rad", "steer_rad", "accel_cmd_mps2",
                    "steer_cmd_rad", "cross_track_m", "min_distance_m", "nearest_centre_m", "tracker_mode"])
        for i in range(len(r["t"])):
            w.writerow([r[c][i] if c == "tracker_mode" else f"{float(r[c][i]):.5g}" for c in cols])
    plot_summary(result, out / "summary.png")


def plot_summary(result, path: Path) -> None:
    """Top-down paths of scooter and pedestrians; speed and distance to the nearest pedestrian over time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    r = result.records
    setup = result.setup
    fig = plt.figure(figsize=(12, 7.5), layout="constrained")  # (an equal-aspect map under tight_layout drifts aside)
    grid = fig.add_gridspec(2, 2, height_ratios=[1.6, 1])
    ax = fig.add_subplot(grid[0, :])
    poly = np.vstack([setup.bounds, setup.bounds[:1]])
    ax.plot(poly[:, 0], poly[:, 1], "k-", lw=1.5, label="drivable area")
    times = np.arange(0.0, max(result.sim_time, 0.1), 0.2)
    tracks: dict[int, list] = {}
    for t in times:
        ids, xy = setup.crowd.observe(float(t))
        for i, p in zip(ids, xy):
            tracks.setdefault(int(i), []).append((t, *p))
    for n, (pid, pts) in enumerate(tracks.items()):
        pts = np.array(pts)
        ax.plot(pts[:, 1], pts[:, 2], "-", color="tab:orange", lw=1, alpha=0.7, label="pedestrians" if n == 0 else None)
        ax.plot(pts[-1, 1], pts[-1, 2], "o", color="tab:orange", ms=3)
    if len(r["t"]):
        sc = ax.scatter(r["x"], r["y"], c=r["speed"], s=6, cmap="viridis", label="scooter (colour: speed)")
        fig.colorbar(sc, ax=ax, label="speed [m/s]", shrink=0.9)
    for c in result.contacts:
        k = int(np.searchsorted(r["t"], c["t"]))
        k = min(k, len(r["t"]) - 1)
        ax.plot(r["x"][k], r["y"][k], "rx", ms=12, mew=2)
    ax.plot(*setup.start, "o", color="red", ms=9, label="start")
    ax.plot(*setup.goal, "o", color="green", ms=9, label="goal")
    lo, hi = setup.bounds.min(axis=0) - 1.5, setup.bounds.max(axis=0) + 1.5
    ax.set_xlim(lo[0], hi[0])  # pedestrians walk on beyond the area; keep the view on the ride
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_anchor("C")  # centred in its row (the default anchors an equal-aspect map's box to one side here)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    m = result.metrics
    fig.suptitle(f"{setup.label}: {m['predictor']} + {m['planner']} + {m['controller']} — "
                 f"{result.outcome}, {m['n_collisions']} collision(s), min distance "
                 f"{m['min_distance_m'] if m['min_distance_m'] is None else round(m['min_distance_m'], 2)} m")
    ax.legend(loc="upper right", fontsize=8)
    ax1 = fig.add_subplot(grid[1, 0])
    ax1.plot(r["t"], r["speed"], label="speed")
    ax1.set_xlabel("t [s]")
    ax1.set_ylabel("speed [m/s]")
    ax1.grid(alpha=0.3)
    ax2 = fig.add_subplot(grid[1, 1])
    d = np.asarray(r["min_distance"], float)
    ax2.plot(r["t"], np.where(np.isfinite(d), d, np.nan), label="body to body")
    ax2.axhline(result.config.episode.intrusion_distance, color="tab:red", ls="--", lw=1, label="intrusion")
    ax2.axhline(0.0, color="k", lw=0.8)
    ax2.set_xlabel("t [s]")
    ax2.set_ylabel("nearest pedestrian [m]")
    ax2.set_ylim(bottom=min(-0.1, float(np.nanmin(d)) - 0.1) if np.isfinite(d).any() else -0.1,
                 top=min(8.0, float(np.nanmax(np.where(np.isfinite(d), d, np.nan))) + 0.5) if np.isfinite(d).any() else 8.0)
    ax2.legend(fontsize=8)
    ax2.grid(alpha=0.3)
    fig.savefig(path, dpi=90)
    plt.close(fig)


def plot_batch(metrics: list[dict], keys: list[str], path: Path) -> list[str]:
    """A batch at a glance: success per scene and configuration with 95% Wilson intervals, the closest approach
    (body to body) of every ride as a histogram per configuration, and the failed rides listed. Returns the
    failures' lines ("configuration scenario: outcome, contacts, closest")."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    configs = list(dict.fromkeys(keys))
    scene = lambda m: m.get("scenario", "?").split("@")[0]  # noqa: E731
    scenes = sorted({scene(m) for m in metrics}, key=lambda s: (s in ("parallel", "crossing"), s))
    fig, (ax, hx) = plt.subplots(1, 2, figsize=(15, 5.5), gridspec_kw={"width_ratios": [1.6, 1]}, layout="constrained")
    width = 0.8 / max(len(configs), 1)
    for c, config in enumerate(configs):
        rows = [m for m, k in zip(metrics, keys) if k == config and "error" not in m]
        rates, lo, hi = [], [], []
        for sc in scenes:
            mine = [m for m in rows if scene(m) == sc]
            ok = sum(bool(m["success"]) for m in mine)
            r = ok / len(mine) if mine else np.nan
            a, b = wilson(ok, len(mine)) if mine else (np.nan, np.nan)
            rates.append(r)
            lo.append(r - a)
            hi.append(b - r)
        x = np.arange(len(scenes)) + (c - (len(configs) - 1) / 2) * width
        ax.bar(x, rates, width, yerr=[lo, hi], capsize=2, label=config)
        closest = [m["min_distance_m"] for m in rows if m.get("min_distance_m") is not None]
        hx.hist(np.clip(closest, -0.1, 2.0), bins=np.linspace(-0.1, 2.0, 43), histtype="step", lw=1.5, label=config)
    ax.set_xticks(np.arange(len(scenes)), scenes, rotation=20)
    ax.set_ylabel("success (95% Wilson interval)")
    ax.set_ylim(0, 1.05)
    ax.legend(fontsize=7, ncol=3, loc="upper center", bbox_to_anchor=(0.5, -0.14))
    ax.grid(axis="y", alpha=0.3)
    hx.axvline(0.0, color="k", lw=0.8)
    hx.set_xlabel("closest approach, body to body [m] (negative: overlap; clipped to [-0.1, 2])")
    hx.set_ylabel("rides")
    hx.legend(fontsize=7)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return [f"{k} {m.get('scenario')}: {m.get('error') or m['outcome']}, {m.get('n_collisions', '-')} contact(s), "
            f"closest {m.get('min_distance_m') if m.get('min_distance_m') is None else round(m['min_distance_m'], 2)} m"
            for m, k in zip(metrics, keys) if not m.get("success")]


# --- many runs ----------------------------------------------------------------------------------
def _run_one(cfg_dict: dict) -> dict:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import torch

    torch.set_num_threads(1)
    cfg = from_dict(cfg_dict)
    try:
        return run(cfg).metrics
    except Exception as err:  # one broken run is reported in the table, not hidden, not fatal to the batch
        return {"scenario": cfg.scenario.label(), "predictor": cfg.prediction.model, "planner": cfg.planning.planner,
                "controller": cfg.control.tracker, "speed_mode": cfg.planning.reference.speed_mode,
                "error": f"{type(err).__name__}: {err}"}


def run_key(cfg_dict: dict) -> str:
    """A run's identity in a results file: its whole configuration, as canonical JSON."""
    return json.dumps(cfg_dict, sort_keys=True, separators=(",", ":"))


BACKENDS = ("pool", "ray")


def run_many(configs: Iterable[RunConfig], workers: int = 2, on_result: Callable[[int, dict], None] | None = None,
             results_path: str | Path | None = None, progress: bool | None = None, backend: str = "pool",
             address: str | None = None) -> list[dict]:
    """Run configs in parallel and return their metrics in order.

    ``backend``: "pool", a local process pool of ``workers``; "ray", tasks on a Ray cluster (``address``, e.g.
    "auto" or "ray://head:10001"; None: a Ray started here with ``workers`` CPUs). Ray is an optional extra (``pip install -e ".[ray]"``); both give
    the same metrics for the same configs.

    ``results_path``: a JSON-lines file each ride is appended to as it finishes ({"key", "metrics"}, one line
    each, flushed), so an interrupted batch loses nothing; a rerun with the same file rides only what is not
    in it yet (a run is the same when its whole configuration is). ``progress``: a progress bar (rides done,
    successes so far, time left) on stderr; None: when stderr is a terminal."""
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    dicts = [to_dict(c) for c in configs]
    keys = [run_key(d) for d in dicts]
    results: list[dict | None] = [None] * len(dicts)
    done = _read_results(results_path) if results_path is not None else {}
    todo = []
    for i, key in enumerate(keys):
        if key in done:
            results[i] = done[key]
        else:
            todo.append(i)
    sink = None
    if results_path is not None:
        Path(results_path).parent.mkdir(parents=True, exist_ok=True)
        sink = Path(results_path).open("a")
    bar = _Progress(len(dicts), len(dicts) - len(todo), sum(bool(r and r.get("success")) for r in results),
                    progress if progress is not None else sys.stderr.isatty())

    def finished(i: int, metrics: dict) -> None:
        results[i] = metrics
        if sink is not None:
            sink.write(json.dumps({"key": keys[i], "metrics": metrics}, default=str) + "\n")
            sink.flush()
        bar.advance(metrics)
        if on_result:
            on_result(i, metrics)

    try:
        with bar:
            if backend == "ray":
                _run_on_ray([dicts[i] for i in todo], todo, workers, address, finished)
            elif workers <= 1 or len(todo) <= 1:
                for i in todo:
                    finished(i, _run_one(dicts[i]))
            else:
                with ProcessPoolExecutor(max_workers=workers) as pool:
                    futures = {pool.submit(_run_one, dicts[i]): i for i in todo}
                    for fut in as_completed(futures):
                        finished(futures[fut], fut.result())
    finally:
        if sink is not None:
            sink.close()
    return results  # type: ignore[return-value]


def _run_on_ray(dicts: list[dict], indices: list[int], workers: int, address: str | None, finished) -> None:
    """Each config a Ray task of one CPU; results handed to ``finished(index, metrics)`` as they arrive."""
    try:
        import ray  # an optional extra: imported only when asked for
    except ImportError:
        raise ValueError('backend "ray" needs Ray: pip install -e ".[ray]"') from None
    if not ray.is_initialized():
        if address is None:
            ray.init(num_cpus=max(1, workers), include_dashboard=False, log_to_driver=False)
        else:
            ray.init(address=address, log_to_driver=False)
    task = ray.remote(num_cpus=1)(_run_one)
    pending = {task.remote(d): i for d, i in zip(dicts, indices)}
    while pending:
        ready, _ = ray.wait(list(pending), num_returns=1)
        for ref in ready:
            finished(pending.pop(ref), ray.get(ref))


def _read_results(path: str | Path) -> dict[str, dict]:
    """key -> metrics of a results file (a missing file: none; a torn last line, from a kill, is skipped)."""
    path = Path(path)
    if not path.exists():
        return {}
    out = {}
    lines = path.read_text().splitlines()
    for n, line in enumerate(lines, 1):
        try:
            row = json.loads(line)
            out[row["key"]] = row["metrics"]
        except (json.JSONDecodeError, KeyError, TypeError):
            if n < len(lines):
                raise ValueError(f"{path}:{n}: not a results line (expected {{\"key\", \"metrics\"}})") from None
    return out


class _Progress:
    """rich's progress bar over a batch: rides done, successes so far, time left (quiet when not shown)."""

    def __init__(self, total: int, done: int, successes: int, show: bool):
        self.total, self.successes, self.show = total, successes, show
        self.done = done
        self._bar = None
        if show:
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

            self._bar = Progress(TextColumn("rides"), BarColumn(), MofNCompleteColumn(),
                                 TextColumn("{task.fields[ok]} ok"), TimeRemainingColumn(), transient=False)
            self._task = self._bar.add_task("rides", total=total, completed=done, ok=successes)

    def __enter__(self) -> "_Progress":
        if self._bar is not None:
            self._bar.start()
        return self

    def advance(self, metrics: dict) -> None:
        self.done += 1
        self.successes += bool(metrics.get("success"))
        if self._bar is not None:
            self._bar.update(self._task, advance=1, ok=self.successes)

    def __exit__(self, *exc) -> None:
        if self._bar is not None:
            self._bar.stop()


def wilson(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """The 95% Wilson score interval of a rate (successes of n)."""
    if n == 0:
        return (math.nan, math.nan)
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return (max(0.0, centre - half), min(1.0, centre + half))


def summarise(metrics: list[dict]) -> dict:
    """Success rate, collision rate, mean and 5th-percentile minimum distance, mean time to goal, RTF."""
    ok = [m for m in metrics if "error" not in m]
    if not ok:
        return {"runs": len(metrics), "errors": len(metrics)}
    dmin = np.array([m["min_distance_m"] if m["min_distance_m"] is not None else np.nan for m in ok])
    ttg = [m["time_to_goal_s"] for m in ok if m["time_to_goal_s"] is not None]
    rtf = [m["realtime_factor"] for m in ok if m["realtime_factor"]]
    rtf_cpu = [m["realtime_factor_cpu"] for m in ok if m.get("realtime_factor_cpu")]
    return {
        "runs": len(metrics),
        "errors": len(metrics) - len(ok),
        "success_rate": float(np.mean([m["success"] for m in ok])),
        "success_interval": wilson(sum(bool(m["success"]) for m in ok), len(ok)),  # 95% Wilson
        "collision_interval": wilson(sum(bool(m["collision"]) for m in ok), len(ok)),
        "at_fault_interval": wilson(sum(bool(m["at_fault"]) for m in ok), len(ok)),
        "collision_rate": float(np.mean([m["collision"] for m in ok])),
        # nuPlan-style (metrics.py): rides with an at-fault contact, success without one, TTC under its bound
        "at_fault_rate": float(np.mean([m["at_fault"] for m in ok])),
        "success_no_at_fault_rate": float(np.mean([m["success_no_at_fault"] for m in ok])),
        "ttc_violation_rate": float(np.mean([not m["ttc_within_bound"] for m in ok])),
        "min_ttc_p5_s": float(np.percentile([m["min_ttc_s"] if m["min_ttc_s"] is not None else np.inf for m in ok], 5)),
        "uncomfortable_mean_s": float(np.mean([m["comfort"]["uncomfortable_s"] for m in ok])),
        "intrusion_mean_s": float(np.mean([m.get("intrusion_s", 0.0) for m in ok])),  # near-miss time (< 0.5 m)
        "collisions_moving": int(sum(m["n_collisions_moving"] for m in ok)),
        "collisions_standing": int(sum(m["n_collisions_standing"] for m in ok)),
        "goal_rate": float(np.mean([m["outcome"] == "goal" for m in ok])),
        "fall_rate": float(np.mean([m["outcome"] == "fallen" for m in ok])),
        "side_flips_mean": float(np.mean([m.get("side_flips", 0) for m in ok])),  # re-plans to the other side, per ride
        "falls_without_contact": int(sum(m["outcome"] == "fallen" and not m["collision"] for m in ok)),  # the
        # scooter crashed itself
        "time_limit_rate": float(np.mean([m["outcome"] == "time limit" for m in ok])),
        # pedestrians who react (RunConfig.yielding): the time they lost waiting, a run's sum, mean over runs
        "pedestrian_delay_mean_s": (float(np.mean(delay)) if (delay := [m["pedestrian_delay_s"] for m in ok
                                                                        if m.get("pedestrian_delay_s") is not None])
                                    else None),
        "min_distance_mean_m": float(np.nanmean(dmin)),
        "min_distance_p5_m": float(np.nanpercentile(dmin, 5)),
        "time_to_goal_mean_s": float(np.mean(ttg)) if ttg else math.nan,
        "realtime_factor_median": float(np.median(rtf)) if rtf else math.nan,
        "realtime_factor_min": float(np.min(rtf)) if rtf else math.nan,
        "realtime_factor_cpu_median": float(np.median(rtf_cpu)) if rtf_cpu else math.nan,
        "realtime_factor_cpu_min": float(np.min(rtf_cpu)) if rtf_cpu else math.nan,
        "success_moving_rate": float(np.mean([m["outcome"] == "goal" and m["n_collisions_moving"] == 0 for m in ok])),
        "kerb_rate": float(np.mean([m.get("n_kerb_contacts", 0) > 0 for m in ok])),
        # the ride against its timed plan at the re-plans (metrics plan_error_*): the mean of the rides' means, the
        # median of their p95s (NaN: no timed plans)
        "plan_error_mean_m": (float(np.mean(pe)) if (pe := [m["plan_error_mean_m"] for m in ok
                                                            if m.get("plan_error_mean_m") is not None]) else math.nan),
        "plan_error_p95_m": (float(np.median(pe)) if (pe := [m["plan_error_p95_m"] for m in ok
                                                            if m.get("plan_error_p95_m") is not None]) else math.nan),
        "solves": int(sum(m.get("solves", 0) for m in ok)),
        "solves_over_deadline_cpu": int(sum(m.get("solves_over_deadline_cpu", 0) for m in ok)),
        "solve_cpu_p95_ms_max": float(max((m.get("solve_cpu_ms") or {}).get("p95") or 0.0 for m in ok)),
        "predict_p95_ms_max": float(max((m.get("predict_ms") or {}).get("p95") or 0.0 for m in ok)),
        "plan_speed_p95_ms_max": float(max((m.get("speed_plan_ms") or {}).get("p95") or 0.0 for m in ok)),
    }


# --- two benchmark runs, ride by ride ------------------------------------------------------------
def config_key(m: dict) -> str:
    """A run's configuration as the benchmark names it: planner+predictor+controller[+speed mode]."""
    key = f"{m['planner']}+{m['predictor']}+{m['controller']}"
    return key if m.get("speed_mode", "timed") == "timed" else f"{key}+{m['speed_mode']}"


def pair_runs(base: list[dict], new: list[dict]) -> dict[str, dict]:
    """Per configuration, the rides both lists of run metrics have (same configuration, scenario and
    seed; a run that raised is left out of the pairs): how many, the successes, rides with a contact and
    falls in each, and which scenarios ``new`` won (success where ``base`` failed) and lost. Small
    changes flip outcomes both ways in a dense crowd, so a difference in the success count alone says
    less than the two lists. ``identical`` counts rides with the same outcome, contacts and closest
    approach; ``differ`` names the others."""

    def index(runs: list[dict]) -> dict:
        return {(config_key(m), m["scenario"], m.get("seed")): m for m in runs if "error" not in m}

    a, b = index(base), index(new)
    out: dict[str, dict] = {}
    for key in sorted(set(a) & set(b), key=lambda k: (k[0], str(k[1]), str(k[2]))):
        x, y = a[key], b[key]
        p = out.setdefault(key[0], _empty_pair())
        p["paired"] += 1
        p["base_successes"] += bool(x["success"])
        p["new_successes"] += bool(y["success"])
        p["base_collisions"] += bool(x["collision"])
        p["new_collisions"] += bool(y["collision"])
        p["base_falls"] += x["outcome"] == "fallen"
        p["new_falls"] += y["outcome"] == "fallen"
        if _same_ride(x, y):
            p["identical"] += 1
        else:
            p["differ"].append(key[1])
        if y["success"] and not x["success"]:
            p["won"].append(key[1])
        elif x["success"] and not y["success"]:
            p["lost"].append(key[1])
    for config in {k[0] for k in a} | {k[0] for k in b}:  # what only one side has
        p = out.setdefault(config, _empty_pair())
        p["only_base"] = sum(k[0] == config and k not in b for k in a)
        p["only_new"] = sum(k[0] == config and k not in a for k in b)
    return out


def _same_ride(a: dict, b: dict, tolerance_m: float = 1e-6) -> bool:
    """The same outcome, the same contacts and the same closest approach (to ``tolerance_m``)."""
    da, db = a.get("min_distance_m"), b.get("min_distance_m")
    close = (da is None and db is None) or (da is not None and db is not None and abs(da - db) <= tolerance_m)
    return a["outcome"] == b["outcome"] and a["n_collisions"] == b["n_collisions"] and close


def _empty_pair() -> dict:
    return {"paired": 0, "identical": 0, "differ": [], "base_successes": 0, "new_successes": 0, "won": [], "lost": [],
            "base_collisions": 0, "new_collisions": 0, "base_falls": 0, "new_falls": 0}


def format_pairing(pairs: dict[str, dict], base_name: str = "base", new_name: str = "new") -> str:
    """The pairing as a markdown table, then the scenarios won and lost per configuration."""
    lines = [f"| configuration | rides paired | identical | successes {base_name} -> {new_name} | won | lost "
             f"| rides with a contact | falls | unpaired ({base_name} / {new_name}) |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for config, p in pairs.items():
        lines.append(f"| {config} | {p['paired']} | {p['identical']} | {p['base_successes']} -> {p['new_successes']} | {len(p['won'])} | "
                     f"{len(p['lost'])} | {p['base_collisions']} -> {p['new_collisions']} | "
                     f"{p['base_falls']} -> {p['new_falls']} | {p.get('only_base', 0)} / {p.get('only_new', 0)} |")
    for config, p in pairs.items():
        if p["differ"]:
            lines.append(f"\n{config}: not identical (outcome, contacts or closest approach) {', '.join(p['differ'])}")
    for config, p in pairs.items():
        if p["won"] or p["lost"]:
            lines.append(f"\n{config}: won {', '.join(p['won']) or '-'}; lost {', '.join(p['lost']) or '-'}")
    return "\n".join(lines)
