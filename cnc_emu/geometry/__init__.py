"""Curves (Line, Arc, Nurbs) sharing one protocol, and the Path of a program."""

from cnc_emu.geometry.curves import Arc, Curve, Line, Nurbs
from cnc_emu.geometry.path import Junction, Path, PathEvent, PathSegment, SegmentKind

__all__ = [
    "Arc",
    "Curve",
    "Junction",
    "Line",
    "Nurbs",
    "Path",
    "PathEvent",
    "PathSegment",
    "SegmentKind",
]
