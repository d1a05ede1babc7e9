"""Shared inputs for the planner tests (not a test module)."""

from __future__ import annotations

import math

import numpy as np

from cnc_emu.geometry import Arc, Line, Nurbs, Path, PathSegment, SegmentKind


def random_nurbs(seed: int, degree: int, n_points: int, planar: bool) -> Nurbs:
    """A clamped NURBS with random control points (±60 mm), weights and knots."""
    rng = np.random.default_rng(seed)
    pts = np.column_stack(
        [
            rng.uniform(-60, 60, n_points),
            rng.uniform(-60, 60, n_points),
            np.zeros(n_points) if planar else rng.uniform(-10, 10, n_points),
        ]
    )
    w = rng.uniform(0.5, 4.0, n_points)
    inner = np.sort(rng.uniform(0.05, 0.95, n_points - degree - 1))
    knots = np.concatenate([np.zeros(degree + 1), inner, np.ones(degree + 1)])
    return Nurbs(degree, knots, pts, w)


def mixed_program(feed: float = 120.0, dwell: float = 0.25) -> Path:
    """Lines, a tangent arc, a corner, a dwell, a rapid retract and a NURBS."""
    segs = [
        PathSegment(Line([0, 0, 0], [40, 0, 0]), SegmentKind.FEED, feed, 1),
        PathSegment(
            Arc([40, 0, 0], [50, 10, 0], [40, 10, 0], [0, 0, 1], 1), SegmentKind.FEED, feed, 2
        ),
        PathSegment(Line([50, 10, 0], [50, 40, 0]), SegmentKind.FEED, feed, 3),
        PathSegment(Line([50, 40, 0], [10, 40, 0]), SegmentKind.FEED, feed * 0.6, 4),
        PathSegment(Line([10, 40, 0], [10, 40, 8]), SegmentKind.RAPID, 150.0, 5),
        PathSegment(Line([10, 40, 8], [0, 0, 8]), SegmentKind.RAPID, 150.0, 6),
        PathSegment(Line([0, 0, 8], [0, 0, 0]), SegmentKind.FEED, feed, 7),
        PathSegment(random_nurbs(7, 3, 8, True), SegmentKind.FEED, feed, 8),
    ]
    # the NURBS starts elsewhere: join it with a line so the path is connected
    start = segs[-1].curve.start
    segs.insert(7, PathSegment(Line([0, 0, 0], start), SegmentKind.FEED, feed, 8))
    return Path.from_segments(segs, dwell_after={2: dwell})


def zigzag(n_segments: int, feed: float = 150.0) -> Path:
    """A long chain of lines with small corners (3°) and tangent arcs, never stopping."""
    segs = []
    p = np.zeros(3)
    heading = 0.0
    for i in range(n_segments):
        if i % 5 == 4:
            # tangent arc of 20°
            r = 5.0
            turn = math.radians(20.0) * (1 if (i // 5) % 2 else -1)
            nrm = np.array([0.0, 0.0, 1.0 if turn > 0 else -1.0])
            left = np.array([-math.sin(heading), math.cos(heading), 0.0])
            center = p + r * left * np.sign(turn)
            heading += turn
            rel = p - center
            c, s = math.cos(turn), math.sin(turn)
            end = center + np.array([c * rel[0] - s * rel[1], s * rel[0] + c * rel[1], 0.0])
            segs.append(PathSegment(Arc(p, end, center, nrm, 1), SegmentKind.FEED, feed, i + 1))
            p = end
            continue
        heading += math.radians(3.0) * (1 if i % 2 else -1)
        end = p + 4.0 * np.array([math.cos(heading), math.sin(heading), 0.0])
        segs.append(PathSegment(Line(p, end), SegmentKind.FEED, feed, i + 1))
        p = end
    return Path.from_segments(segs)
