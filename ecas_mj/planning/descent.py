"""The paper's planner: gradient descent on the grid potential, with random-perturbation escapes (section 3.4.2).

The eight steps of section 3.4.2, as implemented:

1-2. start, goal and the predicted trajectories (N, T, 2) come in (checked by ``base.check_inputs``);
3.   the total potential (eq. 4) is built on a grid over the drivable polygon's bounding box and
     its gradient (g_x, g_y) taken by central differences;
4.   each iteration reads g_x, g_y at the current point by bilinear interpolation and steps
     ``step_m`` along the normalised negative gradient;
5.   the new point is appended to the route; consecutive points are at most ``max_step_m`` (the
     paper's 1.0) apart;
6.   a local minimum is declared when the gradient vanishes or when the last ``stuck_window``
     steps made less than ``stuck_progress`` of their length in net displacement (the walk
     oscillates); the looping tail is cut back to where the walk first arrived there (that point
     is the "indirect point"), a random perturbation moves away from it (a random direction, a
     random distance, in sub-steps that stay inside the drivable area and further than d_min
     from any obstacle) and the descent re-plans from there; caught again at the same minimum,
     the next perturbation may go ``escape_growth`` times further (up to ``escape_limit_m``), as
     randomized potential-field planners lengthen their random walks;
7.   it stops within ``goal_tolerance_m`` (the paper's 2.0) of the goal or after
     ``max_iterations``; then, optionally, the last straight stretch to the goal is appended;
8.   the route is returned as an (M, 2) array. When the goal is not reached, the path returned is
     the best found: the route up to its point closest to the goal.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ecas_mj import geometry
from ecas_mj.data import DT
from ecas_mj.planning import potential
from ecas_mj.planning.base import PlanInputs, PlanResult, check_inputs, densify


@dataclass(frozen=True)
class APFConfig:
    """Every constant of the paper's planner (potentials of eqs. 1-4 and the walk of section 3.4.2)."""

    # --- the grid (section 3.3.1: "a 2-D space divided into a grid of cells")
    resolution_m: float = 0.1  # m, cell size of the potential grid
    max_grid_bytes: int = 256 * 2**20  # bytes; a grid whose fields would need more is refused
    # --- eq. (1): attraction
    attractive_gain: float = 1.0  # h, 1/m: U_att = h * distance to the goal
    # --- eq. (2): boundary barrier (as intended; formula in potential.py)
    boundary_gain: float = 1.0  # k_b, m: scales the per-edge barrier phi (1/m)
    boundary_alpha_m: float = 0.25  # alpha, m: the small constant of eq. (2); phi and its slope at the edge grow as 1/alpha, 1/alpha^2
    boundary_influence_m: float = 1.5  # Q_b, m: edges further than this exert nothing
    # --- eq. (3): obstacle repulsion
    obstacle_gain: float = 4.0  # eta = 1/delta, m^2: U_obs = eta/2 (1/D - 1/Q*)^2
    influence_radius_m: float = 2.0  # Q*, m: obstacles further than this exert nothing
    min_distance_m: float = 0.2  # d_min, m: D is clipped here, capping U_obs at its maximum
    static_obstacle_radius_m: float = 0.3  # m: a start or goal closer than this to a static point is inside it
    # --- the walk (section 3.4.2)
    step_m: float = 0.2  # m, length of one normalised-gradient step
    max_step_m: float = 1.0  # m, the paper's bound on the distance between consecutive route points
    goal_tolerance_m: float = 2.0  # m, the paper's stop distance to the goal
    append_goal: bool = True  # after stopping within the tolerance, add the straight stretch to the goal
    max_iterations: int = 1500  # walk steps (descent steps plus perturbation sub-steps) before giving up
    boundary_margin_m: float = 0.1  # m, every route point stays at least this far inside the bounds
    # --- local minima and the random perturbation (step 6)
    stuck_window: int = 12  # steps over which progress is measured
    stuck_progress: float = 0.25  # stuck if the window's net displacement < this * window * step_m
    min_gradient: float = 1e-6  # a gradient norm below this is a minimum (or a flat top)
    escape_min_m: float = 1.0  # m, shortest random perturbation
    escape_max_m: float = 3.0  # m, longest random perturbation (first try at a minimum)
    escape_growth: float = 1.5  # each new escape near the last indirect point scales the lengths by this
    escape_limit_m: float = 10.0  # m, the longest a grown perturbation gets
    # --- predictions
    prediction_dt_s: float = DT  # s between predicted steps (the predictor's output rate, the data step)

    def __post_init__(self) -> None:
        positive = ("resolution_m", "attractive_gain", "boundary_alpha_m", "boundary_influence_m",
                    "influence_radius_m", "min_distance_m", "step_m", "max_step_m", "goal_tolerance_m",
                    "escape_min_m", "prediction_dt_s")
        for name in positive:
            value = getattr(self, name)
            if not (value > 0 and math.isfinite(value)):
                raise ValueError(f"{type(self).__name__}.{name} must be a positive finite number, got {value}")
        if self.step_m > self.max_step_m:
            raise ValueError(f"{type(self).__name__}.step_m ({self.step_m} m) exceeds max_step_m ({self.max_step_m} m)")
        if not (self.escape_min_m <= self.escape_max_m <= self.escape_limit_m) or self.escape_growth < 1:
            raise ValueError(f"{type(self).__name__}: escape_min_m <= escape_max_m <= escape_limit_m and escape_growth >= 1 required")
        if self.min_distance_m >= self.influence_radius_m:
            raise ValueError(f"{type(self).__name__}.min_distance_m must be below influence_radius_m")
        if self.max_iterations < 1 or self.stuck_window < 2:
            raise ValueError(f"{type(self).__name__}: max_iterations >= 1 and stuck_window >= 2 required")


