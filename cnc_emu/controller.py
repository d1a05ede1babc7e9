"""The controller: planning → interpolation → link → telemetry, window by window.

Two ways in:

- :func:`run_program` runs a whole program and returns a :class:`RunResult` (summary with the
  DESIGN.md keys, setpoint arrays, actual positions when drives ran, events, fault record).
- :class:`Controller` is the step-wise API (for the TUI)::

      ctl = Controller(machine, planner="tfss", mapper="exact", link="virtual")
      ctl.load("gcode_samples/star.ngc")
      ctl.start()
      for win in ctl.windows(max_ticks=50):   # TelemetryWindow per call, simulated time
          ...                                  # (ctl.feed_hold(), resume(), abort(),
      result = ctl.result()                    #  set_feed_override(r) from any thread)
      ctl.close()

Feed hold, resume and override act by time scaling of the planned profile along the path with
smooth ramps (see :mod:`cnc_emu.interpolation.timeline`); abort and link or drive faults make a
controlled stop along the path, never faster than the plan at any point of it. The setpoint
stream never jumps by more than vmax·T and never carries NaN (the link validates it too).
"""

from __future__ import annotations

import collections
import queue
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path as FsPath
from typing import Any

import numpy as np

from cnc_emu.config import MachineConfig, load_machine
from cnc_emu.errors import ConfigError
from cnc_emu.gcode.program import Program
from cnc_emu.geometry.path import Path, PathEvent
from cnc_emu.interpolation.interpolator import Interpolator, Setpoints
from cnc_emu.interpolation.timeline import Phase, Timeline
from cnc_emu.telemetry import runinfo
from cnc_emu.telemetry.records import (
    EventRecord,
    FaultRecord,
    RunResult,
    RunState,
    TelemetryWindow,
)

__all__ = [
    "Controller",
    "EventRecord",
    "FaultRecord",
    "RunResult",
    "RunState",
    "TelemetryWindow",
    "load_path",
    "run_program",
]

ProgressFn = Callable[[float, float], None]  # (fraction of the path done, simulated time [s])


def load_path(program_or_path: Program | str | FsPath, machine: MachineConfig) -> Path:
    """A Path from a Program or a G-code file (validated)."""
    if isinstance(program_or_path, Path):
        return program_or_path
    if not isinstance(program_or_path, Program):
        from cnc_emu.gcode import parse_file

        program_or_path = parse_file(program_or_path, machine)
    return Path.from_program(program_or_path, machine)


