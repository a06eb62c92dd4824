"""Plane geometry in world-frame metres: convex polygons and boxes as half-planes, signed edge distances."""

from __future__ import annotations

import numpy as np


def box(area: tuple[float, float, float, float]) -> np.ndarray:
    """(4, 2) m, the counter-clockwise corners of the box ``(xmin, ymin, xmax, ymax)`` m."""
    x0, y0, x1, y1 = area
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=float)


def convex_polygon(polygon: np.ndarray, where: str = "bounds") -> np.ndarray:
    """Check that ``polygon`` (K, 2) m is a convex polygon (K >= 3, no repeated vertex, non-zero
    area); return it as float64 in counter-clockwise order. ``where`` names it in errors."""
    poly = np.asarray(polygon, dtype=np.float64)
    if poly.ndim != 2 or poly.shape[1] != 2 or poly.shape[0] < 3:
        raise ValueError(f"{where}: a polygon must be a (K >= 3, 2) array of [x, y] vertices, got shape {poly.shape}")
    if not np.isfinite(poly).all():
        raise ValueError(f"{where}: polygon vertices must be finite numbers")
    edges = np.roll(poly, -1, axis=0) - poly
    if (np.hypot(edges[:, 0], edges[:, 1]) < 1e-9).any():
        raise ValueError(f"{where}: polygon has a repeated vertex")
    area2 = float(np.sum(poly[:, 0] * np.roll(poly[:, 1], -1) - np.roll(poly[:, 0], -1) * poly[:, 1]))
    if abs(area2) < 1e-9:
        raise ValueError(f"{where}: polygon has zero area")
    if area2 < 0:
        poly = poly[::-1].copy()
        edges = np.roll(poly, -1, axis=0) - poly
    turn = edges[:, 0] * np.roll(edges[:, 1], -1) - edges[:, 1] * np.roll(edges[:, 0], -1)
    if (turn < -1e-9).any():
        raise ValueError(f"{where}: polygon is not convex (the drivable area must be a convex region)")
    return poly


def halfplanes(polygon: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The linear constraints ``normals @ q <= offsets`` of a counter-clockwise convex polygon.

    Returns ``normals`` (K, 2), unit outward normals of the K edges, and ``offsets`` (K,) m, so
    that ``offsets - normals @ q`` is the signed distance from q to each edge's line (positive inside).
    """
    edges = np.roll(polygon, -1, axis=0) - polygon
    normals = np.stack([edges[:, 1], -edges[:, 0]], axis=1)
    normals /= np.hypot(normals[:, 0], normals[:, 1])[:, None]
    offsets = np.einsum("kd,kd->k", normals, polygon)
    return normals, offsets


def edge_distances(xy: np.ndarray, normals: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """(..., K) m, signed distance of points ``xy`` (..., 2) to each edge line, positive inside."""
    return offsets - np.asarray(xy) @ normals.T


def inside(xy: np.ndarray, normals: np.ndarray, offsets: np.ndarray, margin: float = 0.0) -> np.ndarray:
    """(...,) bool: the points lie inside the region by at least ``margin`` m."""
    return (edge_distances(xy, normals, offsets) >= margin).all(axis=-1)


def project_inside(q: np.ndarray, normals: np.ndarray, offsets: np.ndarray, margin: float) -> np.ndarray:
    """Move points (..., 2) m back inside the region shrunk by ``margin`` m (no-op for those inside).

    Pushes along the most violated edge normal, a few rounds; for the convex regions used here
    (a handful of edges, corners far wider than the margin) that lands inside.
    """
    q = np.array(q, dtype=np.float64)
    flat = q.reshape(-1, 2)
    for _ in range(4):
        d = offsets - flat @ normals.T - margin  # (P, K)
        k = np.argmin(d, axis=1)
        worst = d[np.arange(flat.shape[0]), k]
        if not (worst < 0).any():
            break
        flat = flat + np.minimum(worst, 0.0)[:, None] * normals[k]
    return flat.reshape(q.shape)


def inside_polygon(q: np.ndarray, polygon: np.ndarray, margin: float = 0.0) -> bool:
    """Whether the point ``q`` (2,) m lies inside the convex ``polygon`` (K, 2) m by at least ``margin`` m."""
    normals, offsets = halfplanes(convex_polygon(polygon))
    return bool((edge_distances(q, normals, offsets) >= margin).all())


def segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(...,) m: distances from points p (..., 2) to the segments a -> b (broadcast against p, (..., 2) or (2,))."""
    ab = b - a
    u = np.clip(np.sum((p - a) * ab, axis=-1) / np.maximum(np.sum(ab * ab, axis=-1), 1e-12), 0.0, 1.0)
    return np.hypot(*np.moveaxis(p - (a + u[..., None] * ab), -1, 0))
