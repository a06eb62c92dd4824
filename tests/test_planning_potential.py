"""The fields of eqs. (1)-(4): values, continuity, gradients, and the vectorised vs loop versions."""

from __future__ import annotations

import numpy as np
import pytest

from ecas_mj import geometry as G
from ecas_mj.planning import potential as P

RECT = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 6.0], [0.0, 6.0]])


def test_attractive_is_gain_times_euclidean_distance():
    xy = np.array([[3.0, 4.0], [0.0, 0.0], [-1.0, 2.0]])
    goal = np.array([0.0, 0.0])
    np.testing.assert_allclose(P.attractive_potential(xy, goal, 2.0), [10.0, 0.0, 2.0 * np.sqrt(5.0)], atol=1e-12)
    g = P.attractive_gradient(xy, goal, 2.0)
    np.testing.assert_allclose(g[0], [1.2, 1.6], atol=1e-12)
    np.testing.assert_allclose(g[1], [0.0, 0.0], atol=1e-12)  # no NaN at the goal


def test_convex_polygon_orders_counter_clockwise_and_rejects_bad_shapes():
    np.testing.assert_allclose(G.convex_polygon(RECT[::-1]), RECT[::-1][::-1])
    with pytest.raises(ValueError, match="not convex"):
        G.convex_polygon(np.array([[0, 0], [4, 0], [1, 1], [0, 4]], dtype=float))
    with pytest.raises(ValueError, match="zero area"):
        G.convex_polygon(np.array([[0, 0], [1, 1], [2, 2]], dtype=float))
    with pytest.raises(ValueError, match=r"\(K >= 3, 2\)"):
        G.convex_polygon(np.zeros((2, 2)))


def test_halfplanes_give_signed_distances_positive_inside():
    normals, offsets = G.halfplanes(RECT)
    d = G.edge_distances(np.array([2.0, 1.0]), normals, offsets)
    np.testing.assert_allclose(np.sort(d), [1.0, 2.0, 5.0, 8.0], atol=1e-12)
    assert G.inside(np.array([2.0, 1.0]), normals, offsets)
    assert not G.inside(np.array([2.0, -0.1]), normals, offsets)
    q = G.project_inside(np.array([[12.0, -3.0], [5.0, 3.0]]), normals, offsets, 0.1)
    np.testing.assert_allclose(q, [[9.9, 0.1], [5.0, 3.0]], atol=1e-12)


def test_boundary_barrier_rises_toward_and_past_the_edge_and_is_smooth():
    alpha, qb = 0.25, 1.5
    d = np.linspace(-1.0, 3.0, 4001)
    phi = P.boundary_barrier(d, alpha, qb)
    assert np.all(np.diff(phi) <= 1e-12)  # never rises moving inwards
    assert np.all(phi[d > qb] == 0.0)  # nothing in the middle of the sidewalk
    assert phi[np.argmin(np.abs(d))] == pytest.approx(1 / alpha - 1 / (alpha + qb) - qb / (alpha + qb) ** 2, abs=1e-9)
    # continuous with a continuous slope at the edge (d = 0) and at the influence distance
    for at in (0.0, qb):
        lo, hi = P.boundary_barrier(np.array([at - 1e-7, at + 1e-7]), alpha, qb)
        assert lo == pytest.approx(hi, abs=1e-5)
        s_lo, s_hi = P.boundary_barrier_slope(np.array([at - 1e-6, at + 1e-6]), alpha, qb)
        assert s_lo == pytest.approx(s_hi, rel=1e-4, abs=1e-4)
    # the slope is the derivative
    fd = np.gradient(phi, d)
    np.testing.assert_allclose(P.boundary_barrier_slope(d, alpha, qb)[5:-5], fd[5:-5], rtol=2e-2, atol=2e-2)


def test_boundary_gradient_points_out_and_matches_finite_differences():
    normals, offsets = G.halfplanes(RECT)
    q = np.array([[5.0, 0.5], [0.7, 3.0], [5.0, 3.0], [5.0, -0.3]])
    g = P.boundary_gradient(q, normals, offsets, 1.0, 0.25, 1.5)
    h = 1e-6
    for axis in (0, 1):
        e = np.zeros(2)
        e[axis] = h
        fd = (P.boundary_potential(q + e, normals, offsets, 1.0, 0.25, 1.5)
              - P.boundary_potential(q - e, normals, offsets, 1.0, 0.25, 1.5)) / (2 * h)
        np.testing.assert_allclose(g[:, axis], fd, rtol=1e-5, atol=1e-6)
    assert g[0, 1] < 0 and g[1, 0] < 0  # uphill is towards the nearby edge: descent pushes inwards
    np.testing.assert_allclose(g[2], [0.0, 0.0], atol=1e-12)


def test_obstacle_potential_is_eq3_capped_at_d_min():
    eta, q_star, d_min = 4.0, 2.0, 0.2
    d = np.array([0.0, 0.1, 0.2, 1.0, 2.0, 2.5])
    u = P.obstacle_potential(d, eta, q_star, d_min)
    top = 0.5 * eta * (1 / d_min - 1 / q_star) ** 2
    np.testing.assert_allclose(u, [top, top, top, 0.5 * eta * 0.25, 0.0, 0.0], atol=1e-12)
    dd = np.linspace(0.25, 2.5, 1000)
    fd = np.gradient(P.obstacle_potential(dd, eta, q_star, d_min), dd)
    np.testing.assert_allclose(P.obstacle_potential_slope(dd, eta, q_star, d_min)[2:-2], fd[2:-2], rtol=2e-2, atol=1e-3)


def test_vectorised_distance_and_field_equal_the_loop_versions():
    rng = np.random.default_rng(3)
    grid = P.Grid(origin=(-1.0, 0.5), resolution=0.25, shape=(13, 21))
    points = rng.uniform([-2, 0], [5, 4], size=(37, 2))
    np.testing.assert_allclose(P.nearest_distance_on_grid(grid, points, chunk=5), P.nearest_distance_loop(grid, points), atol=1e-12)
    vec = P.obstacle_potential(P.nearest_distance_on_grid(grid, points), 4.0, 2.0, 0.2)
    np.testing.assert_allclose(vec, P.obstacle_potential_loop(grid, points, 4.0, 2.0, 0.2), atol=1e-12)
    assert np.isinf(P.nearest_distance_on_grid(grid, np.zeros((0, 2)))).all()


def test_grid_covering_and_bilinear_interpolation_is_exact_on_linear_fields():
    grid = P.Grid.covering(RECT, 0.1)
    assert grid.shape == (61, 101) and grid.origin == (0.0, 0.0)
    xy = grid.points()
    field = 2.0 * xy[..., 0] - 3.0 * xy[..., 1] + 1.0
    for x, y in ((0.0, 0.0), (3.33, 2.71), (10.0, 6.0), (9.99, 0.01)):
        assert P.bilinear(grid, field, x, y) == pytest.approx(2 * x - 3 * y + 1, abs=1e-9)
    gx, gy = P.grid_gradient(field, grid.resolution)
    np.testing.assert_allclose(gx, 2.0, atol=1e-9)
    np.testing.assert_allclose(gy, -3.0, atol=1e-9)
    assert grid.nbytes(3) == 61 * 101 * 8 * 3
    with pytest.raises(ValueError, match="resolution"):
        P.Grid.covering(RECT, 0.0)
