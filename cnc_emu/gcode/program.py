"""The canonical program: what the interpreter produces and every later stage consumes.

All coordinates are machine coordinates in mm (offsets, units and G53 already applied), feeds in
mm/s, times in s. Each item carries the 1-based source line (and file) it came from.
"""

from __future__ import annotations

import enum
import operator
from array import array
from dataclasses import dataclass, field
from typing import Any

Vec3 = tuple[float, float, float]


class PathMode(enum.Enum):
    """Path control mode at the end of a move (G61, G61.1, G64)."""

    EXACT_PATH = "G61"
    EXACT_STOP = "G61.1"
    BLEND = "G64"


@dataclass(frozen=True, slots=True)
class Motion:
    """Common fields of every motion segment."""

    line: int  # 1-based source line
    start: Vec3  # [mm]
    end: Vec3  # [mm]


@dataclass(frozen=True, slots=True)
class RapidMove(Motion):
    """G0 straight traverse; runs at the axis limits."""

    kind = "rapid"


@dataclass(frozen=True, slots=True)
class LineMove(Motion):
    """G1 straight feed."""

    feed: float = 0.0  # [mm/s]
    path_mode: PathMode = PathMode.BLEND
    blend_tolerance: float | None = None  # [mm] G64 P; None = machine corner_tolerance
    naive_tolerance: float | None = None  # [mm] G64 Q (naive CAM detector); None = as P
    kind = "line"


@dataclass(frozen=True, slots=True)
class ArcMove(Motion):
    """G2/G3 circular or helical feed.

    ``center`` lies in the plane of ``start`` (its component along ``normal`` equals the start's);
    ``turns`` is LinuxCNC's rotation: +1 one counter-clockwise arc of less than or equal to a full
    turn about ``normal``, -1 clockwise, ±(1 + n) with n extra full turns (G2/G3 P words).
    The helix rises linearly along ``normal`` from start to end.
    """

    center: Vec3 = (0.0, 0.0, 0.0)
    normal: Vec3 = (0.0, 0.0, 1.0)
    turns: int = 1
    feed: float = 0.0  # [mm/s]
    path_mode: PathMode = PathMode.BLEND
    blend_tolerance: float | None = None
    kind = "arc"


@dataclass(frozen=True, slots=True)
class NurbsMove(Motion):
    """G6.2 or G5.2 NURBS feed.

    Knots normalized to [0, 1]; len(knots) = len(points) + degree + 1.
    """

    degree: int = 3
    knots: tuple[float, ...] = ()
    points: tuple[Vec3, ...] = ()
    weights: tuple[float, ...] = ()
    feed: float = 0.0  # [mm/s]
    path_mode: PathMode = PathMode.BLEND
    blend_tolerance: float | None = None
    kind = "nurbs"


@dataclass(frozen=True, slots=True)
class Dwell:
    """G4: stop, then wait."""

    line: int
    seconds: float
    kind = "dwell"


class EventKind(enum.Enum):
    SPINDLE = "spindle"  # data: {"state": "cw"|"ccw"|"off", "speed": rpm}
    COOLANT = "coolant"  # data: {"mist": bool, "flood": bool}
    TOOL = "tool"  # data: {"select": n} (T) or {"change": n} (M6)
    PAUSE = "pause"  # data: {"optional": bool} (M0 / M1)
    MESSAGE = "message"  # data: {"text": str}
    FEED_UNITS = "units"  # informational
    PROGRAM_END = "end"  # data: {"code": "M2"|"M30"}


@dataclass(frozen=True, slots=True)
class Event:
    """A non-motion action, in program order between motions. Pauses and program end stop motion."""

    line: int
    event: EventKind
    data: dict[str, Any] = field(default_factory=dict)

    @property
    def kind(self) -> str:
        return self.event.value


Item = RapidMove | LineMove | ArcMove | NurbsMove | Dwell | Event
FeedMove = LineMove | ArcMove | NurbsMove


class StraightRecord:
    """A columnar record of the G1 moves the interpreter appended, filled as it creates them.

    ``values`` holds four floats per recorded move: its index in the items, its chord
    ``math.dist(start, end)``, the sum ``s0 + s1 + s2 + e0 + e1 + e2`` of its coordinates (finite
    exactly where ``math.isfinite`` of that sum is, the geometry's own test of its ends) and its
    feed; ``moves`` the move objects themselves, so that a reader can check that each is still the
    item at its index (items may be replaced later). Raw figures only: thresholds are the
    reader's.
    """

    __slots__ = ("items", "moves", "values")

    def __init__(self) -> None:
        self.values: array = array("d")
        self.moves: list[LineMove] = []
        self.items: tuple[Item, ...] | None = None  # what it was checked against (bind)

    def bind(self, items: tuple[Item, ...]) -> StraightRecord | None:
        """This record, checked against the final ``items`` (each recorded move is the item at
        its index) and bound to them; None where some is not (the interpreter replaced or
        removed recorded moves: cutter compensation, lathe cycles)."""
        at = list(map(int, self.values[0::4]))
        if not at or len(at) != len(self.moves) or at[-1] >= len(items):
            return None
        picked = operator.itemgetter(*at)(items) if len(at) > 1 else (items[at[0]],)
        if not all(map(operator.is_, picked, self.moves)):
            return None
        self.items = items
        return self


class MoveScreen:
    """Columns, one row per item, of the figures the lazy path's load screen decides on
    (:func:`cnc_emu.gcode.screen.screen_items`, which documents them): ``kind`` (the class
    constants below), ``chord`` [mm] (NaN where only building the move's segment can tell),
    ``estimate`` [mm] (a length estimate) and ``feed`` [mm/s] (0.0 for a rapid, a dwell or an
    event); ``items`` the items they describe (a reader checks that they are its program's).
    ``rapids``: the rows of the rapids with a chord, ``rapid_dir`` (one row each) their unit
    directions' magnitudes, from which the axis limits give their speeds.
    """

    OTHER, LINE, RAPID, ARC, NURBS = 0, 1, 2, 3, 4  # kind: a dwell or an event is OTHER

    __slots__ = ("chord", "estimate", "feed", "items", "kind", "rapid_dir", "rapids")

    def __init__(
        self,
        items: tuple[Item, ...],
        kind: Any,
        chord: Any,
        estimate: Any,
        feed: Any,
        rapids: Any,
        rapid_dir: Any,
    ) -> None:
        self.items = items
        self.kind = kind  # numpy arrays: uint8, float64 ×3 of len(items); intp; (k, 3)
        self.chord = chord
        self.estimate = estimate
        self.feed = feed
        self.rapids = rapids
        self.rapid_dir = rapid_dir


@dataclass(frozen=True, slots=True)
class Program:
    """An ordered, validated list of canonical items.

    ``straight`` (optional, the interpreter's): a :class:`StraightRecord` of its G1 moves, and
    ``screen`` (optional, the interpreter's): the :class:`MoveScreen` of all its items; each is
    valid only while its ``items`` is this program's ``items`` (neither is part of the
    program's value).
    """

    items: tuple[Item, ...]
    file: str = "<string>"
    source_lines: int = 0
    straight: StraightRecord | None = field(default=None, compare=False, repr=False)
    screen: MoveScreen | None = field(default=None, compare=False, repr=False)

    @property
    def motions(self) -> list[Motion]:
        return [it for it in self.items if isinstance(it, Motion)]
