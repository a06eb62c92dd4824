"""Composite masses, centres of mass and inertias of the scooter-plus-rider bodies (scooter.xml).

Each body of ``ecas_mj/assets/scooter/scooter.xml`` is a set of uniform solids (boxes,
cylinders, spheres) whose masses come from the sources cited in the model's README.md: a
Xiaomi/Segway-class scooter of 12.5 kg and a 75 kg, 1.75 m male rider split by de Leva (1996).
This script sums them (parallel-axis theorem) and prints the ``<inertial>`` lines of the XML, so
every inertia in the model can be re-derived. Run: ``python scripts/scooter_inertia.py``.
"""

from __future__ import annotations

import numpy as np

RIDER_MASS = 75.0  # kg
# de Leva (1996), Table 4, males: segment mass as a fraction of body mass
DE_LEVA = {"head": 0.0694, "trunk": 0.4346, "upper_arm": 0.0271, "forearm": 0.0162,
           "hand": 0.0061, "thigh": 0.1416, "shank": 0.0433, "foot": 0.0137}


def box(m, size):
    """Inertia about the centre of a uniform box with full edge lengths ``size`` (x, y, z) [m]."""
    a, b, c = size
    return m / 12.0 * np.diag([b * b + c * c, a * a + c * c, a * a + b * b])


def rod(m, p0, p1, radius):
    """A uniform solid cylinder from p0 to p1 [m]: (centre, inertia about the centre, world axes)."""
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    axis = p1 - p0
    length = np.linalg.norm(axis)
    u = axis / length
    i_ax = 0.5 * m * radius**2
    i_tr = m * (3 * radius**2 + length**2) / 12.0
    inertia = i_tr * np.eye(3) + (i_ax - i_tr) * np.outer(u, u)
    return (p0 + p1) / 2, inertia


def sphere(m, r):
    return 0.4 * m * r * r * np.eye(3)


def composite(parts):
    """parts: list of (mass, centre (3,), inertia about centre (3,3)) -> (mass, com, inertia about com)."""
    mass = sum(p[0] for p in parts)
    com = sum(p[0] * np.asarray(p[1]) for p in parts) / mass
    inertia = np.zeros((3, 3))
    for m, c, i in parts:
        d = np.asarray(c) - com
        inertia += i + m * (d @ d * np.eye(3) - np.outer(d, d))
    return mass, com, inertia


def fmt(name, mass, com, inertia):
    full = [inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1], inertia[0, 2], inertia[1, 2]]
    pos = " ".join(f"{v:.4f}" for v in com)
    fi = " ".join(f"{v:.5g}" for v in full)
    return f'{name:12s} <inertial pos="{pos}" mass="{mass:.3f}" fullinertia="{fi}"/>'


def seg(name):
    return DE_LEVA[name] * RIDER_MASS


def main() -> None:
    out = []
    # --- scooter (frames of scooter.xml: x forward, z up; deck frame at the rear axle) -------------
    deck = composite([
        (5.6, np.array((0.40, 0, 0.03)), box(5.6, (0.56, 0.15, 0.04))),  # deck with the battery pack inside
        (0.8, *rod(0.8, (0.66, 0, 0.03), (0.83, 0, 0.19), 0.03)),  # neck and folding joint
        (0.8, np.zeros(3), sphere(0.8, 0.06)),  # hub-motor stator (fixed to the frame)
        (0.6, np.array((0.0, 0, 0.13)), box(0.6, (0.25, 0.09, 0.02))),  # rear fender, kickstand, lights
    ])
    out.append(fmt("deck", *deck))
    lam = np.deg2rad(11.0)
    ax = np.array([-np.sin(lam), 0, np.cos(lam)])
    fork = composite([
        (1.5, *rod(1.5, 0.12 * ax, 0.94 * ax, 0.018)),  # stem tube with folding latch
        (0.6, *rod(0.6, 0.95 * ax + (0, -0.22, 0), 0.95 * ax + (0, 0.22, 0), 0.015)),  # bar, grips, throttle, display
        (0.2, 0.06 * ax, box(0.2, (0.04, 0.08, 0.12))),  # fork legs
    ])
    out.append(fmt("fork", *fork))
    # wheels: tyre + rim as a thick ring of gyration radius k and width w, axle along y
    for name, m, k, w in (("front_wheel", 0.9, 0.080, 0.05), ("rear_wheel", 1.5, 0.075, 0.06)):
        iy = m * k * k
        ix = iy / 2 + m * w * w / 12
        out.append(fmt(name, m, np.zeros(3), np.diag([ix, iy, ix])))
    # --- rider (frame of body 'rider': on the deck top between the feet, 0.33 m ahead of the rear axle) --
    trunk_top, trunk_bot = np.array((0.08, 0, 1.42)), np.array((-0.01, 0, 0.90))
    trunk_com = trunk_top + 0.4486 * (trunk_bot - trunk_top)  # de Leva: trunk CoM 44.86% from the cervicale
    rider_parts = [
        (seg("head"), np.array((0.10, 0, 1.60)), sphere(seg("head"), 0.10)),
        (seg("trunk"), trunk_com, rod(seg("trunk"), trunk_top, trunk_bot, 0.15)[1]),
    ]
    for side in (1, -1):
        shoulder, elbow = np.array((0.08, 0.18 * side, 1.40)), np.array((0.19, 0.24 * side, 1.14))
        wrist, grip = np.array((0.335, 0.21 * side, 0.92)), np.array((0.355, 0.20 * side, 0.89))
        rider_parts += [
            (seg("upper_arm"), *rod(seg("upper_arm"), shoulder, elbow, 0.045)),
            (seg("forearm"), *rod(seg("forearm"), elbow, wrist, 0.035)),
            (seg("hand"), grip, sphere(seg("hand"), 0.04)),
        ]
    # both thighs belong to the rider body; each shank + foot is a support leg that slides down
    rider_parts += [
        (seg("thigh"), *rod(seg("thigh"), (0.02, 0.09, 0.88), (0.14, 0.05, 0.48), 0.07)),  # front (left)
        (seg("thigh"), *rod(seg("thigh"), (-0.03, -0.09, 0.88), (-0.07, -0.06, 0.48), 0.07)),  # rear (right)
    ]
    rider = composite(rider_parts)
    out.append(fmt("rider", *rider))
    legs = []
    # rear (right) and front (left) shank + foot, at zero extension (standing on the deck)
    for name, knee, ankle, foot in (("support_leg", (-0.07, -0.06, 0.48), (-0.11, -0.04, 0.09), (-0.09, -0.04, 0.035)),
                                    ("support_leg_left", (0.14, 0.05, 0.48), (0.11, 0.04, 0.09), (0.13, 0.04, 0.035))):
        leg = composite([
            (seg("shank"), *rod(seg("shank"), knee, ankle, 0.05)),
            (seg("foot"), np.array(foot), box(seg("foot"), (0.26, 0.09, 0.07))),
        ])
        legs.append(leg)
        out.append(fmt(name, *leg))
    print("\n".join(out))
    total = RIDER_MASS
    mass = rider[0] + sum(leg[0] for leg in legs)
    z_rider = (rider[0] * rider[1][2] + sum(leg[0] * leg[1][2] for leg in legs)) / mass
    print(f"rider mass {mass:.2f} kg (target {total}), CoM {z_rider:.3f} m above the deck top "
          f"({z_rider / 1.75:.3f} of stature 1.75 m)")


if __name__ == "__main__":
    main()