# ----------------------------------------------------------------------------------------------
# the grid field of the paper


@dataclass(frozen=True)
class PaperField:
    """The paper's energy surfaces on a grid (all (ny, nx), dimensionless energy)."""

    grid: potential.Grid
    attractive: np.ndarray  # eq. (1)
    boundary: np.ndarray  # eq. (2)
    obstacle: np.ndarray  # eq. (3), over the union of predicted positions and static points
    distance: np.ndarray  # m, D: distance to the closest obstacle point
    total: np.ndarray  # eq. (4)
    gx: np.ndarray  # dU/dx, 1/m
    gy: np.ndarray  # dU/dy, 1/m

    @property
    def repulsive(self) -> np.ndarray:
        return self.boundary + self.obstacle


FIELD_ARRAYS = 12  # float64 (ny, nx) arrays a field build holds at once, besides the per-edge and chunk ones
DISTANCE_CHUNK = 16  # obstacle points per broadcast chunk in nearest_distance_on_grid


def field_bytes(grid: potential.Grid, n_edges: int) -> int:
    """Bytes the build of a paper field on ``grid`` needs at its peak (an estimate, from above)."""
    return grid.nbytes(FIELD_ARRAYS + n_edges + DISTANCE_CHUNK)


def make_grid(inp: PlanInputs, cfg: APFConfig) -> potential.Grid:
    """The grid over the drivable polygon, refused (ValueError) when its fields would not fit ``max_grid_bytes``."""
    grid = potential.Grid.covering(inp.polygon, cfg.resolution_m)
    need = field_bytes(grid, len(inp.polygon))
    if need > cfg.max_grid_bytes:
        ny, nx = grid.shape
        raise ValueError(
            f"potential grid of {nx} x {ny} cells at {cfg.resolution_m} m over bounds "
            f"{inp.polygon.min(axis=0).round(2).tolist()}..{inp.polygon.max(axis=0).round(2).tolist()} m would need "
            f"{need / 2**20:.0f} MiB, above the limit max_grid_bytes = {cfg.max_grid_bytes / 2**20:.0f} MiB: "
            "use a coarser resolution_m, a smaller area or raise the limit"
        )
    return grid


def obstacle_points(inp: PlanInputs) -> np.ndarray:
    """(P, 2) m: every predicted position of every present pedestrian (the paper's union) and the static points."""
    return np.vstack([inp.prediction.reshape(-1, 2), inp.static_obstacles])


