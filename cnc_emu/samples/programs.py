"""Generators of sample programs (gcode_samples/, benchmarks, tests); the star is in `star`.

``fan_program``: the §5.2 fan, one cubic G6.2 NURBS with 45 control points that zig-zag between
an inner and an outer arc of a 120° fan about 100 mm wide (uniform clamped knots, unit weights).
"""

from __future__ import annotations

import math

FAN_OUTER = 58.0  # [mm] 120° at this radius is 100 mm wide
FAN_INNER = 36.0  # [mm]
FAN_POINTS = 45


def num(v: float) -> str:
    """A coordinate as G-code writes it (6 decimals, no trailing zeros)."""
    s = f"{v:.6f}".rstrip("0").rstrip(".")
    return "0" if s in ("-0", "") else s


def uniform_clamped_knots(n_points: int, order: int) -> list[float]:
    """Clamped uniform knots 0, 1, 2, ... (LinuxCNC's G5.2 vector; normalized when parsed)."""
    inner = n_points - order
    return [0.0] * order + [float(i + 1) for i in range(inner)] + [float(inner + 1)] * order


def g62_block(
    points: list[tuple[float, float, float]],
    weights: list[float],
    knots: list[float],
    order: int,
    feed: float,
) -> list[str]:
    """The lines of one G6.2 NURBS definition (first point = the current position)."""
    if len(knots) != len(points) + order:
        raise ValueError("knot count must equal control points + order")
    x, y, z = points[0]
    lines = [
        f"G6.2 P{order} K{num(knots[0])} X{num(x)} Y{num(y)} Z{num(z)} "
        f"R{num(weights[0])} F{num(feed)}"
    ]
    for k, (px, py, pz), w in zip(knots[1:], points[1:], weights[1:]):
        lines.append(f"K{num(k)} X{num(px)} Y{num(py)} Z{num(pz)} R{num(w)}")
    lines.extend(f"K{num(k)}" for k in knots[len(points) :])
    return lines


def fan_geometry() -> tuple[list[tuple[float, float, float]], list[float], list[float]]:
    """Control points, weights and knots of the fan NURBS (cubic, 45 points)."""
    n_ribs = (FAN_POINTS - 1) // 2  # 22 ribs of two points each, plus the closing point
    angles = [math.radians(150.0 - 120.0 * i / (n_ribs - 1)) for i in range(n_ribs)]
    points: list[tuple[float, float, float]] = []
    for i, a in enumerate(angles):
        radii = (FAN_INNER, FAN_OUTER) if i % 2 == 0 else (FAN_OUTER, FAN_INNER)
        for r in radii:
            points.append((r * math.cos(a), r * math.sin(a) - 20.0, 0.0))
    last = angles[-1]
    r_end = FAN_INNER if n_ribs % 2 == 0 else FAN_OUTER
    points.append(((r_end - 6.0) * math.cos(last), (r_end - 6.0) * math.sin(last) - 20.0, 0.0))
    weights = [1.0] * len(points)
    return points, weights, uniform_clamped_knots(len(points), 4)


def nurbs_program(
    comments: list[str],
    geometry: tuple[list[tuple[float, float, float]], list[float], list[float]],
    feed_mm_min: float,
) -> str:
    """A program of one cubic G6.2 NURBS: the comment lines, a rapid to its first control
    point, the NURBS at `feed_mm_min`, M2."""
    points, weights, knots = geometry
    x0, y0, _ = points[0]
    out = ["%", *comments, "G21 G90 G17 G94 G40 G49 G80 G54 G64", f"G0 X{num(x0)} Y{num(y0)} Z0"]
    out += [*g62_block(points, weights, knots, 4, feed_mm_min), "M2", "%"]
    return "\n".join(out) + "\n"


def fan_program(feed_mm_min: float = 4800.0) -> str:
    """The fan-shaped sample (paper §5.2: F4800 or F6000, 45 control points)."""
    geometry = fan_geometry()
    comments = [
        f"(fan: one cubic G6.2 NURBS with {len(geometry[0])} control points; paper 5.2)",
        f"(run with --machine paper-fan; F{num(feed_mm_min)})",
    ]
    return nurbs_program(comments, geometry, feed_mm_min)


def pocket_program(
    radius: float = 20.0,
    step: float = 2.0,
    chord_tolerance: float = 0.002,
    depth: float = -2.0,
    feed_mm_min: float = 6000.0,
    blend: float = 0.01,
) -> str:
    """A circular pocket as CAM output writes it: concentric rings of short G1 chords.

    Each ring's chords have the sagitta ``chord_tolerance``; a radial step-over joins the rings.
    """
    lines = ["%", "(circular pocket: rings of G1 chords, CAM style)"]
    lines.append(f"G21 G90 G17 G94 G40 G49 G80 G54 G64 P{num(blend)}")
    lines.append(f"G0 X0 Y0 Z5\nG1 Z{num(depth)} F{num(feed_mm_min / 4)}")
    lines.append(f"F{num(feed_mm_min)}")
    r = step
    while r <= radius + 1e-9:
        lines.append(f"G1 X{num(r)} Y0")
        dth = 2.0 * math.acos(1.0 - chord_tolerance / r)
        n = max(8, int(math.ceil(2 * math.pi / dth)))
        for k in range(1, n + 1):
            th = 2 * math.pi * k / n
            lines.append(f"X{num(r * math.cos(th))} Y{num(r * math.sin(th))}")
        r += step
    lines += ["G0 Z5", "M2", "%"]
    return "\n".join(lines) + "\n"


