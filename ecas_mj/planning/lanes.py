"""Lane-shift paths: smooth sideways moves to a parallel line towards the finish, candidates beside the planner's.

The potential-field planners return paths that the gradient bends wherever the field is steep, at
any curvature; the timed speed plan (``ecas_mj.planning.speed``) can only slow down for a sharp
bend, and a bend sharper than the scooter can lean through at its speed is no plan at all. These
paths are the other kind of candidate: from the scooter's position, a shift of ``offset`` metres
across the start -> goal direction over a ramp whose length grows with the speed (a smoothstep,
whose largest curvature is 6 |offset| / ramp^2), then parallel to that direction up to the finish
line through the goal. The speed plan picks among them and the planner's paths by cost.
"""

from __future__ import annotations

import numpy as np

from ecas_mj import geometry


def lane_shift_paths(position: np.ndarray, start: np.ndarray, goal: np.ndarray, offsets: tuple[float, ...],
                     ramp_m: float, bounds: np.ndarray, margin_m: float = 0.5, spacing_m: float = 0.25) -> list[np.ndarray]:
    """One path (P, 2) m per offset [m, positive to the left of start -> goal], from ``position``
    to the finish line through ``goal``, kept ``margin_m`` inside the convex ``bounds``; offsets
    that the bounds cut to within 0.25 m of another's are dropped. Empty past the finish line."""
    position, start, goal = (np.asarray(v, dtype=np.float64) for v in (position, start, goal))
    axis = goal - start
    axis = axis / max(float(np.hypot(*axis)), 1e-12)
    across = np.array([-axis[1], axis[0]])
    ahead = float((goal - position) @ axis)  # m along the axis to the finish line
    if ahead <= spacing_m:
        return []
    normals, offs = geometry.halfplanes(geometry.convex_polygon(bounds))
    u = np.arange(0.0, ahead + 1e-9, spacing_m)
    if u[-1] < ahead - 1e-9:
        u = np.append(u, ahead)
    ramp = min(max(ramp_m, 1e-6), ahead)
    r = np.clip(u / ramp, 0.0, 1.0)
    shape = 3 * r**2 - 2 * r**3  # 0 -> 1 with zero slope at both ends
    out: list[np.ndarray] = []
    reached: list[float] = []
    for offset in offsets:
        path = position + u[:, None] * axis + (offset * shape)[:, None] * across
        path = geometry.project_inside(path, normals, offs, margin_m)
        path[0] = position
        final = float((path[-1] - position) @ across)
        if any(abs(final - other) < 0.25 for other in reached):
            continue
        reached.append(final)
        out.append(path)
    return out