def paper_field(inp: PlanInputs, cfg: APFConfig, grid: potential.Grid | None = None) -> PaperField:
    """Eqs. (1)-(4) on the grid and the gradient of the total (step 3 of section 3.4.2)."""
    grid = grid or make_grid(inp, cfg)
    xy = grid.points()
    att = potential.attractive_potential(xy, inp.goal, cfg.attractive_gain)
    bnd = potential.boundary_potential(xy, inp.normals, inp.offsets, cfg.boundary_gain,
                                       cfg.boundary_alpha_m, cfg.boundary_influence_m)
    dist = potential.nearest_distance_on_grid(grid, obstacle_points(inp), chunk=DISTANCE_CHUNK)
    obs = potential.obstacle_potential(dist, cfg.obstacle_gain, cfg.influence_radius_m, cfg.min_distance_m)
    total = potential.total_potential(att, bnd, obs)
    gx, gy = potential.grid_gradient(total, grid.resolution)
    return PaperField(grid, att, bnd, obs, dist, total, gx, gy)


# ----------------------------------------------------------------------------------------------
# the walk, shared with the time-aware planner


@dataclass(frozen=True)
class Walk:
    path: np.ndarray  # (M, 2) m
    arc_length: np.ndarray  # (M,) m, along the path
    reached_goal: bool
    iterations: int
    escapes: int
    indirect_points: np.ndarray  # (E, 2) m


# gradient_at(x, y, s) -> (dU/dx, dU/dy) at world point (x, y) m reached after arc length s m
GradientFn = Callable[[float, float, float], tuple[float, float]]
# inside_obstacle(x, y, s) -> True where (x, y) m, reached after arc length s m, is within d_min of an obstacle
ObstacleFn = Callable[[float, float, float], bool]


def gradient_walk(inp: PlanInputs, gradient_at: GradientFn, cfg: APFConfig, rng: np.random.Generator,
                  inside_obstacle: ObstacleFn | None = None) -> Walk:
    """Steps 4-8 of section 3.4.2 on any potential whose gradient ``gradient_at`` gives.

    A random perturbation stops before it would leave the drivable area, enter a static obstacle
    or (with ``inside_obstacle``) come within d_min of an obstacle of the field: it explores, it
    does not jump through what the field marks as occupied.
    """
    goal = inp.goal
    gx_goal, gy_goal = float(goal[0]), float(goal[1])
    normals, offsets = inp.normals, inp.offsets
    static = inp.static_obstacles
    static_r = cfg.static_obstacle_radius_m
    margin = cfg.boundary_margin_m
    step = cfg.step_m
    window = cfg.stuck_window
    min_progress = cfg.stuck_progress * window * step
    edges = [(float(a), float(b), float(c) - margin) for (a, b), c in zip(normals, offsets)]

    def inside(x: float, y: float) -> bool:  # potential.inside for one point, without numpy overhead
        return all(a * x + b * y <= c for a, b, c in edges)

    def blocked(q: np.ndarray, arc: float) -> bool:
        if not inside(float(q[0]), float(q[1])):
            return True
        if static.shape[0] and bool((np.hypot(*(static - q).T) < static_r).any()):
            return True
        return inside_obstacle is not None and inside_obstacle(float(q[0]), float(q[1]), arc)

    px = [float(inp.start[0])]
    py = [float(inp.start[1])]
    s = [0.0]
    x, y = px[0], py[0]
    iterations = escapes = 0
    indirect: list[tuple[float, float]] = []
    since_escape = 0  # route index where the current descent leg began
    reach = 1.0  # growth factor of the perturbation lengths at the current minimum
    reached = math.hypot(x - gx_goal, y - gy_goal) <= cfg.goal_tolerance_m

    while not reached and iterations < cfg.max_iterations:
        iterations += 1
        gx, gy = gradient_at(x, y, s[-1])
        norm = math.hypot(gx, gy)
        stuck = not (norm >= cfg.min_gradient)  # also catches NaN
        if not stuck:
            nx_, ny_ = x - step * gx / norm, y - step * gy / norm
            if not inside(nx_, ny_):
                q = geometry.project_inside(np.array([nx_, ny_]), normals, offsets, margin)
                nx_, ny_ = float(q[0]), float(q[1])
            s.append(s[-1] + math.hypot(nx_ - x, ny_ - y))
            px.append(nx_)
            py.append(ny_)
            x, y = nx_, ny_
            reached = math.hypot(x - gx_goal, y - gy_goal) <= cfg.goal_tolerance_m
            n = len(px)
            if not reached and n - 1 - since_escape >= window:
                stuck = math.hypot(x - px[n - 1 - window], y - py[n - 1 - window]) < min_progress
        if stuck and not reached:
            # cut the loop: back to the first point of the last window that lies near where we are
            n = len(px)
            first = max(since_escape, n - 1 - window)
            cut = n - 1
            for j in range(first, n):
                if math.hypot(px[j] - x, py[j] - y) <= 2.0 * step:
                    cut = j
                    break
            del px[cut + 1:], py[cut + 1:], s[cut + 1:]
            x, y = px[-1], py[-1]
            # caught again in the same minimum: perturb further (a deep minimum has a wide basin)
            again = bool(indirect) and math.hypot(x - indirect[-1][0], y - indirect[-1][1]) <= cfg.escape_max_m
            reach = min(reach * cfg.escape_growth, cfg.escape_limit_m / cfg.escape_max_m) if again else 1.0
            indirect.append((x, y))
            escapes += 1
            # the random perturbation out of the minimum (step 6), then re-plan from there
            theta = rng.uniform(0.0, 2.0 * math.pi)
            length = reach * rng.uniform(cfg.escape_min_m, cfg.escape_max_m)
            direction = np.array([math.cos(theta), math.sin(theta)])
            for q in densify(np.array([x, y]), np.array([x, y]) + length * direction, step):
                if iterations >= cfg.max_iterations or blocked(q, s[-1] + math.hypot(q[0] - x, q[1] - y)):
                    break
                iterations += 1
                nx_, ny_ = float(q[0]), float(q[1])
                s.append(s[-1] + math.hypot(nx_ - x, ny_ - y))
                px.append(nx_)
                py.append(ny_)
                x, y = nx_, ny_
                if math.hypot(x - gx_goal, y - gy_goal) <= cfg.goal_tolerance_m:
                    reached = True
                    break
            since_escape = len(px) - 1

    path = np.column_stack([px, py])
    arc = np.asarray(s)
    if reached:
        if cfg.append_goal and math.hypot(x - gx_goal, y - gy_goal) > 1e-9:
            tail = densify(path[-1], goal, step)
            arc = np.concatenate([arc, arc[-1] + np.cumsum(np.hypot(*np.diff(np.vstack([path[-1:], tail]), axis=0).T))])
            path = np.vstack([path, tail])
    else:
        best = int(np.argmin(np.hypot(path[:, 0] - gx_goal, path[:, 1] - gy_goal)))
        path, arc = path[:best + 1], arc[:best + 1]
    points = np.asarray(indirect, dtype=np.float64).reshape(-1, 2)
    return Walk(path, arc, bool(reached), iterations, escapes, points)