class Controller:
    """Step-wise controller; commands from other threads are applied at the next window."""

    def __init__(
        self,
        machine: MachineConfig | str,
        planner: str = "tfss",
        mapper: str = "exact",
        link: str = "none",
        realtime: bool = False,
        inject: Any = None,
        log_path: str | FsPath | None = None,
        live_metrics: bool = False,
    ) -> None:
        self.live_metrics = live_metrics  # chord error per window (for a live display)
        self.machine = load_machine(machine) if isinstance(machine, str) else machine
        self.planner_name = planner
        self.mapper_name = mapper
        self.link = link or "none"
        self.realtime = realtime
        self.inject = inject
        self.log_path = log_path
        self.path: Path | None = None
        self.state = RunState.IDLE
        self.override = 1.0
        self._time_scaled = False  # a hold or an override changed the planned timing
        self.fault: FaultRecord | None = None
        self._commands: collections.deque[tuple[str, float]] = collections.deque()
        self._parts: list[Setpoints] = []
        self._actual: list[np.ndarray] = []
        self._fe: list[np.ndarray] = []
        self._chunks: _ChunkFeed | None = None
        self._window = 10 if realtime else None  # real time: short windows between periods
        self._master: Any = None
        self._events: list[EventRecord] = []
        self._next_event = 0
        self._stop_started: int | None = None

    # -- set-up ---------------------------------------------------------------------------------
    def load(self, program_or_path: Program | str | FsPath | Path) -> Path:
        """Parse (if a file) and build the path; no motion yet."""
        self.path = load_path(program_or_path, self.machine)
        return self.path

    def start(self, chunks: Iterable[Any] | None = None) -> None:
        """Start planning and, with a link, bring the drives up at the path start.

        ``chunks``: the planned chunks (``plan_iter`` of this path and machine) from elsewhere,
        e.g. a planner in another process; only the first is waited for, the rest are taken as
        the motion reaches them (in real time too: pulling a chunk must be cheap).
        """
        if self.path is None:
            raise RuntimeError("Controller.start() before load()")
        if self.inject and self.link == "none":
            raise ConfigError("fault injection needs a link (--inject with --link none)")
        m = self.machine
        self._planner = _get_planner(self.planner_name)
        source = self._planner.plan_iter(self.path, m) if chunks is None else iter(chunks)
        self._chunks = _ChunkFeed(source, ahead=False)
        self.interp = Interpolator(self.path, m, self.mapper_name)
        self._lines = np.array([seg.line for seg in self.path.segments])
        a_lim = min([m.max_accel] + [ax.max_accel for ax in m.axes.values()])
        j_lim = min([m.max_jerk] + [ax.max_jerk for ax in m.axes.values()])
        v_ref = max(seg.feed for seg in self.path.segments)
        feeds = np.array([seg.feed for seg in self.path.segments])
        path = self.path

        def feed_at(s: np.ndarray) -> np.ndarray:
            return feeds[path.locate(s)[0]]

        self.timeline = Timeline(
            m.period,
            self.path.length,
            a_lim,
            j_lim,
            min(v_ref, m.max_feed),
            feed_at=feed_at,
            max_feed=m.max_feed,
        )
        # the first chunk before the drives start their clock; in real time the whole plan, so
        # that no planning (which holds the GIL for long stretches) runs between periods
        while self._plan_more() and self.realtime and chunks is None:
            pass
        if self.link != "none":
            from cnc_emu.link.master import CspMaster

            nodes = (1, 2, 3)[: max(1, len(m.axis_names))]
            self._master = CspMaster(
                m,
                link=self.link,
                realtime=self.realtime,
                inject=self.inject,
                log_path=self.log_path,
                nodes=nodes,
            )
            self._master.start(self.path.segments[0].curve.start)
        self.state = RunState.RUNNING

    # -- commands (thread-safe: queued) ---------------------------------------------------------
    def feed_hold(self) -> None:
        """Decelerate to rest along the path (smooth ramp of the override to 0)."""
        self._commands.append(("hold", 0.0))

    def resume(self) -> None:
        """Continue after a hold, ramping back to the current override."""
        self._commands.append(("resume", 0.0))

    def set_feed_override(self, ratio: float) -> None:
        """Feed override 0.1–1.5 (clamped), reached through a smooth ramp, never a jump.

        The override time-scales the planned profile (it is not re-planned): below 1 every limit
        keeps its margin; above 1 the rate is capped by the headroom of the plan ahead
        (:meth:`Timeline.rate_cap`: the stage-one bound, max_feed and the tangential limits),
        so an override above 100 % speeds up only where the plan has room.
        """
        self._commands.append(("override", float(min(max(ratio, 0.1), 1.5))))

    def abort(self) -> None:
        """Controlled stop along the path within the limits, then end the run (ABORTED)."""
        self._commands.append(("abort", 0.0))

    def _apply_commands(self) -> None:
        tl = self.timeline
        while self._commands:
            cmd, val = self._commands.popleft()
            if self.state in (RunState.STOPPING, RunState.DONE, RunState.ABORTED, RunState.FAULT):
                continue
            self._time_scaled = True
            if cmd == "hold":
                tl.set_rate(0.0)
                self.state = RunState.HOLDING
            elif cmd == "resume" and self.state in (RunState.HOLDING, RunState.HELD):
                tl.set_rate(self.override)
                self.state = RunState.RUNNING
            elif cmd == "override":
                self.override = val
                if self.state is RunState.RUNNING:
                    tl.set_rate(val)
            elif cmd == "abort":
                tl.stop()
                self._stop_started = tl.k_next
                self.state = RunState.STOPPING if tl.phase is Phase.STOPPING else RunState.ABORTED

    # -- the cycle ------------------------------------------------------------------------------
    def _plan_more(self) -> bool:
        """Load the next planned chunk; False when planning is finished."""
        assert self._chunks is not None
        if self.timeline.finished:
            return False
        chunk = self._chunks.next()
        if chunk is None:
            self.timeline.finished = True
            return False
        self.timeline.add_chunk(chunk)
        return True

    def plan_all(self) -> Any:
        """Plan the rest of the program now; the whole planned FeedProfile so far (for display).

        Chunks are joined end to start (global time from 0); ``stats`` of the first chunk.
        """
        if self._chunks is None:
            self.start()
        while self._plan_more():
            pass
        from cnc_emu.planning.profile import concatenate

        return concatenate(self.timeline.chunks)

    @property
    def planning_time_s(self) -> float:
        """[s] wall time spent inside the planner so far."""
        return self._chunks.planning_time_s if self._chunks is not None else 0.0

    @property
    def finished(self) -> bool:
        return self.state in (RunState.DONE, RunState.ABORTED, RunState.FAULT)

    def step_window(self, max_ticks: int | None = None) -> TelemetryWindow | None:
        """Produce (and stream, with a link) the next window of setpoints; None when finished."""
        if self.finished:
            return None
        if self.state is RunState.IDLE:
            self.start()
        self._apply_commands()
        max_ticks = max_ticks or self._window
        tl = self.timeline
        ticks = tl.next_ticks(max_ticks)
        while ticks is None and tl.phase is not Phase.DONE:
            if tl.finished or not self._plan_more():
                tl.finished = True
            ticks = tl.next_ticks(max_ticks)
        if ticks is None:
            self._finish()
            return None
        seg, u, xyz = self.interp.map_s(ticks.s, ticks.v, ticks.a)
        sp = Setpoints(ticks.k, ticks.t, ticks.s, ticks.v, ticks.a, ticks.j, seg, u, xyz)
        actual = fe = None
        if self._master is not None:
            sp, actual, fe = self._stream(sp)
        self._parts.append(sp)
        if actual is not None:
            self._actual.append(actual)
            self._fe.append(fe)
        self._collect_events(sp)
        if tl.phase is Phase.HELD and self.state is RunState.HOLDING:
            self.state = RunState.HELD
        if tl.phase is Phase.DONE:
            self._finish()
        lines = self._lines[sp.segment]
        frac = float(sp.s[-1] / self.path.length) if len(sp) else 1.0
        chord = self._live_chord(sp) if self.live_metrics else None
        return TelemetryWindow(sp, actual, fe, self.state, tl.rate, lines, frac, chord)

    def _live_chord(self, sp: Setpoints) -> np.ndarray:
        """Chord error of each setpoint of the window to the one before it (0 for the first)."""
        from cnc_emu.telemetry.metrics import chord_errors

        prev = self._parts[-2] if len(self._parts) >= 2 else None
        if prev is None or len(prev) == 0:
            return np.concatenate(([0.0], chord_errors(self.path, sp))) if len(sp) else sp.s
        both = Setpoints.concatenate([_tail(prev, 1), sp])
        return chord_errors(self.path, both)

    def windows(self, max_ticks: int | None = None) -> Iterator[TelemetryWindow]:
        """Iterate ``step_window`` until the run is finished."""
        while (w := self.step_window(max_ticks)) is not None:
            yield w

    def _stream(self, sp: Setpoints) -> tuple[Setpoints, np.ndarray, np.ndarray]:
        n = len(sp)
        actual = np.empty((n, 3))
        fe = np.empty(n)
        master = self._master
        for i in range(n):
            fb = master.step(sp.xyz[i])
            actual[i] = fb.actual_mm
            fe[i] = fb.following_error_mm
            if fb.fault is not None and self.fault is None:
                stopping = self.state is RunState.STOPPING  # already stopping (abort)
                self._on_fault(fb, sp, i, replan=not stopping)
                if not stopping:
                    keep = i + 1
                    return _head(sp, keep), actual[:keep], fe[:keep]
        return sp, actual, fe

    def _on_fault(self, fb: Any, sp: Setpoints, i: int, replan: bool = True) -> None:
        """Record the fault; unless a stop is already running, stop from the tick after ``i``."""
        if replan:
            tl = self.timeline
            tl.rewind(int(sp.k[i]) + 1, (float(sp.s[i]), float(sp.feed[i]), float(sp.accel[i])))
            self.interp.reset()
            tl.stop()
            self._stop_started = int(sp.k[i]) + 1
        inj = runinfo.injected_onset(self.inject, fb.fault)
        self.fault = FaultRecord(
            kind=fb.fault,
            message=fb.message,
            detected_period=int(fb.k),
            detected_t=float(fb.t),
            injected_t=inj[0],
            node=inj[1],
            period_s=self.machine.period,
        )
        self.state = RunState.STOPPING

    def _collect_events(self, sp: Setpoints) -> None:
        evs = self.path.events
        while self._next_event < len(evs) and len(sp):
            ev: PathEvent = evs[self._next_event]
            hit = np.flatnonzero(sp.s >= ev.s - 1e-9)
            if len(hit) == 0:
                break
            j = int(hit[0])
            self._events.append(EventRecord(float(sp.t[j]), float(ev.s), ev.event))
            self._next_event += 1

    def _finish(self) -> None:
        if self.fault is not None:
            last_k = int(self._parts[-1].k[-1]) if self._parts else 0
            stop = last_k - (self._stop_started or last_k) + 1
            self.fault = _replace(self.fault, stop_periods=stop)
            self.state = RunState.FAULT
        elif self.state is RunState.STOPPING:
            self.state = RunState.ABORTED
        elif not self.finished:
            self.state = RunState.DONE

    def close(self) -> None:
        """Disable the drives and flush the run log (safe to call twice)."""
        if self._master is not None:
            self._master.close()

    # -- results --------------------------------------------------------------------------------
    def result(self, metrics: bool = True) -> RunResult:
        """The RunResult of what ran so far (normally after the run finished)."""
        assert self.path is not None
        sp = Setpoints.concatenate(self._parts)
        actual = np.concatenate(self._actual) if self._actual else None
        stats = self._master.stats if self._master is not None else None
        tl = self.timeline
        machining = float(sum(c.duration for c in tl.chunks))
        if self.fault is not None or self.state is not RunState.DONE or self._time_scaled:
            machining = float(sp.t[-1] - sp.t[0]) if len(sp) else 0.0
        summary, met, extra = runinfo.summarize(
            self.path,
            self.machine,
            sp,
            actual,
            stats,
            planner=self.planner_name,
            mapper=self.mapper_name,
            planning_time_s=self.planning_time_s,
            machining_time_s=machining,
            metrics=metrics,
        )
        summary["state"] = self.state.value
        if self.fault is not None:
            summary["fault"] = getattr(self.fault.kind, "name", str(self.fault.kind)).lower()
            summary["fault_message"] = self.fault.message
        summary = runinfo.order_summary(summary)
        return RunResult(
            summary=summary,
            setpoints=sp,
            actual=actual,
            events=tuple(self._events),
            fault=self.fault,
            path=self.path,
            machine=self.machine,
            metrics=met,
            link_stats=stats,
            extra=extra,
        )


