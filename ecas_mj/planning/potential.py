"""The potential fields of the eCAS paper (eqs. 1-4) as pure numpy functions, and the grid they live on.

Conventions: positions are world-frame metres, arrays of points end in a last axis of 2 (x, y);
a field on a grid is a (ny, nx) array, row j at y = origin_y + j * resolution, column i at
x = origin_x + i * resolution. Potentials are dimensionless "energy" (the paper gives no unit);
gains carry whatever unit makes each term dimensionless, stated at each function.

Where the paper's equations are wrong or vague (see ``PAPER_NOTES.md``):

* eq. (1) has a minus sign under the square root: the attractive potential here is the Euclidean
  distance to the goal times ``h``.
* eq. (2), ``1 / (alpha + sum_i (g_i + |g_i|))``, is largest *inside* the region (the sum is zero
  there) and falls off outside, the opposite of a barrier. What is implemented is its intent, in
  the same ``1 / (alpha + distance)`` shape, one term per boundary edge ``i`` of the convex
  drivable polygon, with ``d_i`` the signed distance to edge ``i`` (positive inside)::

      phi(d) = 1/(alpha + d) - 1/(alpha + Q_b) + (d - Q_b)/(alpha + Q_b)^2    0 <= d <= Q_b
      phi(d) = 0                                                             d > Q_b
      phi(d) = phi(0) + phi'(0) d                                            d < 0
      U_bnd(q) = k_b * sum_i phi(d_i(q))

  It rises toward the edge (as 1/(alpha + d) does), is exactly zero further than Q_b from every
  edge (no pull in the middle of the sidewalk; the linear term makes value and slope vanish
  together at Q_b), and keeps rising past the edge with the slope it has there, so that a point
  outside is pushed back in. Value and slope are continuous everywhere.
* eq. (3) names its gain both delta and sigma, says "sigma/2 is the maximum potential" and is
  infinite at D = 0. Implemented: ``U_obs = eta/2 * (1/D - 1/Q*)^2`` for ``D <= Q*``, else 0, with
  ``eta = 1/delta`` and D clipped below at ``d_min`` so the maximum, ``eta/2 (1/d_min - 1/Q*)^2``,
  is finite (the field stays plottable and its gradient finite). D is the distance to the closest
  obstacle point: every predicted pedestrian position (the paper's union over the horizon) and
  every static obstacle point.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ecas_mj.geometry import edge_distances  # the g_i of eq. (2)

FLOAT_BYTES = 8  # bytes per float64 cell


@dataclass(frozen=True)
class Grid:
    """A regular grid over the riding area; cell (j, i) is the point (x0 + i*res, y0 + j*res)."""

    origin: tuple[float, float]  # m, world (x, y) of cell (0, 0)
    resolution: float  # m, spacing between neighbouring cells in x and in y
    shape: tuple[int, int]  # (ny, nx): number of rows (y) and columns (x)

    @classmethod
    def covering(cls, polygon: np.ndarray, resolution: float) -> "Grid":
        """The smallest grid at ``resolution`` whose cells cover the bounding box of ``polygon`` (K, 2) m."""
        if not (resolution > 0 and math.isfinite(resolution)):
            raise ValueError(f"grid resolution must be a positive number of metres, got {resolution}")
        lo = polygon.min(axis=0)
        hi = polygon.max(axis=0)
        nx = int(math.ceil((hi[0] - lo[0]) / resolution - 1e-9)) + 1
        ny = int(math.ceil((hi[1] - lo[1]) / resolution - 1e-9)) + 1
        return cls(origin=(float(lo[0]), float(lo[1])), resolution=float(resolution), shape=(ny, nx))

    @property
    def cells(self) -> int:
        return self.shape[0] * self.shape[1]

    @property
    def xs(self) -> np.ndarray:
        """(nx,) m, the x of every column."""
        return self.origin[0] + self.resolution * np.arange(self.shape[1])

    @property
    def ys(self) -> np.ndarray:
        """(ny,) m, the y of every row."""
        return self.origin[1] + self.resolution * np.arange(self.shape[0])

    def points(self) -> np.ndarray:
        """(ny, nx, 2) m, the world position of every cell."""
        x, y = np.meshgrid(self.xs, self.ys)
        return np.stack([x, y], axis=-1)

    def nbytes(self, arrays: int = 1) -> int:
        """Bytes that ``arrays`` float64 fields of this grid take."""
        return self.cells * FLOAT_BYTES * arrays


# ----------------------------------------------------------------------------------------------
# eq. (1): attraction to the goal


def attractive_potential(xy: np.ndarray, goal: np.ndarray, gain: float) -> np.ndarray:
    """Eq. (1), typo fixed: ``h * |q - goal|``. ``xy`` (..., 2) m, ``goal`` (2,) m, ``gain`` h in 1/m."""
    d = np.asarray(xy) - np.asarray(goal)
    return gain * np.hypot(d[..., 0], d[..., 1])


def attractive_gradient(xy: np.ndarray, goal: np.ndarray, gain: float) -> np.ndarray:
    """(..., 2) 1/m, gradient of eq. (1): ``h`` times the unit vector from the goal (0 at the goal)."""
    d = np.asarray(xy, dtype=np.float64) - np.asarray(goal)
    n = np.hypot(d[..., 0], d[..., 1])[..., None]
    return gain * np.divide(d, n, out=np.zeros_like(d), where=n > 0)


# ----------------------------------------------------------------------------------------------
# eq. (2): the boundary barrier (its intent; the formula is in the module docstring)


def boundary_barrier(d: np.ndarray, alpha: float, influence: float) -> np.ndarray:
    """phi(d) of the module docstring (1/m) for signed edge distances ``d`` m (positive inside)."""
    d = np.asarray(d, dtype=np.float64)
    a_q = alpha + influence
    dc = np.clip(d, 0.0, influence)
    inner = 1.0 / (alpha + dc) - 1.0 / a_q + (dc - influence) / a_q**2
    edge = 1.0 / alpha - 1.0 / a_q - influence / a_q**2  # phi(0)
    edge_slope = -1.0 / alpha**2 + 1.0 / a_q**2  # phi'(0)
    return np.where(d >= 0.0, inner, edge + edge_slope * d)


def boundary_barrier_slope(d: np.ndarray, alpha: float, influence: float) -> np.ndarray:
    """d phi / d d in 1/m^2: negative (the barrier falls away from the edge), 0 beyond Q_b."""
    d = np.asarray(d, dtype=np.float64)
    a_q = alpha + influence
    return -1.0 / (alpha + np.clip(d, 0.0, influence)) ** 2 + 1.0 / a_q**2


def boundary_potential(xy: np.ndarray, normals: np.ndarray, offsets: np.ndarray,
                       gain: float, alpha: float, influence: float) -> np.ndarray:
    """Eq. (2), as intended: ``k_b * sum_i phi(d_i(q))`` over the K edges. ``xy`` (..., 2) m,
    ``alpha`` m (small), ``influence`` Q_b m, ``gain`` k_b in m (phi is in 1/m)."""
    return gain * boundary_barrier(edge_distances(xy, normals, offsets), alpha, influence).sum(axis=-1)


def boundary_gradient(xy: np.ndarray, normals: np.ndarray, offsets: np.ndarray,
                      gain: float, alpha: float, influence: float) -> np.ndarray:
    """(..., 2), gradient of :func:`boundary_potential` (d_i = b_i - n_i.q, so grad d_i = -n_i)."""
    slope = boundary_barrier_slope(edge_distances(xy, normals, offsets), alpha, influence)
    return -gain * slope @ normals


# ----------------------------------------------------------------------------------------------
# eq. (3): repulsion from the closest obstacle


def nearest_distance_on_grid(grid: Grid, points: np.ndarray, chunk: int = 16) -> np.ndarray:
    """(ny, nx) m, distance from every cell to the closest of ``points`` (K, 2) m; inf if K = 0.

    Exact and vectorised: squared distance splits into an x part (K, nx) and a y part (K, ny), so
    a chunk of points costs one broadcast sum (chunk, ny, nx) and a min; memory is bounded by
    ``chunk`` grids.
    """
    best = np.full(grid.shape, np.inf)
    points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if points.shape[0] == 0:
        return best
    dx2 = (grid.xs[None, :] - points[:, 0:1]) ** 2  # (K, nx)
    dy2 = (grid.ys[None, :] - points[:, 1:2]) ** 2  # (K, ny)
    for k in range(0, points.shape[0], chunk):
        np.minimum(best, (dy2[k:k + chunk, :, None] + dx2[k:k + chunk, None, :]).min(axis=0), out=best)
    return np.sqrt(best)


def nearest_distance_loop(grid: Grid, points: np.ndarray) -> np.ndarray:
    """The same as :func:`nearest_distance_on_grid`, written as plain loops over cells and points.

    The straightforward version, kept as a reference for the tests and the benchmark's comparison.
    """
    ny, nx = grid.shape
    xs, ys = grid.xs.tolist(), grid.ys.tolist()
    pts = [(float(px), float(py)) for px, py in np.asarray(points, dtype=np.float64).reshape(-1, 2)]
    out = np.full(grid.shape, np.inf)
    for j in range(ny):
        y = ys[j]
        for i in range(nx):
            x = xs[i]
            best = math.inf
            for px, py in pts:
                d = math.hypot(x - px, y - py)
                if d < best:
                    best = d
            out[j, i] = best
    return out


def obstacle_potential(distance: np.ndarray, gain: float, q_star: float, d_min: float) -> np.ndarray:
    """Eq. (3): ``eta/2 (1/D - 1/Q*)^2`` for D <= Q*, else 0, with D clipped below at ``d_min``.

    ``distance`` D (...) m to the closest obstacle; ``gain`` eta = 1/delta in m^2; ``q_star`` Q*
    m, the influence radius; ``d_min`` m, the distance below which the potential stays at its
    maximum eta/2 (1/d_min - 1/Q*)^2 (the paper's "maximum potential").
    """
    d = np.maximum(np.asarray(distance, dtype=np.float64), d_min)
    return np.where(d <= q_star, 0.5 * gain * (1.0 / d - 1.0 / q_star) ** 2, 0.0)


def obstacle_potential_slope(distance: np.ndarray, gain: float, q_star: float, d_min: float) -> np.ndarray:
    """dU/dD of :func:`obstacle_potential`: ``-eta (1/D - 1/Q*) / D^2`` inside (d_min, Q*], else 0."""
    d = np.asarray(distance, dtype=np.float64)
    dc = np.maximum(d, d_min)
    return np.where((d > d_min) & (d <= q_star), -gain * (1.0 / dc - 1.0 / q_star) / dc**2, 0.0)


def obstacle_potential_loop(grid: Grid, points: np.ndarray, gain: float, q_star: float, d_min: float) -> np.ndarray:
    """Eq. (3) on the grid computed cell by cell in Python loops (the benchmark's comparison)."""
    dist = nearest_distance_loop(grid, points)
    out = np.zeros(grid.shape)
    for j in range(grid.shape[0]):
        for i in range(grid.shape[1]):
            d = max(dist[j, i], d_min)
            if d <= q_star:
                out[j, i] = 0.5 * gain * (1.0 / d - 1.0 / q_star) ** 2
    return out


# ----------------------------------------------------------------------------------------------
# eq. (4) and the negative gradient of section 3.4.2


def total_potential(*terms: np.ndarray) -> np.ndarray:
    """Eq. (4): ``U = U_att + U_rep``, the repulsion being the boundary and obstacle terms."""
    total = np.array(terms[0], dtype=np.float64)
    for term in terms[1:]:
        total = total + term
    return total


def grid_gradient(field: np.ndarray, resolution: float) -> tuple[np.ndarray, np.ndarray]:
    """(g_x, g_y), each (ny, nx): the gradient of a grid field by central differences (one-sided
    at the edges), per metre. The walk steps along the negative of it."""
    gy, gx = np.gradient(field, resolution)
    return gx, gy


def bilinear(grid: Grid, field: np.ndarray, x: float, y: float) -> float:
    """The grid field at world point (x, y) m by bilinear interpolation; clamped to the grid's edge."""
    ny, nx = grid.shape
    u = min(max((x - grid.origin[0]) / grid.resolution, 0.0), nx - 1.0)
    v = min(max((y - grid.origin[1]) / grid.resolution, 0.0), ny - 1.0)
    i, j = min(int(u), nx - 2), min(int(v), ny - 2)
    fu, fv = u - i, v - j
    row0, row1 = field[j], field[j + 1]
    return float((row0[i] * (1 - fu) + row0[i + 1] * fu) * (1 - fv) + (row1[i] * (1 - fu) + row1[i + 1] * fu) * fv)
