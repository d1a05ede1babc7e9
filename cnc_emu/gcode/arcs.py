"""Arc geometry for G2/G3 the way LinuxCNC computes it (``arc_data_r``, ``arc_data_ijk``).

Coordinates here are 2-D in the selected plane: ``(first, second)`` axis of the plane; XY uses
(x, y), G18 (XZ) uses (z, x), G19 (YZ) uses (y, z), each a right-handed pair about the normal.
"""

from __future__ import annotations

import math

TWO_PI = 2.0 * math.pi
SWEEP_EPS = 1e-9  # [rad] a sweep this small or smaller is a full circle (end == start)


class ArcSpecError(Exception):
    """An arc cannot be built; the message is LinuxCNC's wording."""


def center_from_radius(
    s1: float, s2: float, e1: float, e2: float, radius: float, ccw: bool, tol: float
) -> tuple[float, float]:
    """Center of the R-form arc; negative R selects the arc of more than 180 degrees."""
    if s1 == e1 and s2 == e2:
        raise ArcSpecError("Current point same as end point of arc")
    abs_r = abs(radius)
    m1, m2 = (s1 + e1) / 2.0, (s2 + e2) / 2.0
    half = math.hypot(m1 - e1, m2 - e2)
    if half - abs_r > tol or abs_r == 0.0:
        raise ArcSpecError("Arc radius too small to reach end point")
    if half / abs_r > 1.0 - 1e-12:
        half = abs_r
    if (not ccw and radius > 0) or (ccw and radius < 0):
        theta = math.atan2(e2 - s2, e1 - s1) - math.pi / 2.0
    else:
        theta = math.atan2(e2 - s2, e1 - s1) + math.pi / 2.0
    turn2 = math.asin(half / abs_r)
    offset = abs_r * math.cos(turn2)
    return m1 + offset * math.cos(theta), m2 + offset * math.sin(theta)


def check_center(
    s1: float,
    s2: float,
    e1: float,
    e2: float,
    c1: float,
    c2: float,
    abs_tol: float,
    rel_tol: float = 0.001,
    zero_tol: float = 0.00005 * 25.4,
) -> tuple[str, str] | None:
    """LinuxCNC's radius consistency check for the IJK form.

    A radius below ``zero_tol`` (LinuxCNC: 0.00005 inch) is a zero-radius arc.
    Returns None when the arc is acceptable, else (message head, radius details) so that the
    caller can put the start/center/end coordinates between them as LinuxCNC does.
    """
    r1 = math.hypot(s1 - c1, s2 - c2)
    r2 = math.hypot(e1 - c1, e2 - c2)
    if r1 < zero_tol or r2 < zero_tol:
        return "Zero-radius arc:", f" r1={r1:.4f} r2={r2:.4f}"
    abs_err = abs(r1 - r2)
    rel_err = abs_err / max(r1, r2)
    if abs_err > 100.0 * abs_tol or (rel_err > rel_tol and abs_err > abs_tol):
        return (
            "Radius to end of arc differs from radius to start:",
            f" r1={r1:.4f} r2={r2:.4f} abs_err={abs_err:.4g} rel_err={100.0 * rel_err:.4f}%",
        )
    return None


def sweep(s1: float, s2: float, e1: float, e2: float, c1: float, c2: float, turns: int) -> float:
    """Signed total rotation angle [rad] of an arc with LinuxCNC's rotation count ``turns``."""
    a0 = math.atan2(s2 - c2, s1 - c1)
    a1 = math.atan2(e2 - c2, e1 - c1)
    if turns > 0:
        d = a1 - a0
        while d <= SWEEP_EPS:
            d += TWO_PI
        while d > TWO_PI + SWEEP_EPS:
            d -= TWO_PI
        return d + (turns - 1) * TWO_PI
    d = a0 - a1
    while d <= SWEEP_EPS:
        d += TWO_PI
    while d > TWO_PI + SWEEP_EPS:
        d -= TWO_PI
    return -(d + (-turns - 1) * TWO_PI)


def arc_bounds(
    s1: float, s2: float, c1: float, c2: float, r: float, total: float
) -> tuple[tuple[float, float], tuple[float, float]]:
    """In-plane bounding box ((min1, max1), (min2, max2)) of an arc sweeping ``total`` rad."""
    a0 = math.atan2(s2 - c2, s1 - c1)
    a_end = a0 + total
    xs = [c1 + r * math.cos(a0), c1 + r * math.cos(a_end)]
    ys = [c2 + r * math.sin(a0), c2 + r * math.sin(a_end)]
    lo, hi = min(a0, a_end), max(a0, a_end)
    if hi - lo >= TWO_PI:
        return (c1 - r, c1 + r), (c2 - r, c2 + r)
    k = math.ceil(lo / (math.pi / 2.0))
    while k * math.pi / 2.0 <= hi:
        ang = k * math.pi / 2.0
        xs.append(c1 + r * math.cos(ang))
        ys.append(c2 + r * math.sin(ang))
        k += 1
    return (min(xs), max(xs)), (min(ys), max(ys))
