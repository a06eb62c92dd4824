"""The plan figure in the manner of the paper's Figure 4: three energy surfaces and the scene with the planned path."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ecas_mj.planning import potential
from ecas_mj.planning.base import PlanResult, check_inputs, timed_clearance
from ecas_mj.planning.descent import APFConfig, paper_field
from ecas_mj.planning.temporal import TemporalConfig, time_indexed_field
from ecas_mj.types import Scenario

SURFACE_RESOLUTION = 0.2  # m, grid of the drawn surfaces (coarser than the planner's, for drawing speed)
REPULSIVE_CAP = 6.0  # energy; surfaces are drawn clipped here so the peaks do not flatten the rest


def plan_surfaces(scenario: Scenario, planner: str, config, prediction: np.ndarray) -> dict[str, np.ndarray]:
    """The 'attractive', 'repulsive' and 'total' surfaces (ny, nx) the planner works on, with 'x', 'y' (nx,), (ny,) m.

    The paper's planner (and the straight baseline, for reference) get the paper's field over the
    union of predicted positions; the time-aware planner its field as felt by a scooter riding
    straight from the start to each cell at the reference speed.
    """
    radius = getattr(config, "static_obstacle_radius_m", 0.0)
    inp = check_inputs(scenario.start, scenario.goal, prediction, scenario.bounds, scenario.static_obstacles, radius)
    grid = potential.Grid.covering(inp.polygon, SURFACE_RESOLUTION)
    if planner == "temporal":
        cfg = config if isinstance(config, TemporalConfig) else TemporalConfig()
        f = time_indexed_field(inp, cfg, grid, scenario.speed)
        out = dict(f)
    else:
        cfg = config if isinstance(config, APFConfig) else APFConfig()
        pf = paper_field(inp, cfg, grid)
        out = {"attractive": pf.attractive, "repulsive": pf.repulsive, "total": pf.total}
    out["x"], out["y"] = grid.xs, grid.ys
    return out


def plot_plan(scenario: Scenario, result: PlanResult, planner: str, config, prediction: np.ndarray,
              path: str | Path, seed: int | None = None) -> Path:
    """Write the figure: repulsive, attractive and total energy surfaces (3-D, top row) and the
    scene seen from above (bottom): bounds, pedestrians' tracks with their predicted points, the
    planned path, start (red), goal (green), indirect points (yellow), the closest timed approach."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    surf = plan_surfaces(scenario, planner, config, prediction)
    X, Y = np.meshgrid(surf["x"], surf["y"])
    fig = plt.figure(figsize=(15, 9.5), dpi=80)
    grid_spec = fig.add_gridspec(2, 3, height_ratios=[1.15, 1.0], hspace=0.08, wspace=0.02)
    rep_title = ("repulsive potential (boundaries + pedestrians\nwhere they are when a straight ride gets there)"
                 if planner == "temporal" else "repulsive potential (boundaries + predicted pedestrians)")
    titles = (("repulsive", rep_title),
              ("attractive", "attractive potential (goal)"),
              ("total", "total energy surface"))
    px, py = result.path[:, 0], result.path[:, 1]
    for col, (key, title) in enumerate(titles):
        ax = fig.add_subplot(grid_spec[0, col], projection="3d")
        z = surf[key] if key == "attractive" else np.minimum(surf[key], REPULSIVE_CAP + (surf["attractive"] if key == "total" else 0.0))
        ax.plot_surface(X, Y, z, cmap="viridis", linewidth=0, antialiased=False, rstride=1, cstride=2)
        ax.set_title(title, fontsize=11)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_box_aspect((3.0, 1.0, 0.8))
        ax.view_init(elev=38, azim=-115)
        ax.tick_params(labelsize=7, pad=0)
        ax.zaxis.set_major_locator(MaxNLocator(4))
        ax.xaxis.set_major_locator(MaxNLocator(5))
        ax.yaxis.set_major_locator(MaxNLocator(3))
        if key == "total":
            zpath = np.array([potential.bilinear(_grid_of(surf), z, a, b) for a, b in zip(px, py)])
            ax.plot(px, py, zpath + 0.05, color="white", linewidth=1.5, zorder=10)
    ax = fig.add_subplot(grid_spec[1, :])
    poly = np.vstack([scenario.bounds, scenario.bounds[:1]])
    ax.fill(poly[:, 0], poly[:, 1], color="0.94", zorder=0)
    ax.plot(poly[:, 0], poly[:, 1], color="k", linewidth=2.5, label="boundaries")
    cmap = plt.get_cmap("tab10")
    view_lo = scenario.bounds.min(axis=0) - np.array([0.5, 1.0])
    view_hi = scenario.bounds.max(axis=0) + np.array([0.5, 1.0])
    for i, track in enumerate(scenario.pedestrians):
        c = cmap(i % 10)
        ax.plot(track[:, 1], track[:, 2], color=c, linewidth=1.2, alpha=0.8)
        ax.annotate("", xy=track[-1, 1:], xytext=track[-2, 1:], arrowprops=dict(arrowstyle="->", color=c, lw=1.2))
        if np.isfinite(prediction[i]).all():
            ax.plot(prediction[i, :, 0], prediction[i, :, 1], "o", color=c, markersize=3)
        shown = np.nonzero((track[:, 1] >= view_lo[0]) & (track[:, 1] <= view_hi[0])
                           & (track[:, 2] >= view_lo[1]) & (track[:, 2] <= view_hi[1] - 0.4))[0]
        if shown.size:  # label the track where it first comes into view, beside the walker
            k = shown[0]
            heading = track[min(k + 1, len(track) - 1), 1:] - track[max(k - 1, 0), 1:]
            side = 0.5 * np.array([-heading[1], heading[0]]) / max(float(np.hypot(*heading)), 1e-9)
            ax.text(track[k, 1] + side[0], track[k, 2] + side[1], f"P{i + 1}", color=c, fontsize=9,
                    ha="center", va="center", clip_on=True)
    walk = result.info.get("walk_path")
    if walk is not None:
        ax.plot(walk[:, 0], walk[:, 1], "--", color="tab:blue", linewidth=0.9, alpha=0.6,
                label="gradient walk, before the path refinement")
    ax.plot(px, py, color="tab:blue", linewidth=2.2, label=f"planned path ({planner})")
    # the scooter's position every second along the timed path, and the pedestrians then
    seg = np.hypot(*np.diff(result.path, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    ride = s[-1] / scenario.speed
    for t in np.arange(1.0, ride, 1.0):
        q = np.array([np.interp(t * scenario.speed, s, px), np.interp(t * scenario.speed, s, py)])
        ax.plot(*q, "s", color="tab:blue", markersize=4)
        ax.text(q[0], q[1] - 0.45, f"{t:.0f}s", color="tab:blue", fontsize=7, ha="center")
        peds = scenario.positions(t)
        ok = np.isfinite(peds[:, 0])
        ax.plot(peds[ok, 0], peds[ok, 1], "x", color="0.35", markersize=5)
    clearance = timed_clearance(result.path, scenario.speed, scenario.positions_at)
    ax.plot(*scenario.start, "o", color="red", markersize=11, markeredgecolor="k", label="start", zorder=5)
    ax.plot(*scenario.goal, "o", color="limegreen", markersize=11, markeredgecolor="k", label="goal", zorder=5)
    if len(result.indirect_points):
        ax.plot(result.indirect_points[:, 0], result.indirect_points[:, 1], "o", color="gold", markersize=9,
                markeredgecolor="k", label="indirect points", zorder=5)
    ax.plot([], [], "x", color="0.35", label="pedestrians when the scooter is at each 1 s mark")
    ax.set_aspect("equal")
    ax.set_xlim(view_lo[0], view_hi[0])
    ax.set_ylim(view_lo[1], view_hi[1])
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=4, fontsize=9, frameon=False)
    status = "goal reached" if result.reached_goal else "goal NOT reached"
    seed_text = f", seed {seed}" if seed is not None else ""
    fig.suptitle(f"{scenario.name}: {planner} planner{seed_text} - {status}, {result.escapes} escape(s), "
                 f"min timed clearance {clearance:.2f} m at {scenario.speed:g} m/s",
                 fontsize=13, y=0.98)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, bbox_inches="tight")
    plt.close(fig)
    return path


def _grid_of(surf: dict[str, np.ndarray]) -> potential.Grid:
    xs, ys = surf["x"], surf["y"]
    return potential.Grid(origin=(float(xs[0]), float(ys[0])), resolution=float(xs[1] - xs[0]), shape=(ys.size, xs.size))
