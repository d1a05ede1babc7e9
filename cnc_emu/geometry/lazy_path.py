"""A Path whose geometry is built window by window, as the planner and the interpolator ask.

:meth:`LazyPath.from_program` interprets nothing itself: it takes a validated Program and screens
every move at once (``_deferred_program``): a move whose segment certainly builds and is kept
(finite ends apart by more than twice MIN_LENGTH; an arc with a radius; a NURBS that passes its
constructor's checks with margins) stays its programmed move, and only the others have their
segment built there, so a bad move is a GcodeError before any motion. The figures it decides on
(chord, length estimate, feed of each item: :mod:`cnc_emu.gcode.screen`) are the interpreter's,
computed once its items are final (``Program.screen``; a Program built elsewhere has them
computed here, by the same functions), so the screen itself is numpy masks over them: only the
dwells, the events and the moves it cannot vouch for go through a loop. The segments (curves,
arc lengths), the G64 corner smoothing (blends, merged and compressed G1 runs:
``cnc_emu.geometry.smoothing``) are built on demand. Asking for segment ``i``, junction ``i`` or
``s_start[i]`` builds the path up to there; ``len(path)``, ``path.length`` or iterating to the
end build all of it.

The windows give the same geometry as :meth:`Path.from_program` (the same segments, junctions,
arc lengths and events, bit for bit): each one calls :func:`smooth_segments` on a slice of the
programmed moves that starts and ends where no G1 run of the smoothing continues (a *restart
point*: the grouping from there on is the same as from the program start), and only the
segments between its first and last inner restart points are kept, so that both neighbours of
every blend they contain are in the slice. The run before the kept part is smoothed again in the
next window (the overlap).
"""

from __future__ import annotations

import math
import threading
from collections.abc import Iterator, Sequence
from typing import Any, overload

import numpy as np

from cnc_emu.config import SMOOTHING_MODES, MachineConfig
from cnc_emu.errors import GeometryError
from cnc_emu.gcode.program import (
    Dwell,
    Event,
    Motion,
    MoveScreen,
    Program,
)
from cnc_emu.gcode.screen import HUGE, screen_items
from cnc_emu.geometry import compress
from cnc_emu.geometry.curves import Nurbs
from cnc_emu.geometry.path import (
    MIN_LENGTH,
    Junction,
    Path,
    PathEvent,
    PathSegment,
    _junction,
    program_segment,
    stops_motion,
)
from cnc_emu.geometry.smoothing import smooth_segments

FIRST_WINDOW = 48  # programmed moves in the first window (time to the first setpoint)
WINDOW = 512  # programmed moves in the later windows


_SURE = 2.0 * MIN_LENGTH  # [mm] a move whose chord is this long is kept whatever the rounding


def _screen(program: Program, use_record: bool = True) -> MoveScreen:
    """The program's :class:`MoveScreen`: the interpreter's where it is bound to these very
    items, else computed now (from the G1 record where that is bound; ``use_record=False``:
    every item one by one; the same figures)."""
    scr = program.screen
    items = program.items
    if use_record and scr is not None and scr.items is items:
        return scr
    rec = program.straight
    return screen_items(items, rec if use_record and rec is not None else None)


def _sure_moves(scr: MoveScreen) -> np.ndarray:
    """The items (a bool mask) whose segment certainly builds and is kept: a move the screen
    vouches for (a chord, not NaN) whose chord is from _SURE up to HUGE."""
    chord = scr.chord
    return (chord >= _SURE) & (chord < HUGE)  # (NaN: False)


