"""Test and benchmark curves for the planners: the star NURBS of the paper's §5.1 (our version).

The paper gives no control points for its star; this one is a cubic NURBS through a pentagram's
ten vertices as control points (tips r = 50 mm with weight 4, inner vertices r = 20 mm with weight
1), clamped at the top tip, closed: five sharp curvature peaks (κ ≈ 2 /mm) and five milder ones.
"""

from __future__ import annotations

import numpy as np

from cnc_emu.geometry import Nurbs, Path, PathSegment, SegmentKind


def star_control_points() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(points (11, 3), weights (11,), knots (15,)) of the star."""
    k = np.arange(11)
    th = np.pi / 2 + k * np.pi / 5
    r = np.where(k % 2 == 0, 50.0, 20.0)
    pts = np.column_stack([r * np.cos(th), r * np.sin(th), np.zeros(11)])
    pts[-1] = pts[0]
    w = np.where(k % 2 == 0, 4.0, 1.0)
    p = 3
    knots = np.concatenate([np.zeros(p + 1), np.linspace(0, 1, 11 - p + 1)[1:-1], np.ones(p + 1)])
    return pts, w, knots


def star_nurbs() -> Nurbs:
    """The star as a Nurbs curve."""
    pts, w, knots = star_control_points()
    return Nurbs(3, knots, pts, w)


def star_path(feed: float = 500.0) -> Path:
    """The star as a one-segment Path at ``feed`` mm/s."""
    return Path.from_segments([PathSegment(star_nurbs(), SegmentKind.FEED, feed, 1)])


def star_gcode(feed_mm_min: float = 30000.0) -> str:
    """The star as a G6.2 program (Fanuc NURBS syntax)."""
    pts, w, knots = star_control_points()
    scale = 10.0  # integer knots
    lines = ["G21 G90 G94 G17", f"G0 X{pts[0, 0]:.6f} Y{pts[0, 1]:.6f} Z0"]
    lines.append(
        f"G6.2 P4 K{knots[0] * scale:.6f} X{pts[0, 0]:.6f} Y{pts[0, 1]:.6f} Z0 "
        f"R{w[0]:.6f} F{feed_mm_min:.1f}"
    )
    for i in range(1, len(pts)):
        lines.append(f"K{knots[i] * scale:.6f} X{pts[i, 0]:.6f} Y{pts[i, 1]:.6f} Z0 R{w[i]:.6f}")
    for kn in knots[len(pts) :]:
        lines.append(f"K{kn * scale:.6f}")
    lines.append("M2")
    return "\n".join(lines) + "\n"
