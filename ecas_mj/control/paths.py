"""The built-in tracking test paths and the CSV path reader, both as constant-speed References.

Every built-in path starts at the origin, begins and ends with 5 m of straight and is sampled
every ``DS`` metres:

    straight     40 m along +x
    lane-change  a 1.5 m shift to the left over 10 m (half-cosine), straight before and after
    s-curve      two periods of y = 1.5 sin(2 pi x / 25) (peak curvature 0.095 1/m, R 10.5 m)
    circle       one counter-clockwise lap of a circle of radius 8 m
    figure8      two 270-degree lobes of radius 7 m (left, then right) entered and left through
                 3 m curvature ramps (raised cosine), crossing itself at 45 degrees
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from ecas_mj.types import SPEED_LIMIT, Reference

PATHS = ("straight", "lane-change", "s-curve", "circle", "figure8")
DS = 0.05  # m, sampling step of the built-in paths and of resampled CSV paths
LEAD = 5.0  # m, straight lead-in and lead-out of every built-in path


def reference_from_points(xy: np.ndarray, speed: float | np.ndarray, ds: float = DS) -> Reference:
    """A Reference through the polyline ``xy`` (K, 2) [m], resampled every ``ds`` m, at ``speed`` [m/s].

    ``speed`` is a number or (K,) per-point values (interpolated along the path). The time stamps
    integrate the speed profile (a point with zero speed ends the timing: later points get +inf).
    """
    xy = np.asarray(xy, dtype=float)
    if xy.ndim != 2 or xy.shape[1] != 2 or len(xy) < 2:
        raise ValueError(f"a path needs at least 2 points of shape (K, 2), got {xy.shape}")
    if not np.isfinite(xy).all():
        raise ValueError("a path point is not finite")
    seg = np.hypot(*np.diff(xy, axis=0).T)
    keep = np.r_[True, seg > 1e-9]  # repeated points carry no direction
    xy = xy[keep]
    if len(xy) < 2:
        raise ValueError("a path needs at least 2 distinct points")
    speed_pts = np.broadcast_to(np.asarray(speed, dtype=float), (len(keep),))[keep]
    if (speed_pts < 0).any() or not np.isfinite(speed_pts).all():
        raise ValueError("path speeds must be finite and >= 0 m/s")
    s_pts = np.r_[0.0, np.cumsum(np.hypot(*np.diff(xy, axis=0).T))]
    n = max(int(math.ceil(s_pts[-1] / ds)), 1)
    s = np.linspace(0.0, s_pts[-1], n + 1)
    pts = np.c_[np.interp(s, s_pts, xy[:, 0]), np.interp(s, s_pts, xy[:, 1])]
    v = np.interp(s, s_pts, speed_pts)
    d = np.gradient(pts, s, axis=0)
    yaw = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    curvature = np.gradient(yaw, s)
    v_mid = 0.5 * (v[1:] + v[:-1])
    with np.errstate(divide="ignore"):
        dt = np.where(v_mid > 1e-9, np.diff(s) / np.maximum(v_mid, 1e-9), np.inf)
    t = np.r_[0.0, np.cumsum(dt)]
    return Reference(xy=pts, yaw=yaw, speed=v, t=t, s=s, curvature=curvature)


def _with_leads(core: np.ndarray, d0: np.ndarray, d1: np.ndarray) -> np.ndarray:
    """Prepend and append LEAD m of straight along the unit start / end tangents d0, d1; start at the origin."""
    u = np.arange(DS, LEAD + DS / 2, DS)
    lead_in = core[0] - u[::-1, None] * d0
    lead_out = core[-1] + u[:, None] * d1
    pts = np.vstack([lead_in, core, lead_out])
    return pts - pts[0]


def integrate_curvature(kappa: np.ndarray, ds: float, yaw0: float) -> tuple[np.ndarray, np.ndarray]:
    """Points (K+1, 2) [m] from the origin and headings (K+1,) [rad] of a path with curvature kappa (K,) [1/m] per ds."""
    yaw = yaw0 + np.r_[0.0, np.cumsum(kappa) * ds]
    mid = 0.5 * (yaw[1:] + yaw[:-1])
    xy = np.vstack([[0.0, 0.0], np.cumsum(np.c_[np.cos(mid), np.sin(mid)] * ds, axis=0)])
    return xy, yaw


def _figure8_lobe(radius: float = 7.0, ramp: float = 3.0, ds: float = DS / 5) -> np.ndarray:
    """One lobe from the origin heading 45 deg, turning left 270 deg, back to the origin heading -45 deg.

    The curvature profile is symmetric, so the lobe is symmetric about the y axis and closes at the
    origin once its midpoint lies on the y axis; the straight at each end is sized for that.
    """
    k = 1.0 / radius
    nt = int(round(ramp / ds))
    rise = 0.5 * (1 - np.cos(np.pi * (np.arange(nt) + 0.5) / nt)) * k
    n_arc = int(round((1.5 * np.pi / k - ramp) / ds))  # turning of arc + two ramps = 270 deg
    turn = np.r_[rise, np.full(n_arc, k), rise[::-1]]
    xy, _ = integrate_curvature(turn, ds, np.pi / 4)
    x_mid = xy[len(turn) // 2, 0]
    straight = -x_mid * math.sqrt(2.0)  # a straight of length d at 45 deg moves the midpoint by d / sqrt(2) in x
    if straight <= 0:
        raise ValueError("figure8: the lobe is too wide for its crossing angle")
    n_str = int(round(straight / ds))
    kappa = np.r_[np.zeros(n_str), turn, np.zeros(n_str)]
    xy, _ = integrate_curvature(kappa, ds, np.pi / 4)
    return xy


def builtin_points(name: str) -> np.ndarray:
    """The dense (K, 2) [m] points of the built-in path ``name``."""
    if name == "straight":
        return np.c_[np.arange(0.0, 40.0 + DS / 2, DS), np.zeros(int(round(40.0 / DS)) + 1)]
    if name == "lane-change":
        x = np.arange(0.0, 10.0 + DS / 2, DS)
        core = np.c_[x, 0.75 * (1 - np.cos(np.pi * x / 10.0))]
        d0 = d1 = np.array([1.0, 0.0])
    elif name == "s-curve":
        x = np.arange(0.0, 50.0 + DS / 2, DS / 2)
        core = np.c_[x, 1.5 * np.sin(2 * np.pi * x / 25.0)]
        slope = 1.5 * 2 * np.pi / 25.0  # dy/dx at both ends
        d0 = d1 = np.array([1.0, slope]) / math.hypot(1.0, slope)
    elif name == "circle":
        th = np.linspace(0.0, 2 * np.pi, int(2 * np.pi * 8.0 / DS) + 1)
        core = np.c_[8.0 * np.sin(th), 8.0 * (1 - np.cos(th))]
        d0 = d1 = np.array([1.0, 0.0])
    elif name == "figure8":
        lobe = _figure8_lobe()
        core = np.vstack([lobe, lobe[-1] + lobe[1:] * np.array([1.0, -1.0])])
        d0 = d1 = np.array([1.0, 1.0]) / math.sqrt(2.0)
    else:
        raise ValueError(f"unknown path {name!r}; choose from {PATHS}")
    return _with_leads(core, d0, d1)


def builtin_path(name: str, speed: float) -> Reference:
    """The built-in path ``name`` (one of PATHS) as a Reference at constant ``speed`` [m/s]."""
    if not speed > 0:
        raise ValueError(f"path speed must be > 0 m/s, got {speed}")
    return reference_from_points(builtin_points(name), speed)


def read_path_csv(path: str | Path, default_speed: float) -> Reference:
    """A Reference from a CSV file of ``x,y`` rows in metres with an optional third column ``speed`` [m/s].

    A first row that is not numeric is taken as a header; blank lines and lines starting with '#'
    are skipped. Rows without a speed ride at ``default_speed``. Errors name the file and line.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such path file")
    points, speeds = [], []
    first_row = True
    with path.open(newline="") as f:
        for lineno, row in enumerate(csv.reader(f), start=1):
            if not "".join(row).strip() or row[0].lstrip().startswith("#"):
                continue
            cells = [c.strip() for c in row]
            is_first, first_row = first_row, False
            try:
                values = [float(c) for c in cells]
            except ValueError:
                if is_first:  # a header
                    names = [c.lower() for c in cells]
                    if names not in (["x", "y"], ["x", "y", "speed"]):
                        raise ValueError(f"{path}:{lineno}: header must be 'x,y' or 'x,y,speed', got {','.join(cells)!r}") from None
                    continue
                raise ValueError(f"{path}:{lineno}: expected numbers x,y[,speed] in m (m/s), got {','.join(cells)!r}") from None
            if len(values) not in (2, 3):
                raise ValueError(f"{path}:{lineno}: expected 2 or 3 comma-separated columns (x,y[,speed]), got {len(values)}")
            if not all(math.isfinite(v) for v in values):
                raise ValueError(f"{path}:{lineno}: non-finite value in {','.join(cells)!r}")
            if len(values) == 3 and not 0 <= values[2] <= SPEED_LIMIT + 1e-9:
                raise ValueError(f"{path}:{lineno}: speed {values[2]} m/s outside [0, {SPEED_LIMIT:.2f}] (20 km/h)")
            points.append(values[:2])
            speeds.append(values[2] if len(values) == 3 else default_speed)
    if len(points) < 2:
        raise ValueError(f"{path}: needs at least 2 rows of x,y, found {len(points)}")
    try:
        return reference_from_points(np.array(points), np.array(speeds))
    except ValueError as err:
        raise ValueError(f"{path}: {err}") from None