def _deferred_program(
    program: Program, machine: MachineConfig, use_record: bool = True
) -> tuple[list[Any], set[int], dict[int, float], list[tuple[int, Event]], np.ndarray, float]:
    """As :func:`~cnc_emu.geometry.path._program_segments`, but every move whose segment
    certainly builds and is kept stays its programmed move (built when a window needs it);
    the others are built now, so a bad move is a GcodeError at its line before any motion.
    Also returns each kept move's feed (as its segment's) and the programmed length estimate.

    The sure moves come from the program's :class:`MoveScreen` (:func:`_screen`) by numpy
    masks, whole runs at a time; only the dwells, the events and the moves it cannot vouch
    for go through the loop (``use_record=False``: the screen is computed item by item; the
    same result).
    """
    segs: list[Any] = []
    stops: set[int] = set()
    dwell: dict[int, float] = {}
    events: list[tuple[int, Event]] = []
    vmax = np.array(machine.axis_array("max_velocity"))
    cap = machine.max_feed
    absent = [k for k, a in enumerate(("x", "y", "z")) if a not in machine.axes]
    file = program.file
    items = program.items
    n = len(items)
    scr = _screen(program, use_record)
    kept = _sure_moves(scr)
    rapid = kept & (scr.kind == MoveScreen.RAPID)
    if absent:  # a rapid that moves along an axis the machine lacks: its segment raises
        for i in np.flatnonzero(rapid).tolist():
            it = items[i]
            if any(it.start[k] != it.end[k] for k in absent):
                rapid[i] = kept[i] = False
    # per item: its feed and its length estimate where it is kept (0.0 elsewhere: the sum in
    # item order, np.cumsum, is then the one a running total gives)
    feed_of = np.where(kept, scr.feed, 0.0)
    est_of = np.where(kept, scr.estimate, 0.0)
    at: list[int] = []  # the moves built now that are kept, their feeds and estimates
    at_feed: list[float] = []
    at_est: list[float] = []
    prev = 0
    for i in np.flatnonzero(~kept).tolist():
        if i > prev:  # a run of sure moves
            segs.extend(items[prev:i])
        prev = i + 1
        it = items[i]
        if isinstance(it, Dwell):
            last = len(segs) - 1
            dwell[last] = dwell.get(last, 0.0) + it.seconds
            stops.add(last)
            continue
        if isinstance(it, Event):
            events.append((len(segs), it))
            if stops_motion(it):
                stops.add(len(segs) - 1)
            continue
        # only its segment can tell (a bad move raises here, at its line)
        seg = program_segment(it, machine, vmax, file)
        if seg is not None:
            segs.append(seg)
            at.append(i)
            at_feed.append(seg.feed)
            c = seg.curve
            at_est.append(
                float(np.sum(np.linalg.norm(np.diff(c.points, axis=0), axis=1)))
                if isinstance(c, Nurbs)
                else c.length
            )
    if prev < n:
        segs.extend(items[prev:])
    if not segs:
        raise GeometryError("the program has no motion")
    if at:
        kept[at] = True
        feed_of[at] = at_feed
        est_of[at] = at_est
    total = float(np.cumsum(est_of)[-1]) if n else 0.0
    # a built segment's feed is capped already (and a rapid's is its own, set after)
    out = np.minimum(feed_of[kept], cap)
    # the kept rapids' speeds, as their segments' (_segment: vmax over the direction's parts)
    d = scr.rapid_dir[rapid[scr.rapids]]
    with np.errstate(divide="ignore"):
        out[rapid[kept]] = np.min(np.where(d > 1e-12, vmax / d, np.inf), axis=1)
    return segs, stops, dwell, events, out, total