_END = object()


class _ChunkFeed:
    """Planned chunks in order; in real time planned ahead by a worker thread."""

    def __init__(self, chunks: Iterator[Any], ahead: bool, depth: int = 8) -> None:
        self.planning_time_s = 0.0
        self._it = chunks
        self._q: queue.Queue[Any] | None = queue.Queue(maxsize=depth) if ahead else None
        if self._q is not None:
            threading.Thread(target=self._worker, name="planner", daemon=True).start()

    def _take(self) -> Any:
        t0 = time.perf_counter()
        try:
            return next(self._it)
        except StopIteration:
            return _END
        finally:
            self.planning_time_s += time.perf_counter() - t0

    def _worker(self) -> None:
        assert self._q is not None
        try:
            while (item := self._take()) is not _END:
                self._q.put(item)
            self._q.put(_END)
        except BaseException as exc:  # noqa: BLE001 - handed to the consumer, raised there
            self._q.put(exc)

    def next(self) -> Any:
        """The next chunk, or None at the end (a planner error is raised here)."""
        item = self._take() if self._q is None else self._q.get()
        if isinstance(item, BaseException):
            raise item
        return None if item is _END else item


def _get_planner(name: str) -> Any:
    try:
        from cnc_emu.planning import get_planner
    except ImportError:  # planning package without the helper yet: resolve directly
        from cnc_emu.registry import PLANNER_GROUP, resolve

        return resolve(PLANNER_GROUP, name)()
    return get_planner(name)