# ----------------------------------------------------------------------------------------------
# the paper's planner


def plan_paper(start, goal, prediction, bounds, static_obstacles=None, config: APFConfig | None = None,
               rng: np.random.Generator | None = None, *, speed: float | None = None) -> PlanResult:
    """The paper's planner: the walk of section 3.4.2 on the grid potential of eqs. (1)-(4).

    ``speed`` is accepted for interface parity; the paper's field has no time in it.
    """
    t0 = time.perf_counter()
    cfg = config or APFConfig()
    rng = rng if rng is not None else np.random.default_rng(0)
    inp = check_inputs(start, goal, prediction, bounds, static_obstacles, cfg.static_obstacle_radius_m)
    field = paper_field(inp, cfg)
    grid, fx, fy, dist = field.grid, field.gx, field.gy, field.distance

    def gradient_at(x: float, y: float, s: float) -> tuple[float, float]:
        return potential.bilinear(grid, fx, x, y), potential.bilinear(grid, fy, x, y)

    def inside_obstacle(x: float, y: float, s: float) -> bool:
        return potential.bilinear(grid, dist, x, y) < cfg.min_distance_m

    walk = gradient_walk(inp, gradient_at, cfg, rng, inside_obstacle)
    return PlanResult(path=walk.path, reached_goal=walk.reached_goal, iterations=walk.iterations,
                      escapes=walk.escapes, indirect_points=walk.indirect_points,
                      plan_time_ms=(time.perf_counter() - t0) * 1e3, info={"grid_shape": grid.shape})