def raster_program(
    size: float = 40.0,
    stepover: float = 1.0,
    chord_tolerance: float = 0.001,
    feed_mm_min: float = 6000.0,
    blend: float = 0.02,
) -> str:
    """A 3-D finish pass as CAM output writes it: zig-zag G1 passes over a smooth surface.

    The surface z = f(x, y) has two bumps and a ridge; along each pass the points are placed so
    that the chords keep within ``chord_tolerance`` of the surface section.
    """

    def z_of(x: float, y: float) -> float:
        return (
            4.0 * math.exp(-((x - 8) ** 2 + (y - 5) ** 2) / 60.0)
            + 2.5 * math.exp(-((x + 10) ** 2 + (y + 8) ** 2) / 30.0)
            + 0.8 * math.sin(0.25 * x + 0.1 * y)
            - 3.0
        )

    lines = ["%", "(3-D raster finish: zig-zag G1 passes over a surface, CAM style)"]
    lines.append(f"G21 G90 G17 G94 G40 G49 G80 G54 G64 P{num(blend)}")
    h = size / 2
    lines.append(f"G0 X{num(-h)} Y{num(-h)} Z5")
    lines.append(f"G1 Z{num(z_of(-h, -h))} F{num(feed_mm_min)}")
    y = -h
    forward = True
    while y <= h + 1e-9:
        xs = [-h]
        x = -h
        while x < h:
            # chord step from the local second derivative: sagitta ≈ h² |z''| / 8
            d2 = abs(z_of(x + 0.01, y) - 2 * z_of(x, y) + z_of(x - 0.01, y)) / 1e-4
            dx = min(2.0, math.sqrt(8 * chord_tolerance / max(d2, 1e-9)))
            x = min(h, x + dx)
            xs.append(x)
        if not forward:
            xs = [-v for v in xs]
        for xv in xs:
            lines.append(f"X{num(xv)} Y{num(y)} Z{num(z_of(xv, y))}")
        y += stepover
        if y <= h + 1e-9:
            xe = xs[-1]
            lines.append(f"X{num(xe)} Y{num(y)} Z{num(z_of(xe, y))}")
        forward = not forward
    lines += ["G0 Z5", "M2", "%"]
    return "\n".join(lines) + "\n"


def carving_program(
    seed: int = 1,
    shapes: int = 30,
    feed_mm_min: float = 6000.0,
    blend: float = 0.02,
) -> str:
    """A V-carving-like program as CAM output writes it: ``shapes`` contours of G1 chords at a
    depth that follows the arc length, with rapids and plunges between them (seeded).

    Three kinds of contour: smooth lobed curves of chords 0.1–0.7 mm turning up to ~10° each,
    polygons with sharp corners whose edges are cut in chords, and open zig-zag strokes (sharp
    and obtuse turns every 0.3–3 mm) — corner-dense work, where the jerk limit costs most.
    """
    import numpy as np

    rng = np.random.default_rng(seed)
    lines = ["%", f"(V-carving-like contours, seed {seed})"]
    lines.append(f"G21 G90 G17 G94 G40 G49 G80 G54 G64 P{num(blend)}")
    lines.append("G0 X0 Y0 Z5")
    for _ in range(shapes):
        cx, cy = rng.uniform(-40.0, 40.0, 2)
        r0 = rng.uniform(3.0, 12.0)
        kind = int(rng.integers(3))
        if kind == 0:  # a smooth lobed curve
            th = np.cumsum(rng.uniform(0.01, 0.06, 400))
            th = th[th < 2 * np.pi]
            a, ph = rng.uniform(0.0, 0.3, 4), rng.uniform(0.0, 6.3, 4)
            r = r0 * (1 + sum(a[i] * np.sin((i + 2) * th + ph[i]) for i in range(4)))
            pts = np.column_stack([cx + r * np.cos(th), cy + r * np.sin(th)])
        elif kind == 1:  # a polygon, its edges in chords
            m = int(rng.integers(3, 9))
            ang = np.sort(rng.uniform(0.0, 2 * np.pi, m))
            rad = r0 * rng.uniform(0.5, 1.0, m)
            corners = np.column_stack([cx + rad * np.cos(ang), cy + rad * np.sin(ang)])
            chunks = []
            for i in range(m):
                p, q = corners[i], corners[(i + 1) % m]
                n = max(1, int(np.linalg.norm(q - p) / rng.uniform(0.2, 1.5)))
                chunks.append(p + np.linspace(0.0, 1.0, n, endpoint=False)[:, None] * (q - p))
            pts = np.vstack(chunks)
        else:  # an open zig-zag stroke
            m = int(rng.integers(6, 20))
            steps, turn = rng.uniform(0.3, 3.0, m), np.cumsum(rng.uniform(-2.5, 2.5, m))
            pts = np.column_stack(
                [cx + np.cumsum(steps * np.cos(turn)), cy + np.cumsum(steps * np.sin(turn))]
            )
        sl = np.concatenate(([0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))))
        phase = rng.uniform(2.0, 12.0) * sl / max(sl[-1], 1e-9) + rng.uniform(0.0, 6.0)
        z = -0.2 - 0.8 * (0.5 + 0.5 * np.sin(phase))
        if kind != 2:  # closed contours end where they began
            pts, z = np.vstack([pts, pts[:1]]), np.concatenate([z, z[:1]])
        lines.append(f"G0 X{num(pts[0, 0])} Y{num(pts[0, 1])}")
        lines.append(f"G1 Z{num(z[0])} F{num(feed_mm_min / 5)}")
        lines.append(f"F{num(feed_mm_min)}")
        lines += [f"X{num(x)} Y{num(y)} Z{num(zz)}" for (x, y), zz in zip(pts[1:], z[1:])]
        lines.append("G0 Z5")
    lines += ["G0 X0 Y0", "M2", "%"]
    return "\n".join(lines) + "\n"