class LazyPath(Path):
    """A :class:`Path` built on demand (module docstring); ``is_lazy`` is True."""

    is_lazy = True
    __setattr__ = object.__setattr__  # its own (private) state; the Path fields are properties

    def __init__(
        self,
        segments: list[PathSegment],
        stops: set[int],
        dwell: dict[int, float],
        events: list[tuple[int, Event]],
        mode: str,
        tolerance: float,
        file: str = "<string>",
    ) -> None:
        if mode not in SMOOTHING_MODES:
            raise GeometryError(f"unknown smoothing {mode!r} (known: {', '.join(SMOOTHING_MODES)})")
        if not segments:
            raise GeometryError("the program has no motion")
        self._orig = segments
        self._stops = stops
        self._dwell = dwell
        self._events_in = events
        self._no_merge = {n - 1 for n, _ in events}
        self._mode = mode
        self._tol = float(tolerance)
        self._file = file
        self._segs: list[PathSegment] = []
        self._starts: list[float] = [0.0]
        self._total = 0.0
        self._juncs: list[Junction] = []
        self._feeds = np.zeros(0)
        self._new_stops: set[int] = set()
        self._new_dwell: dict[int, float] = {}
        self._start_of: dict[int, int] = {}  # programmed move → index of its first piece
        self._next = 0  # first programmed move not emitted yet
        self._overlap = 0  # restart point before it (smoothed again with the next window)
        self._done = False
        self._window = FIRST_WINDOW
        self._machine: MachineConfig | None = None
        self._vmax = np.zeros(0)
        self._prog_feeds: np.ndarray | None = None  # from_program: the programmed feeds
        self._prog_length: float | None = None  # from_program: the programmed length estimate
        self._lock = threading.RLock()

    @classmethod
    def from_program(
        cls, program: Program, machine: MachineConfig, smoothing: str | None = None
    ) -> LazyPath:
        """The lazy Path of a validated Program (as :meth:`Path.from_program`, built on demand)."""
        segs, stops, dwell, events, feeds, length = _deferred_program(program, machine)
        mode = machine.planning.smoothing if smoothing is None else smoothing
        path = cls(segs, stops, dwell, events, mode, machine.corner_tolerance, program.file)
        path._machine = machine
        path._vmax = np.array(machine.axis_array("max_velocity"))
        path._prog_feeds = feeds
        path._prog_length = length
        return path

    def __getstate__(self) -> dict:
        """Pickled whole (the TUI sends the Path it built once to its processes): built to its
        end first, so that the copy needs neither the machine nor the lock."""
        self.build_all()
        with self._lock:
            state = dict(self.__dict__)
        state.pop("_lock", None)
        state["_machine"] = None
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._lock = threading.RLock()

    # -- the Path interface ---------------------------------------------------------------------
    @property
    def segments(self) -> _Built:  # type: ignore[override]
        return _Built(self, self._segs, self._need_segments)

    @property
    def junctions(self) -> _Built:  # type: ignore[override]
        return _Built(self, self._juncs, self._need_junctions)

    @property
    def s_start(self) -> _Starts:  # type: ignore[override]
        return _Starts(self)

    @property
    def events(self) -> _Events:  # type: ignore[override]
        return _Events(self)

    @property
    def start_dwell_s(self) -> float:  # type: ignore[override]
        return self._dwell.get(-1, 0.0)

    @property
    def end_dwell_s(self) -> float:  # type: ignore[override]
        self.build_all()
        return self._new_dwell.get(len(self._segs) - 1, 0.0)

    @property
    def file(self) -> str:  # type: ignore[override]
        return self._file

    @property
    def extras(self) -> dict:  # type: ignore[override]
        return {"smoothing": {"mode": self._mode, "programmed_segments": len(self._orig)}}

    @property
    def length(self) -> float:
        self.build_all()
        return self._total

    def __len__(self) -> int:
        self.build_all()
        return len(self._segs)

    def locate(self, s: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        ss = np.atleast_1d(np.asarray(s, dtype=float))
        top = float(np.max(ss)) if len(ss) else 0.0
        while not self._done and not self._total > top:
            self._extend()
        starts = np.asarray(self._starts)  # (a segment is appended before its end)
        n = len(starts) - 1
        ss = np.clip(ss, 0.0, float(starts[-1]))
        idx = np.clip(np.searchsorted(starts, ss, side="right") - 1, 0, n - 1)
        return idx, ss - starts[idx]

    # -- building -------------------------------------------------------------------------------
    @property
    def built(self) -> int:
        """Segments built so far."""
        return len(self._segs)

    @property
    def complete(self) -> bool:
        return self._done

    def build_all(self) -> None:
        while not self._done:
            self._extend()

    def programmed_feeds(self) -> np.ndarray:
        """[mm/s] the feed of every programmed move (each smoothed segment has one of them, or
        at a blend the lower of its neighbours')."""
        if self._prog_feeds is None:
            self._prog_feeds = np.array([self._built(i).feed for i in range(len(self._orig))])
        return self._prog_feeds

    def programmed_length(self) -> float:
        """[mm] an estimate of the programmed length (before smoothing; a NURBS by its control
        polygon, an arc by its mean-radius helix): for a progress display while the path is
        not built to its end."""
        if self._prog_length is None:
            total = 0.0
            for i in range(len(self._orig)):
                c = self._built(i).curve
                total += (
                    float(np.sum(np.linalg.norm(np.diff(c.points, axis=0), axis=1)))
                    if isinstance(c, Nurbs)
                    else c.length
                )
            self._prog_length = total
        return self._prog_length

    def _built(self, i: int) -> PathSegment:
        """Programmed segment ``i``, built now if it was deferred."""
        seg = self._orig[i]
        if isinstance(seg, Motion):
            seg = program_segment(seg, self._machine, self._vmax, self._file)
            if seg is None:  # pragma: no cover - the screen said it is kept
                raise GeometryError(f"line {self._orig[i].line}: a deferred move was dropped")
            self._orig[i] = seg
        return seg

    def _programmed(self, a: int, b: int) -> list[PathSegment]:
        """The programmed segments a..b-1 (deferred moves built now)."""
        orig = self._orig
        for i in range(a, b):
            if isinstance(orig[i], Motion):
                self._built(i)
        return orig[a:b]

    def has_segment(self, i: int) -> bool:
        self._need_segments(i + 1)
        return 0 <= i < len(self._segs)

    def built_starts(self) -> np.ndarray:
        return np.asarray(self._starts)

    def built_feeds(self) -> np.ndarray:
        k = len(self._feeds)
        if k < len(self._segs):
            self._feeds = np.concatenate([self._feeds, [seg.feed for seg in self._segs[k:]]])
        return self._feeds

    def known_length(self, s: float) -> float:
        """[mm] the path length once it is built past ``s`` to its end; inf while the built part
        ends beyond ``s`` (a check "s ≤ length" then holds either way)."""
        while not self._done and not self._total > s:
            self._extend()
        return self._total if self._done else math.inf

    def _need_segments(self, k: int) -> None:
        """At least ``k`` segments built, or all of them."""
        while len(self._segs) < k and not self._done:
            self._extend()

    def _need_junctions(self, k: int) -> None:
        self._need_segments(k + 1)

    def _event_at(self, i: int) -> PathEvent | None:
        """Event ``i`` once the path is built where it happens (None before)."""
        n, ev = self._events_in[i]
        if n >= len(self._orig):
            if not self._done:
                return None
            return PathEvent(self._total, ev)
        k = self._start_of.get(n)
        if k is None or k > len(self._segs):
            return None
        return PathEvent(float(self._starts[k]), ev)

    def _restarts(self, a: int, b: int) -> list[int]:
        """Restart points r in (a, b): no G1 run of the smoothing joins moves r-1 and r."""
        if self._mode == "off":
            return list(range(a + 1, b))
        segs = self._programmed(a, b)
        breaks = {i - a for i in self._stops | self._no_merge if a <= i < b}
        max_move = compress.MAX_RUN_MOVE if self._mode == "compress" else math.inf

        def tol_of(seg: PathSegment) -> float:
            t = seg.blend_tolerance
            return self._tol if t is None else float(t)

        joined = set()
        for i0, i1 in compress._runs(segs, breaks, tol_of, max_move):
            joined.update(range(i0 + a, i1 + a))  # junction j joins moves j and j+1
        return [r for r in range(a + 1, b) if r - 1 not in joined]

    def _extend(self) -> None:
        """Build one more window (module docstring); one thread at a time (the planner may
        run in a thread of its own)."""
        with self._lock:
            if not self._done:
                self._extend_locked()

    def _extend_locked(self) -> None:
        n = len(self._orig)
        a, e = self._overlap, self._next
        size = self._window
        inner: list[int] = []
        while True:
            end = min(n, e + size)
            if end >= n:
                c, b = n, n
                break
            inner = self._restarts(a, end)
            rs = [r for r in inner if r > e]
            if len(rs) >= 2:
                c, b = rs[-1], rs[-2]
                break
            size *= 2
        self._window = WINDOW
        sm = smooth_segments(
            self._programmed(a, c),
            {i - a for i in self._stops if a <= i < c},
            {i - a for i in self._no_merge if a <= i < c},
            self._mode,
            self._tol,
        )
        lo = sm.start_of[e - a]  # the blend before move e belongs to this window
        hi = sm.start_of[b - a] if b < c else len(sm.segments)
        base = len(self._segs)
        for i in range(e, b):
            self._start_of[i] = base + sm.start_of[i - a] - lo
            last = base + sm.end_of[i - a] - lo
            if i in self._stops:
                self._new_stops.add(last)
            if i in self._dwell:
                self._new_dwell[last] = self._new_dwell.get(last, 0.0) + self._dwell[i]
        for seg in sm.segments[lo:hi]:
            length = seg.curve.length
            if not math.isfinite(length):
                raise GeometryError(f"segment at line {seg.line} has no finite length")
            self._segs.append(seg)
            self._total += length
            self._starts.append(self._total)
        if b >= n:
            self._done = True
        else:
            before = [r for r in inner if r < b]
            self._overlap = before[-1] if before else a
            self._next = b
        # the junctions whose both sides are built (their stops come with the side before)
        while len(self._juncs) < len(self._segs) - 1:
            i = len(self._juncs)
            self._juncs.append(
                _junction(
                    self._segs[i],
                    self._segs[i + 1],
                    i in self._new_stops,
                    self._new_dwell.get(i, 0.0),
                )
            )


class _Built(Sequence):
    """A view of a LazyPath's built list that builds on demand."""

    def __init__(self, path: LazyPath, items: list, need: Any) -> None:
        self._path, self._items, self._need = path, items, need

    def __len__(self) -> int:
        self._path.build_all()
        return len(self._items)

    @overload
    def __getitem__(self, i: int) -> Any: ...
    @overload
    def __getitem__(self, i: slice) -> list: ...
    def __getitem__(self, i: Any) -> Any:
        if isinstance(i, slice):
            if i.stop is None or i.stop < 0 or (i.start is not None and i.start < 0):
                self._path.build_all()
            else:
                self._need(int(i.stop))
            return self._items[i]
        i = int(i)
        if i < 0:
            self._path.build_all()
        else:
            self._need(i + 1)
        return self._items[i]

    def __iter__(self) -> Iterator[Any]:
        k = 0
        while True:
            self._need(k + 1)
            if k >= len(self._items):
                return
            yield self._items[k]
            k += 1


class _Starts:
    """``s_start`` of a LazyPath: indexing builds up to there; as an array, all of it."""

    def __init__(self, path: LazyPath) -> None:
        self._path = path

    def __getitem__(self, i: Any) -> Any:
        p = self._path
        if isinstance(i, slice):
            if i.stop is None or i.stop < 0 or (i.start is not None and i.start < 0):
                p.build_all()
            else:
                p._need_segments(max(int(i.stop) - 1, 0))
            return np.asarray(p._starts)[i]
        if isinstance(i, int | np.integer):
            if i < 0:
                p.build_all()
            else:
                p._need_segments(int(i))
            return p._starts[i]
        arr = np.asarray(i)
        if arr.size:
            if np.min(arr) < 0:
                p.build_all()
            else:
                p._need_segments(int(np.max(arr)))
        return np.asarray(p._starts)[arr]

    def __len__(self) -> int:
        self._path.build_all()
        return len(self._path._starts)

    def __array__(self, dtype: Any = None, copy: Any = None) -> np.ndarray:
        self._path.build_all()
        return np.asarray(self._path._starts, dtype=dtype)


class _Events(Sequence):
    """``events`` of a LazyPath: the count is the program's; an event resolves once the path is
    built where it happens (``ready``)."""

    def __init__(self, path: LazyPath) -> None:
        self._path = path

    def __len__(self) -> int:
        return len(self._path._events_in)

    def ready(self, i: int) -> PathEvent | None:
        """Event ``i`` if the built path reaches it, else None (nothing is built)."""
        return self._path._event_at(i)

    def __getitem__(self, i: Any) -> Any:
        if isinstance(i, slice):
            return [self[k] for k in range(*i.indices(len(self)))]
        i = int(i)
        if i < 0:
            i += len(self)
        p = self._path
        while (ev := p._event_at(i)) is None:
            if p._done:
                raise IndexError(i)
            p._extend()
        return ev
