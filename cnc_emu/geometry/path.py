"""Path: the ordered feed and rapid segments of a program, with the junction between each pair.

A junction records the tangent turn angle, whether the join is tangent (G1-continuous) or a corner,
and whether motion must stop there (exact stop, dwell, pause, tool change, rapid/feed change).
Arc length ``s`` is global: ``s_start[i]`` is where segment i begins.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from cnc_emu.config import AXIS_NAMES, MachineConfig
from cnc_emu.errors import GcodeError, GeometryError
from cnc_emu.gcode.program import (
    ArcMove,
    Dwell,
    Event,
    EventKind,
    LineMove,
    NurbsMove,
    PathMode,
    Program,
    RapidMove,
)
from cnc_emu.geometry.curves import Arc, Curve, Line, Nurbs
from cnc_emu.geometry.smoothing import smooth_segments

TANGENT_ANGLE = 1e-4  # [rad] turns below this are tangent joins (keep speed)
MIN_LENGTH = 1e-9  # [mm] shorter moves are dropped


class SegmentKind(enum.Enum):
    FEED = "feed"
    RAPID = "rapid"


@dataclass(frozen=True, slots=True)
class PathSegment:
    curve: Curve
    kind: SegmentKind
    feed: float  # [mm/s] programmed (capped at max_feed); rapid: the axis-limited speed
    line: int
    path_mode: PathMode = PathMode.BLEND
    blend_tolerance: float | None = None  # [mm] G64 P, None = machine corner_tolerance
    naive_tolerance: float | None = None  # [mm] G64 Q, None = as P (0: no merge, no fit)


@dataclass(frozen=True, slots=True)
class Junction:
    turn_angle: float  # [rad] angle between the end tangent of one and start tangent of the next
    tangent: bool  # G1-continuous join
    stop: bool  # motion must come to rest here
    dwell_s: float = 0.0  # [s] wait at rest
    line: int = 0  # source line of the next segment


@dataclass(frozen=True, slots=True)
class PathEvent:
    s: float  # [mm] where on the path the event happens
    event: Event


@dataclass(frozen=True, slots=True)
class Path:
    segments: tuple[PathSegment, ...]
    junctions: tuple[Junction, ...]  # len(segments) - 1
    s_start: np.ndarray  # [mm] (len(segments) + 1,), last = total length
    events: tuple[PathEvent, ...] = ()
    start_dwell_s: float = 0.0
    end_dwell_s: float = 0.0
    file: str = "<string>"
    extras: dict = field(default_factory=dict)

    is_lazy: ClassVar[bool] = False  # True: built on demand (cnc_emu.geometry.lazy_path)

    @property
    def length(self) -> float:
        return float(self.s_start[-1])

    def has_segment(self, i: int) -> bool:
        """True when segment ``i`` exists (a lazy path builds up to it to know)."""
        return 0 <= i < len(self.segments)

    def built_starts(self) -> np.ndarray:
        """``s_start`` of the segments built so far (all of them here; see LazyPath)."""
        return self.s_start

    def built_feeds(self) -> np.ndarray:
        """[mm/s] the feed of each segment built so far (all of them here; see LazyPath)."""
        return np.fromiter((seg.feed for seg in self.segments), float, len(self.segments))

    def __len__(self) -> int:
        return len(self.segments)

    def locate(self, s: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """(segment index, arc length inside that segment) for global arc lengths ``s``."""
        ss = np.clip(np.atleast_1d(np.asarray(s, dtype=float)), 0.0, self.length)
        idx = np.clip(np.searchsorted(self.s_start, ss, side="right") - 1, 0, len(self) - 1)
        return idx, ss - self.s_start[idx]

    def position(self, s: np.ndarray | float) -> np.ndarray:
        """Exact position on the path at global arc lengths ``s`` ((n, 3))."""
        idx, local = self.locate(s)
        out = np.empty((len(idx), 3))
        for i in np.unique(idx):
            m = idx == i
            c = self.segments[i].curve
            out[m] = c(c.u_at_length(local[m]))
        return out

    @classmethod
    def from_segments(
        cls,
        segments: Iterable[PathSegment],
        *,
        stops_after: Iterable[int] = (),
        dwell_after: dict[int, float] | None = None,
        file: str = "<string>",
    ) -> Path:
        """Build a Path from segments; junction kinds follow from the tangents and modes."""
        segs = tuple(segments)
        if not segs:
            raise GeometryError("a path needs at least one segment")
        stops = set(stops_after)
        dwell_after = dwell_after or {}
        junctions = [
            _junction(segs[i], segs[i + 1], i in stops, dwell_after.get(i, 0.0))
            for i in range(len(segs) - 1)
        ]
        lengths = np.array([s.curve.length for s in segs])
        s_start = np.concatenate(([0.0], np.cumsum(lengths)))
        return cls(
            segs,
            tuple(junctions),
            s_start,
            file=file,
            end_dwell_s=dwell_after.get(len(segs) - 1, 0.0),
            start_dwell_s=dwell_after.get(-1, 0.0),
        )

    @classmethod
    def from_program(
        cls, program: Program, machine: MachineConfig, smoothing: str | None = None
    ) -> Path:
        """Turn a validated Program into a Path (rapids at the axis limits, feeds capped).

        G64 corners are smoothed as ``smoothing`` (default: the machine's ``[planning]
        smoothing``) says: see ``cnc_emu.geometry.smoothing``.
        """
        segs, stops, dwell, events = _program_segments(program, machine)
        sm = smooth_segments(
            segs,
            stops,
            {n - 1 for n, _ in events},
            machine.planning.smoothing if smoothing is None else smoothing,
            machine.corner_tolerance,
        )
        new_stops = {sm.end_of[i] for i in stops if i >= 0}
        new_dwell = {(sm.end_of[i] if i >= 0 else -1): t for i, t in dwell.items()}
        path = cls.from_segments(
            sm.segments, stops_after=new_stops, dwell_after=new_dwell, file=program.file
        )
        n_new = len(sm.segments)
        pev = tuple(
            PathEvent(float(path.s_start[min(sm.start_of[min(n, len(segs))], n_new)]), ev)
            for n, ev in events
        )
        extras = {
            "smoothing": {
                "mode": machine.planning.smoothing if smoothing is None else smoothing,
                "blends": sm.blends,
                "fitted_runs": sm.fitted_runs,
                "fitted_moves": sm.fitted_moves,
                "merged_moves": sm.merged_moves,
                "programmed_segments": len(segs),
            }
        }
        return cls(
            path.segments,
            path.junctions,
            path.s_start,
            pev,
            path.start_dwell_s,
            path.end_dwell_s,
            program.file,
            extras,
        )


def _program_segments(
    program: Program, machine: MachineConfig
) -> tuple[list[PathSegment], set[int], dict[int, float], list[tuple[int, Event]]]:
    """(programmed segments, stops after, dwells after, (segments before it, event)) of a
    validated Program; a bad move raises GcodeError at its line."""
    segs: list[PathSegment] = []
    stops: set[int] = set()
    dwell: dict[int, float] = {}
    events: list[tuple[int, Event]] = []
    vmax = np.array(machine.axis_array("max_velocity"))
    for it in program.items:
        last = len(segs) - 1
        if isinstance(it, Dwell):
            dwell[last] = dwell.get(last, 0.0) + it.seconds
            stops.add(last)
            continue
        if isinstance(it, Event):
            events.append((len(segs), it))
            if stops_motion(it):
                stops.add(last)
            continue
        seg = program_segment(it, machine, vmax, program.file)
        if seg is not None:
            segs.append(seg)
    if not segs:
        raise GeometryError("the program has no motion")
    return segs, stops, dwell, events


def stops_motion(ev: Event) -> bool:
    """Whether motion comes to rest before the event (pause, tool change, program end)."""
    if ev.event in (EventKind.PAUSE, EventKind.TOOL, EventKind.PROGRAM_END):
        return ev.event is not EventKind.TOOL or "change" in ev.data
    return False


def program_segment(
    it: Any, machine: MachineConfig, vmax: np.ndarray, file: str = "<string>"
) -> PathSegment | None:
    """The segment of one programmed move (None: too short, dropped); a bad move raises
    GcodeError at its line."""
    try:
        return _segment(it, machine, vmax)
    except GeometryError as exc:
        raise GcodeError(str(exc), file=file, line=it.line, col=1) from exc


def _junction(a: PathSegment, b: PathSegment, stop_after: bool, dwell_s: float) -> Junction:
    """The junction a → b (``stop_after``: motion stops there, ``dwell_s``: waits there)."""
    ta, tb = a.curve.end_tangent(), b.curve.start_tangent()
    ang = math.acos(float(np.clip(np.dot(ta, tb), -1.0, 1.0)))
    stop = (
        stop_after
        or a.kind != b.kind
        or a.kind is SegmentKind.RAPID
        or a.path_mode is not PathMode.BLEND
        or ang > math.pi * 0.999
    )
    return Junction(
        turn_angle=ang,
        tangent=ang < TANGENT_ANGLE,
        stop=stop or dwell_s > 0,
        dwell_s=dwell_s,
        line=b.line,
    )


NURBS_CORNER = 1e-3  # [rad] a user NURBS whose tangent turns more at a knot is rejected


def _tangent_continuous(curve: Nurbs) -> None:
    """Raise GeometryError where a user NURBS has no tangent (zero parametric speed at an end or
    either side of a knot) or turns its tangent at a knot of multiplicity = degree: the curve is
    only C0 there, a corner inside one curve that no planner sees as a junction, so the
    setpoints would step there. The curve passes through a control point at such a knot and its
    one-sided tangents lie along the control polygon's legs either side (weights are positive),
    which is exact where a tiny knot span makes derivatives unreliable.
    """
    p, kv, pts = curve.degree, curve.knots, curve.points
    inner = kv[p + 1 : len(kv) - p - 1]
    # the parametric speed at both ends and either side of every knot: zero where control points
    # meet there (a G5.2 point repeated, a G5 whose I J or P Q are 0), and the setpoints near such
    # a point cannot follow the curve (the arc-length inverse loses its slope: jerk of 16-460x
    # the limit by third differences at such junctions)
    ends = np.concatenate(([0.0], np.unique(inner), [1.0]))
    at = np.concatenate((np.nextafter(ends[1:], -np.inf), np.nextafter(ends[:-1], np.inf)))
    speed = np.linalg.norm(curve.derivatives(np.clip(at, 0.0, 1.0), 1)[1], axis=1)
    scale = max(float(np.max(np.linalg.norm(pts - pts[0], axis=1))), 1e-9)
    slow = np.flatnonzero(~(speed > 1e-6 * scale))
    if len(slow):
        u = float(np.round(np.clip(at[slow[0]], 0.0, 1.0), 12))  # the knot (one ulp off it)
        raise GeometryError(
            f"the NURBS has no tangent at u={u:.6g} of [0, 1] (its parametric speed is zero "
            "there: control points that meet, e.g. a repeated point or a G5 whose I J or P Q "
            "are 0); move them apart"
        )
    if len(inner) == 0:
        return
    values, first, counts = np.unique(inner, return_index=True, return_counts=True)
    for u, j, c in zip(values.tolist(), (first + p + 1).tolist(), counts.tolist()):
        if c < p:
            continue
        i = j - 1  # the control point the curve passes through at u
        legs = []
        for step in (-1, 1):
            k = i + step
            while 0 <= k < len(pts) and np.linalg.norm(pts[k] - pts[i]) <= 1e-12:
                k += step
            if not 0 <= k < len(pts):
                break
            legs.append((pts[i] - pts[k]) if step < 0 else (pts[k] - pts[i]))
        if len(legs) < 2:
            continue
        a, b = legs
        cos_t = float(np.dot(a, b) / (np.linalg.norm(a) * np.linalg.norm(b)))
        if cos_t < math.cos(NURBS_CORNER):
            ang = math.degrees(math.acos(max(-1.0, min(1.0, cos_t))))
            how = (
                "a degree-1 NURBS is a polyline: write it as G1 moves"
                if p == 1
                else "split it into two NURBS there, or round the corner"
            )
            raise GeometryError(
                f"the NURBS has a corner at knot u={u:.6g} of [0, 1]: its tangent turns "
                f"{ang:.3g}° there (an inner knot of multiplicity {c} = its degree); {how}"
            )


def _segment(it, machine: MachineConfig, vmax: np.ndarray) -> PathSegment | None:
    start = np.asarray(it.start, dtype=float)
    end = np.asarray(it.end, dtype=float)
    if isinstance(it, RapidMove | LineMove):
        if np.linalg.norm(end - start) < MIN_LENGTH:
            return None
        curve: Curve = Line(start, end)
    elif isinstance(it, ArcMove):
        curve = Arc(start, end, it.center, it.normal, it.turns)
        if curve.length < MIN_LENGTH:
            return None
    elif isinstance(it, NurbsMove):
        curve = Nurbs(it.degree, it.knots, it.points, it.weights)
        _tangent_continuous(curve)
        # the length is at least the chord: only a (nearly) closed curve needs it here
        if np.linalg.norm(curve.points[-1] - curve.points[0]) < MIN_LENGTH:
            if curve.length < MIN_LENGTH:
                return None
    else:  # pragma: no cover - every motion kind is handled above
        raise GeometryError(f"unknown motion {type(it).__name__}")
    if isinstance(it, RapidMove):
        d = np.abs(curve.start_tangent())
        with np.errstate(divide="ignore"):
            feed = float(np.min(np.where(d > 1e-12, vmax / d, np.inf)))
        for ax, comp in zip(AXIS_NAMES, d, strict=True):
            if comp > 1e-12 and ax not in machine.axes:
                raise GeometryError(f"axis {ax.upper()} is not configured on this machine")
        return PathSegment(curve, SegmentKind.RAPID, feed, it.line, PathMode.EXACT_STOP)
    feed = min(float(it.feed), machine.max_feed)
    naive = getattr(it, "naive_tolerance", None)
    return PathSegment(
        curve, SegmentKind.FEED, feed, it.line, it.path_mode, it.blend_tolerance, naive
    )