def _tail(sp: Setpoints, n: int) -> Setpoints:
    names = ("k", "t", "s", "feed", "accel", "jerk", "segment", "u", "xyz")
    return Setpoints(*(getattr(sp, a)[-n:] for a in names))


def _head(sp: Setpoints, n: int) -> Setpoints:
    names = ("k", "t", "s", "feed", "accel", "jerk", "segment", "u", "xyz")
    return Setpoints(*(getattr(sp, a)[:n] for a in names))


def _replace(rec: FaultRecord, **kw: Any) -> FaultRecord:
    import dataclasses

    return dataclasses.replace(rec, **kw)


def run_program(
    program_or_path: Program | str | FsPath,
    machine: MachineConfig | str,
    planner: str = "tfss",
    mapper: str = "exact",
    link: str = "none",
    realtime: bool = False,
    inject: Any = None,
    log_path: str | FsPath | None = None,
    progress: ProgressFn | None = None,
    metrics: bool = True,
) -> RunResult:
    """Plan, interpolate and (with a link) stream a whole program; the result keeps a fault.

    On a link or drive fault the controller stops along the path and the result carries a
    :class:`FaultRecord` (``result.raise_for_fault()`` raises DriveFaultError or LinkError).
    """
    ctl = Controller(machine, planner, mapper, link, realtime, inject, log_path)
    ctl.load(program_or_path)
    try:
        ctl.start()
        for w in ctl.windows():
            if progress is not None and len(w.setpoints):
                progress(w.fraction, float(w.setpoints.t[-1]))
    finally:
        ctl.close()
    return ctl.result(metrics=metrics)
