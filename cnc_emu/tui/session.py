"""The TUI's only door to the controller: load, plan, run, hold, override, abort, compare.

The controller runs in a child process (``spawn``), so neither the plots nor the widgets of the
UI compete with the control loop for the GIL: in real time the link gets a core of its own, and
in lockstep the UI stays responsive. The parent `Session` sends commands over a pipe; the child
answers with windows of telemetry (numpy arrays), which `Session.run` turns into `Sample`
records in the ring buffer the UI polls. A change in the controller's API is absorbed here.
"""

from __future__ import annotations

import atexit
import collections
import multiprocessing as mp
import pickle
import queue
import sys
import threading
import time
import traceback
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from cnc_emu import errors
from cnc_emu.errors import CncEmuError, GcodeError
from cnc_emu.states import RunState
from cnc_emu.tui import messages as m
from cnc_emu.tui.telemetry_ring import (
    DriveStatus,
    LinkStatus,
    LoadResult,
    PlanGrowth,
    PlanView,
    RunOutcome,
    SourceError,
    TelemetryRing,
    decimate,
    plan_view,
    samples_from_arrays,
)

PLANNER_NICE = 3  # the planner process's niceness above the UI's
# [s] of planned motion before a run the controller plans itself starts (MDI, jog, run from
# line); the controller's planning thread keeps ahead from there, as the planner process does
FIRST_HORIZON_S = 0.5
_SP_FIELDS = ("k", "t", "s", "feed", "accel", "jerk", "segment", "u", "xyz")


# =============================================================================== child process
_NOTHING = object()  # the outbox's queue was empty


class _Outbox:
    """Messages to the UI sent by a thread of their own, so that the control loop never waits
    on the pipe: a UI busy drawing for 250 ms (measured on 3D_Chips at load 1.5) let the pipe
    fill, the loop's ``send`` block and the servo's setpoint queue (200 ms) run dry, an
    UNDERRUN fault. Windows that pile up while the UI is busy go as one (columns joined, the
    latest link status): nothing is dropped, and the order of the other messages is kept."""

    def __init__(self, conn: Any) -> None:
        self.conn = conn
        self._q: queue.Queue[Any] = queue.Queue()
        self._thread = threading.Thread(target=self._run, name="cnc-emu-outbox", daemon=True)
        self._thread.start()

    def send(self, msg: Any) -> None:
        """Queue ``msg`` (never blocks)."""
        self._q.put(msg)

    def close(self) -> None:
        """Send what is queued, then stop the thread."""
        self._q.put(None)
        self._thread.join()

    def _run(self) -> None:
        while True:
            msg = self._q.get()
            windows = []
            while isinstance(msg, m.Window):  # and those queued behind it, without waiting
                windows.append(msg)
                try:
                    msg = self._q.get_nowait()
                except queue.Empty:
                    msg = _NOTHING
            if windows:
                self._send(_joined(windows))
            if msg is None:
                return
            if msg is not _NOTHING:
                self._send(msg)

    def _send(self, msg: Any) -> None:
        try:
            self.conn.send(msg)
        except (OSError, ValueError):
            pass  # the UI is gone: the run goes on to its end (its log is kept)


def _joined(windows: list[Any]) -> Any:
    """One `Window` of several in a row: their columns concatenated, the last link status."""
    if len(windows) == 1:
        return windows[0]
    keys = windows[0].arrays.keys()
    if any(w.arrays.keys() != keys for w in windows):
        keys = set.intersection(*(set(w.arrays) for w in windows))
    arrays = {k: np.concatenate([np.asarray(w.arrays[k]) for w in windows]) for k in keys}
    return m.Window(arrays, windows[-1].link)


class _Engine:
    """Child side: owns the controller; answers the parent's requests on `conn`.

    One thread reads the pipe (two threads receiving on one Connection would interleave its
    bytes): planned chunks go straight to `pending` (the controller's planning thread takes
    them from there), every other message to `inbox` for the main thread.
    """

    def __init__(self, conn: Any) -> None:
        self.conn = conn
        self.ctl: Any = None
        self.pause_at: float | None = None
        self.frozen = False
        self.loaded: Any = None  # the Path of the last 'load' (built before the run is asked)
        self.inbox: queue.Queue[tuple] = queue.Queue()
        self._cv = threading.Condition()
        self.pending: collections.deque[Any] = collections.deque()  # chunks not yet taken
        self.plan_done = True
        self.plan_error = ""
        self.standby: Any = None  # a servo process with its drives up, for the next run
        self.warm = False  # the last real-time run took the standby servo
        self.warmed: set[tuple[str, str]] = set()  # (machine, planner) planned once here
        threading.Thread(target=self._read, name="cnc-emu-inbox", daemon=True).start()

    def prewarm(self, machine: str, link: str, position: tuple[float, float, float]) -> None:
        """Have a standby servo ready with its drives up at `position` (virtual link only)."""
        from cnc_emu.tui.standby import Standby, standby_params, supported

        if not supported(link):
            return
        params = standby_params(machine, link, position)
        sb = self.standby
        if sb is not None and sb.matches(params):
            return
        if sb is not None:
            sb.close()
        self.standby = Standby(params)

    def warm_planning(self, machine: str, planner: str) -> None:
        """Plan and sample a 3-move program once with `planner`, without a link: the first
        run this process plans itself (MDI, jog, the approach before `s`) then starts without
        the first call's one-time costs (0.46 s of CPU on the default machine, 0.05 s after)."""
        if (machine, planner) in self.warmed:
            return
        self.warmed.add((machine, planner))
        from cnc_emu.config import load_machine
        from cnc_emu.controller import run_program
        from cnc_emu.gcode import parse_string

        text = "G21 G90 G53 G1 X0.5 Y0.5 Z0 F600\nG53 G1 X1 Y0 Z0.5\nG53 G1 X0 Y0 Z0\nM2\n"
        try:
            prog = parse_string(text, load_machine(machine))
            run_program(prog, machine, planner=planner, link="none")
        except CncEmuError:
            pass  # a machine whose soft limits exclude the origin: the first run pays instead

    def _servo(self, params: dict[str, Any], capacity: int) -> Any:
        """`Controller.servo_factory`: the standby servo if it fits the run, else a new one."""
        from cnc_emu.link.servo import ServoProcess
        from cnc_emu.tui.standby import WarmServoProcess

        sb, self.standby = self.standby, None
        self.warm = sb is not None and sb.matches(params)
        if self.warm:
            return WarmServoProcess(params, capacity, sb)
        if sb is not None:
            sb.close()
        return ServoProcess(params, capacity)

    def _read(self) -> None:
        while True:
            try:
                msg = self.conn.recv()
            except (EOFError, OSError):
                self.inbox.put(m.Quit())
                return
            with self._cv:
                match msg:
                    case m.Run(_, _, chunks, done):  # the plan so far (more may follow)
                        self.pending = collections.deque(chunks or ())
                        self.plan_done = chunks is None or bool(done)
                        self.plan_error = ""
                    case m.Chunk(chunk):
                        self.pending.append(chunk)
                    case m.ChunksEnd():
                        self.plan_done = True
                    case m.PlanFailed(message):
                        self.plan_error, self.plan_done = message, True
                self._cv.notify_all()
            if not isinstance(msg, m.Chunk | m.ChunksEnd | m.PlanFailed):
                self.inbox.put(msg)

    def next_message(self) -> Any:
        """The next request or command (blocks)."""
        return self.inbox.get()

    def compare(self, program: Any, machine: str, planners: list[str], mapper: str, link: str):
        """The compare table and, per planner, its commanded feed over time (decimated for
        the picture, peaks kept), machining time and worst limit ratio."""
        from cnc_emu.controller import run_program
        from cnc_emu.telemetry.report import compare_table

        summaries = {}
        curves = {}
        for name in planners:
            prog = self.loaded if program is None else program
            res = run_program(prog, machine, planner=name, mapper=mapper, link=link)
            summaries[name] = res.summary
            t, v = decimate(res.setpoints.t, res.setpoints.feed, 800, peak=True)
            curves[name] = (t, v)
        return compare_table(summaries), curves, {n: _worst(s) for n, s in summaries.items()}

    def _command(self, msg: Any) -> None:
        ctl = self.ctl
        match msg:
            case m.Hold():
                ctl.feed_hold()
            case m.Resume():
                ctl.resume()
            case m.Override(ratio):
                ctl.set_feed_override(float(ratio))
            case m.Abort():
                self.pause_at = None
                self.frozen = False
                ctl.abort()
            case m.Release(next_pause):
                self.pause_at = next_pause
                self.frozen = False
            case m.Prewarm(machine, link, position):
                self.prewarm(machine, link, position)

    def _commands(self) -> None:
        """Apply every command that has arrived (never waits)."""
        while True:
            try:
                msg = self.inbox.get_nowait()
            except queue.Empty:
                return
            self._command(msg)

    def _chunks(self) -> Iterator[Any]:
        """The planned chunks the parent forwards from the planner process, as the controller
        asks for them: waits only if the planner is behind."""
        while True:
            with self._cv:
                while not self.pending and not self.plan_done:
                    self._cv.wait(0.1)
                if self.pending:
                    item = self.pending.popleft()
                elif self.plan_error:
                    raise errors.PlanningError(self.plan_error)
                else:
                    return
            yield item

    def run(
        self, program: Any, opts: dict[str, Any], chunks: list | None = None, done: bool = True
    ) -> None:
        """Run to the end, sending `Window` messages, then `RunEnded`.

        `chunks`: the plan so far from the parent's planner process (more follow as `Chunk`
        messages until `ChunksEnd` when not `done`); None: the controller plans itself."""
        from cnc_emu.controller import Controller

        lockstep = bool(opts["lockstep"])
        ctl = Controller(
            opts["machine"],
            opts["planner"],
            opts["mapper"],
            opts["link"],
            realtime=not lockstep,
        )
        ctl.servo_factory = self._servo
        self.warm = False
        ctl.load(self.loaded if program is None else program)
        self.ctl = ctl
        self.pause_at = opts.get("pause_at")
        feed = _Feed(ctl, opts["link"], lockstep)
        out = _Outbox(self.conn)
        try:
            if opts.get("override", 1.0) != 1.0:
                ctl.set_feed_override(opts["override"])
            if chunks is None:  # planned here, ahead of the motion by the planning thread
                ctl.start_horizon_s = min(ctl.start_horizon_s, FIRST_HORIZON_S)
                ctl.start()
            else:
                if not done:  # start from the plan there is: the planner keeps ahead
                    planned = sum(float(c.duration) for c in chunks)
                    ctl.start_horizon_s = min(ctl.start_horizon_s, planned)
                ctl.start(chunks=self._chunks())
            feed.begin()
            out.send(m.LinkUpdate(feed.link_status(force=True)))
            broken: set[str] = set()
            while (win := ctl.step_window(opts["window_ticks"])) is not None:
                self._commands()
                if win.limit_violations and ctl.limits is not None:
                    # the run-time verifier found a broken limit: say so once per kind
                    kinds = {k for k, n in ctl.limits.counts.items() if n}
                    if kinds - broken:
                        out.send(m.LimitsBroken(sorted(kinds - broken)))
                        broken |= kinds
                if not len(win.setpoints):
                    continue
                arrays = feed.arrays(win)
                out.send(m.Window(arrays, feed.link_status(force=ctl.finished)))
                t_end = float(arrays["t"][-1])
                if self.pause_at is not None and t_end >= self.pause_at:
                    out.send(m.Paused(t_end))
                    self.frozen = True
                    while self.frozen:
                        self._command(self.next_message())
                if lockstep and ctl.state is RunState.HELD:  # held: idle at the pace of time
                    time.sleep(len(win.setpoints) * ctl.machine.period)
            link = feed.link_status(force=True)
            result = ctl.result()
        finally:
            ctl.close()
            self.ctl = None
            out.close()
        message = f"{ctl.state.value}: {result.summary.machining_time_s:.3f} s"
        if result.fault is not None:
            message = str(result.fault.error())
        self.conn.send(m.RunEnded(ctl.state, result.summary, message, link, self.warm))


def _serve(conn: Any) -> None:
    """Entry point of the child process: serve requests until 'quit' or the pipe closes."""
    engine = _Engine(conn)
    import cnc_emu.controller  # noqa: F401  (warm up: the first request need not wait for it)
    import cnc_emu.link.master  # noqa: F401  (python-can and the drives: the first run's start)
    import cnc_emu.telemetry.metrics  # noqa: F401

    while True:
        msg = engine.next_message()
        try:
            match msg:
                case m.Quit():
                    if engine.standby is not None:
                        engine.standby.close()
                    return
                case m.Prewarm(machine, link, position):
                    engine.prewarm(machine, link, position)
                case m.Warm(machine, planner):
                    engine.warm_planning(machine, planner)
                case m.LoadPath(blob, _, planner):  # the Path the planner process built
                    engine.loaded = pickle.loads(blob)
                    from cnc_emu.planning import get_planner

                    get_planner(planner)  # import the plugin now (tfss imports scipy.signal)
                case m.Compare(program, machine, planners, mapper, link):
                    conn.send(m.Compared(engine.compare(program, machine, planners, mapper, link)))
                case m.Run(program, opts, chunks, done):
                    engine.run(program, opts, chunks, done)
                # live commands that arrive after a run ended are stale: ignore them
        except CncEmuError as exc:
            conn.send(m.Failed(type(exc).__name__, str(exc)))
        except Exception:  # report the crash to the UI instead of dying silently
            conn.send(m.Failed("CncEmuError", traceback.format_exc(limit=8)))


def _worst(summary: dict[str, Any]) -> tuple[float, float, str]:
    """(machining time [s], worst limit ratio, which limit) of a run summary."""
    ratios = {k: summary.get(f"axis_{k}_ratio") for k in ("velocity", "accel", "jerk")}
    known = {k: float(v) for k, v in ratios.items() if isinstance(v, int | float)}
    which = max(known, key=known.__getitem__) if known else ""
    t = float(summary.get("machining_time_s", float("nan")))
    return t, known.get(which, float("nan")), which


def _error(msg: m.Failed) -> CncEmuError:
    """The exception a `Failed` reply stands for (a GcodeError has lost its location)."""
    cls = getattr(errors, msg.error, CncEmuError)
    if not (isinstance(cls, type) and issubclass(cls, CncEmuError)) or cls is GcodeError:
        cls = CncEmuError
    return cls(msg.message)


def _serve_planner(conn: Any) -> None:
    """Entry point of the planner process: `Plan` requests, answered with `PathBuilt` (unless
    the request's key names the program planned last), then chunk by chunk with `Chunk` (a
    FeedProfile and the request's gen), then `Planned`. A newer request arriving between two
    chunks abandons the plan (`Cancelled`)."""
    import os

    from cnc_emu.config import load_machine
    from cnc_emu.controller import load_path
    from cnc_emu.planning import get_planner

    # The planner yields some CPU to the control loop and the UI (it only has to keep ahead),
    # but not much: it builds the Path too, and a loaded machine must not starve it (+10 under
    # a TUI itself at nice 10 left it 1/7 of the others' share: minutes for the first chunk).
    try:
        os.nice(PLANNER_NICE)
    except OSError:
        pass
    cached: tuple[Any, Any] = (None, None)  # (key, Path) of the last program planned
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return
        if isinstance(msg, m.Quit):
            return
        if not isinstance(msg, m.Plan):
            continue
        gen, program, machine, planner, key = (
            msg.gen,
            msg.program,
            msg.machine,
            msg.planner,
            msg.key,
        )
        try:
            mach = load_machine(machine)
            if key != cached[0]:  # another program (or machine): the one build of its Path,
                cached = (None, None)  # which the UI and the controller process take from here
                path = load_path(program, mach)
                conn.send(m.PathBuilt(gen, pickle.dumps(path, protocol=pickle.HIGHEST_PROTOCOL)))
                cached = (key, path)
            path = cached[1]
            t0 = time.perf_counter()
            for chunk in get_planner(planner).plan_iter(path, mach):
                conn.send(m.Chunk(chunk, gen))
                if conn.poll():
                    conn.send(m.Cancelled(gen))
                    break
            else:
                conn.send(m.Planned(gen, time.perf_counter() - t0))
        except CncEmuError as exc:
            conn.send(m.Failed(type(exc).__name__, str(exc), gen))
        except Exception:  # report the crash to the UI instead of dying silently
            conn.send(m.Failed("CncEmuError", traceback.format_exc(limit=8), gen))


class _Feed:
    """Turns controller windows into telemetry arrays: chord error, per-axis following error."""

    def __init__(self, ctl: Any, link_kind: str, lockstep: bool) -> None:
        self.ctl = ctl
        self.link_kind = link_kind
        self.lockstep = lockstep
        self._prev_xyz = np.zeros(3)
        self._t_end = 0.0
        self._stats_wall = 0.0
        self._link = LinkStatus(kind=link_kind)

    def begin(self) -> None:
        """Start of the run: the path start is the 'previous target' of the first period."""
        self._prev_xyz = np.asarray(self.ctl.path.segments[0].curve.start, dtype=float)

    def arrays(self, win: Any) -> dict[str, np.ndarray]:
        """Columns of one window (one row per period); the chord error is left to the parent,
        so that the control loop does no more between windows than it must."""
        sp = win.setpoints
        out = {name: getattr(sp, name) for name in _SP_FIELDS}
        out["line"] = np.asarray(win.line)
        out["override"] = np.full(len(sp), float(win.override))
        if win.actual is not None:
            targets = np.vstack([self._prev_xyz[None, :], sp.xyz[:-1]])
            out["act"] = win.actual
            out["follow"] = targets - win.actual
        self._prev_xyz = sp.xyz[-1].copy()
        self._t_end = float(sp.t[-1])
        return out

    def link_status(self, force: bool = False) -> LinkStatus:
        """Link statistics; in real time refreshed once a second (the p99 costs a sort)."""
        master = getattr(self.ctl, "_master", None)
        if master is None:
            return self._link
        now = time.perf_counter()
        if not (force or self.lockstep) and now - self._stats_wall < 1.0:
            return self._link
        self._stats_wall = now
        from cnc_emu.link.cia402 import decode_state

        st = master.stats
        words = master.statuswords
        drives = tuple(
            DriveStatus(axis=ax, node=node, state=decode_state(sw).name)
            for ax, node, sw in zip(("x", "y", "z"), master.nodes, words)
        )
        faults: list[str] = []
        fault = getattr(self.ctl, "fault", None)
        if fault is not None:
            faults.append(f"{getattr(fault.kind, 'name', fault.kind)}: {fault.message}")
        elif getattr(master, "fault_message", ""):
            faults.append(master.fault_message)
        self._link = LinkStatus(
            kind=self.link_kind,
            frames_sent=int(st.frames_sent),
            frames_lost=int(st.frames_lost),
            deadline_misses=int(st.deadline_misses),
            jitter_p99_us=None if self.lockstep else float(st.period_jitter_p99_us),
            frames_per_s=st.frames_sent / self._t_end if self._t_end > 0 else 0.0,
            drives=drives,
            faults=tuple(faults),
            **self._lateness(master),
        )
        return self._link

    def _lateness(self, master: Any) -> dict[str, Any]:
        lateness = getattr(master, "lateness", None)  # the servo process's master only
        if lateness is None:
            return {}
        late_us, late_tpdos, depth = lateness
        period_ms = self.ctl.machine.period * 1e3
        return {"sync_late_us": late_us, "late_tpdos": late_tpdos, "queue_ms": depth * period_ms}


class _Chords:
    """Parent side: exact chord error of each setpoint to the one before it, window by window."""

    def __init__(self, path: Any) -> None:
        self.path = path
        self._prev: Any = None

    def add(self, cols: dict[str, np.ndarray]) -> np.ndarray:
        from cnc_emu.interpolation.interpolator import Setpoints
        from cnc_emu.telemetry.metrics import chord_errors

        sp = Setpoints(*(cols[name] for name in _SP_FIELDS))
        if self._prev is None:
            chord = np.concatenate([[0.0], chord_errors(self.path, sp)])
        else:
            chord = chord_errors(self.path, Setpoints.concatenate([self._prev, sp]))
        self._prev = Setpoints(*(cols[name][-1:] for name in _SP_FIELDS))
        return chord


def _start_process(
    target: Callable[[Any], None], name: str, daemon: bool = True
) -> tuple[Any, Any]:
    """A spawned child running `target(conn)`, and the parent's end of its pipe.

    The controller process is not a daemon: real-time runs start a servo process from it,
    which a daemonic process may not. It ends by itself when its pipe closes (EOF)."""
    ctx = mp.get_context("spawn")
    parent, child = ctx.Pipe(duplex=True)
    proc = ctx.Process(target=target, args=(child,), name=name, daemon=daemon)
    # Textual replaces sys.stdout/stderr with objects without a file descriptor, which
    # multiprocessing would hand to its helper process: start with the real ones.
    saved = sys.stdout, sys.stderr
    try:
        sys.stdout = sys.__stdout__ or saved[0]
        sys.stderr = sys.__stderr__ or saved[1]
        proc.start()
    finally:
        sys.stdout, sys.stderr = saved
    child.close()
    return proc, parent


# =============================================================================== parent side
class Session:
    """Machine, planner, mapper and link choices, and the program they apply to.

    `plan`, `run` and `compare` block and are meant for worker threads (one at a time);
    `feed_hold`, `resume`, `set_feed_override` and `abort` may be called from the UI thread
    while `run` is in progress. `pause_at` (simulated seconds) freezes the run at the end of the
    window that reaches it until `release()` (for reproducible screenshots); `paused` is set
    while frozen.
    """

    def __init__(
        self,
        machine: str = "default",
        planner: str = "tfss",
        mapper: str = "exact",
        link: str = "virtual",
        lockstep: bool = False,
        tool_table: str | None = None,
        tool_table_units: str | None = None,
    ) -> None:
        from cnc_emu.config import load_machine, with_tool_table

        self.machine_name = machine
        self.machine = with_tool_table(load_machine(machine), tool_table, tool_table_units)
        self.planner = planner
        self.mapper = mapper
        self.link_kind = link
        self.lockstep = lockstep
        self.window_ticks = 50  # periods per controller window (50 ms at T = 1 ms)
        # called (from the run's thread) with the limit kinds a run breaks for the first time
        self.on_limits: Callable[[list[str]], None] | None = None
        self.path: Path | None = None
        self.program: Any = None
        self.pause_at: float | None = None
        self.paused = threading.Event()
        self._proc: Any = None
        self._conn: Any = None
        self._request = threading.Lock()  # one request (plan, run, compare) at a time
        self._send_lock = threading.Lock()
        self._spawn_lock = threading.Lock()
        self._running = False
        self.last_run_warm = False  # the last run took the drives a standby servo brought up
        # the planner process: plans stream from it chunk by chunk while the engine runs
        self._pproc: Any = None
        self._pconn: Any = None
        self._plan_request = threading.Lock()  # one plan stream at a time
        self._plan_lock = threading.Lock()  # chunks, key, done flag and forwarding
        self._plan_gen = 0
        self._plan_key: tuple | None = None  # (program, machine, planner) the chunks are of
        self._plan_chunks: list[Any] = []
        self._plan_done = False
        self._plan_error = ""
        self._forward = False  # a run is consuming the plan: forward new chunks to it
        self._path_of: tuple[Any, Any] = (None, None)  # (program, its Path)
        # (program, set when its Path has come from the planner process or will not come)
        self._path_pending: tuple[Any, threading.Event] = (None, threading.Event())
        self._engine_has: Any = None  # id() of the program whose Path the engine has
        self._engine_program: Any = None

    # ----------------------------------------------------------------- machine facts
    @property
    def chord_tolerance_mm(self) -> float:
        """δ of the machine, for the tolerance line."""
        return float(self.machine.chord_tolerance)

    @property
    def axis_names(self) -> tuple[str, ...]:
        """Programmable axes, lower case."""
        return tuple(a.lower() for a in self.machine.axis_names)

    def planner_choices(self) -> list[tuple[str, str]]:
        """(name, description) of every registered planner."""
        from cnc_emu.registry import PLANNER_GROUP, describe

        return [(p.name, p.description) for p in describe(PLANNER_GROUP)]

    def mapper_choices(self) -> list[tuple[str, str]]:
        """(name, description) of every registered mapper."""
        from cnc_emu.registry import MAPPER_GROUP, describe

        return [(p.name, p.description) for p in describe(MAPPER_GROUP)]

    # ----------------------------------------------------------------- the child process
    def warm_up(self) -> None:
        """Start the controller and planner processes now, so that they have imported
        everything by the time the first plan is asked for, and in real time have the controller
        process plan a tiny program once (`Warm`) while the program loads (does not block)."""
        self._ensure_engine()
        self._ensure_planner()
        if not self.lockstep:  # at launch, while the program loads: not when `s` is pressed
            self._send(m.Warm(self.machine_name, self.planner))

    def _ensure_planner(self) -> None:
        with self._spawn_lock:
            if self._pproc is None or not self._pproc.is_alive():
                self._pproc, self._pconn = _start_process(_serve_planner, "cnc-emu-planner")

    def _ensure_engine(self) -> None:
        with self._spawn_lock:
            if self._proc is None or not self._proc.is_alive():
                self._spawn()

    def _spawn(self) -> None:
        self._proc, self._conn = _start_process(_serve, "cnc-emu-controller", daemon=False)
        self._engine_has = None
        # if this Session is never closed, the pipe closes at exit: registered after
        # multiprocessing's own exit hook, this runs before it joins its non-daemonic children,
        # so the controller process sees EOF and ends instead of hanging the exit
        atexit.register(self._conn.close)

    def _send(self, msg: Any) -> None:
        with self._send_lock:
            self._conn.send(msg)

    def _recv(self) -> Any:
        try:
            msg = self._conn.recv()
        except (EOFError, OSError) as exc:
            self._proc = None
            raise CncEmuError("the controller process died") from exc
        if isinstance(msg, m.Failed):
            raise _error(msg)
        return msg

    def _ask(self, msg: Any, reply: type) -> Any:
        if self.program is None:
            raise CncEmuError("no valid program loaded")
        with self._request:
            self._ensure_engine()
            self._send(msg)
            while True:
                got = self._recv()
                if isinstance(got, reply):
                    return got

    def close(self) -> None:
        """Stop the controller and planner processes (safe to call twice)."""
        pproc, pconn = self._pproc, self._pconn
        self._pproc = None
        if pproc is not None:
            try:
                pconn.send(m.Quit())
            except (OSError, ValueError):
                pass
            pproc.join(timeout=2.0)
            if pproc.is_alive():
                pproc.terminate()
                pproc.join(timeout=1.0)
            pconn.close()
        proc, conn = self._proc, self._conn
        self._proc = None
        if proc is None:
            return
        try:
            self.abort()
            self._send(m.Quit())
        except (OSError, ValueError):
            pass
        proc.join(timeout=2.0)
        if proc.is_alive():
            proc.terminate()
            proc.join(timeout=1.0)
        conn.close()

    # ----------------------------------------------------------------- program
    def load(self, path: Path) -> LoadResult:
        """Read and validate `path`; a GcodeError becomes a located SourceError."""
        path = Path(path)
        try:
            text = path.read_text(encoding="utf-8", errors="replace")
        except OSError as exc:
            return LoadResult(path, [], SourceError(0, 0, f"cannot read {path}: {exc.strerror}"))
        lines = text.splitlines()
        self.path = path
        self.program = None
        try:
            from cnc_emu.gcode import parse_file

            program = parse_file(path, self.machine)
        except GcodeError as exc:
            return LoadResult(path, lines, SourceError(exc.line, exc.col, exc.message))
        except CncEmuError as exc:
            return LoadResult(path, lines, SourceError(0, 0, str(exc)))
        self.program = program
        return LoadResult(path, lines, None, program)

    def path_of(self, program: Any = None) -> Any:
        """The geometry Path of `program` (default: the loaded one), built once: by the planner
        process while it plans `program` (waited for), else here."""
        program = program or self.program
        pending, ready = self._path_pending
        if pending is program:
            ready.wait()
        prog, path = self._path_of
        if prog is not program:
            from cnc_emu.controller import load_path

            path = load_path(program, self.machine)
            self._path_of = (program, path)
        return path

    def _path_arrived(self, program: Any, blob: bytes) -> None:
        """The planner process built `program`'s Path: keep it, and hand it to the controller
        process now, so that a run starts without building or sending it."""
        self._path_of = (program, pickle.loads(blob))
        self._path_pending[1].set()
        if self._engine_has == id(program):
            return
        if not self._request.acquire(blocking=False):
            return  # a run or a compare holds the controller: the run sends the program
        try:
            self._ensure_engine()
            self._send(m.LoadPath(blob, self.machine_name, self.planner))
            self._engine_has = id(program)
            self._engine_program = program  # keeps id() unique while it is the engine's
        finally:
            self._request.release()

    def toolpath(self, program: Any = None) -> Any:
        """The loaded program's path sampled for the backplot (a `backplot.Toolpath`)."""
        from cnc_emu.tui.backplot import sample_path

        return sample_path(self.path_of(program))

    def plan(self) -> PlanView:
        """Plan the whole loaded program with the current planner (the feed-plot preview)."""
        return self.plan_stream().view()

    def plan_stream(self, on_chunk: Callable[[PlanGrowth], None] | None = None) -> PlanGrowth:
        """Plan the loaded program in the planner process, chunk by chunk (worker thread).

        `on_chunk(growth)` is called after each chunk. A run started meanwhile takes the chunks
        planned so far and then each new one as it comes, so motion starts from the first
        window. A newer `plan_stream` call abandons this one (CncEmuError "plan cancelled").
        """
        if self.program is None:
            raise CncEmuError("no valid program loaded")
        program, key = self.program, (id(self.program), self.machine_name, self.planner)
        with self._plan_lock:
            self._plan_gen += 1
            gen = self._plan_gen
        self._ensure_planner()
        if self._plan_request.locked():
            self._psend(m.Cancel())
        if self._path_of[0] is not program and self._path_pending[0] is not program:
            self._path_pending[1].set()  # an older program's waiters build it themselves
            self._path_pending = (program, threading.Event())
        try:
            return self._stream(program, key, gen, on_chunk)
        finally:
            if self._path_pending[0] is program:
                self._path_pending[1].set()  # no Path came (an error): path_of builds it

    def _stream(
        self, program: Any, key: tuple, gen: int, on_chunk: Callable[[PlanGrowth], None] | None
    ) -> PlanGrowth:
        growth: PlanGrowth | None = None
        with self._plan_request:
            with self._plan_lock:
                if gen != self._plan_gen:
                    raise CncEmuError("plan cancelled")
                self._plan_key, self._plan_chunks = key, []
                self._plan_done, self._plan_error = False, ""
            path_key = (id(program), self.machine_name)
            self._psend(m.Plan(gen, program, self.machine_name, self.planner, path_key))
            while True:
                try:
                    msg = self._pconn.recv()
                except (EOFError, OSError) as exc:
                    self._pproc = None
                    self._end_plan("the planner process died")
                    raise CncEmuError("the planner process died") from exc
                if msg.gen != gen:
                    continue  # the tail of an abandoned plan
                match msg:
                    case m.PathBuilt(_, blob):
                        self._path_arrived(program, blob)
                    case m.Chunk(chunk):
                        if growth is None:
                            growth = PlanGrowth(
                                self.planner, self.mapper, self.path_of(program).length
                            )
                        with self._plan_lock:
                            self._plan_chunks.append(chunk)
                            if self._forward:
                                self._send(m.Chunk(chunk))
                        growth.add(chunk)
                        if on_chunk is not None:
                            on_chunk(growth)
                    case m.Planned(_, seconds):
                        if growth is None:
                            growth = PlanGrowth(
                                self.planner, self.mapper, self.path_of(program).length
                            )
                        self._end_plan("")
                        growth.finish(seconds)
                        return growth
                    case m.Cancelled():
                        self._end_plan("plan cancelled")
                        raise CncEmuError("plan cancelled")
                    case m.Failed(_, message):
                        self._end_plan(message)
                        raise _error(msg)

    def _psend(self, msg: Any) -> None:
        try:
            self._pconn.send(msg)
        except (OSError, ValueError) as exc:
            raise CncEmuError("the planner process died") from exc

    def _end_plan(self, error: str) -> None:
        """The plan stream ended ('' or its error); a run consuming it is told so."""
        with self._plan_lock:
            self._plan_done, self._plan_error = True, error
            if self._forward:
                self._send(m.ChunksEnd() if not error else m.PlanFailed(error))

    @property
    def plan_complete(self) -> bool:
        """The plan of the loaded program with the current planner is complete."""
        with self._plan_lock:
            return self._plan_done and not self._plan_error and self._plan_key == self._key()

    def _key(self) -> tuple:
        return (id(self.program), self.machine_name, self.planner)

    def compare(self, planners: list[str] | None = None) -> tuple[Any, dict, dict]:
        """The `cnc-emu compare` table (default planners tfss, scd, cte), in lockstep; the
        feed of each over time; and each one's (machining time, worst limit ratio, limit)."""
        from cnc_emu.registry import PLANNER_GROUP, names

        known = names(PLANNER_GROUP)
        chosen = planners or [p for p in ("tfss", "scd", "cte") if p in known] or known
        prog = self._program_to_send()
        msg = m.Compare(prog, self.machine_name, chosen, self.mapper, self.link_kind)
        return self._ask(msg, m.Compared).result

    def run(self, ring: TelemetryRing, override: float = 1.0, program: Any = None) -> RunOutcome:
        """Run the loaded program (or `program`: an MDI block, a jog) to its end, pushing
        samples into `ring` (worker thread)."""
        manual = program is not None
        if program is None and self.program is None:
            raise CncEmuError("no valid program loaded")
        opts = {
            "machine": self.machine_name,
            "planner": self.planner,
            "mapper": self.mapper,
            "link": self.link_kind,
            "lockstep": self.lockstep,
            "override": override,
            "pause_at": self.pause_at,
            "window_ticks": self.window_ticks,
        }
        if manual:
            from cnc_emu.controller import load_path

            chords = _Chords(load_path(program, self.machine))
        else:
            chords = _Chords(self.path_of())
        with self._request:
            self._ensure_engine()
            try:
                with self._plan_lock:
                    if manual:  # a short program: the controller plans it itself
                        self._send(m.Run(program, opts))
                    elif (
                        self._plan_key == self._key()
                        and self._plan_chunks
                        and not (self._plan_done and self._plan_error)
                    ):
                        chunks, done = list(self._plan_chunks), self._plan_done
                        self._forward = not done
                        self._send(m.Run(self._program_to_send(), opts, chunks, done))
                    else:  # no plan streamed for this program and planner: the engine plans
                        self._send(m.Run(self._program_to_send(), opts))
                self._running = True
                while True:
                    msg = self._recv()
                    match msg:
                        case m.Window(arrays, link):
                            arrays["chord"] = chords.add(arrays)
                            ring.push_many(samples_from_arrays(arrays), link)
                        case m.LinkUpdate(status):
                            ring.set_link(status)
                        case m.LimitsBroken(kinds):
                            if self.on_limits is not None:
                                self.on_limits(list(kinds))
                        case m.Paused():
                            self.paused.set()
                        case m.RunEnded():
                            break
            finally:
                with self._plan_lock:
                    self._forward = False
                self._running = False
                self.paused.clear()
                self.pause_at = None
        self.last_run_warm = msg.warm
        ring.set_link(msg.link)
        from cnc_emu.telemetry.report import summary_table

        state = msg.state if msg.state.finished else RunState.DONE
        return RunOutcome(state, msg.summary, msg.message, summary_table(msg.summary, self.machine))

    def _program_to_send(self) -> Any:
        """None when the controller process already has the program's Path (`_path_arrived`)."""
        return None if self._engine_has == id(self.program) else self.program

    def prewarm(self, position: tuple[float, float, float]) -> None:
        """Real time on the virtual link: bring a servo process's drives up at `position` now,
        so that the next run starting there begins at once (see `cnc_emu.tui.standby`)."""
        if self.lockstep:
            return
        try:
            self._ensure_engine()
            self._send(m.Prewarm(self.machine_name, self.link_kind, tuple(position)))
        except (OSError, ValueError):
            pass  # the controller process is gone: the next request starts a new one

    # ----------------------------------------------------------------- live controls
    def _live(self, msg: Any) -> None:
        if self._running and self._proc is not None:
            self._send(msg)

    def feed_hold(self) -> None:
        """Decelerate to a stop along the path (jerk-limited ramp)."""
        self._live(m.Hold())

    def resume(self) -> None:
        """Continue after a feed hold."""
        self._live(m.Resume())

    def set_feed_override(self, ratio: float) -> None:
        """Feed override ratio, 0.1 to 1.5, by a smooth ramp (time-scaled; not re-planned)."""
        self._live(m.Override(float(ratio)))

    def abort(self) -> None:
        """Controlled stop along the path, then end the run; also releases a frozen run."""
        self.pause_at = None
        self._live(m.Abort())

    def release(self, next_pause: float | None = None) -> None:
        """Let a run frozen at `pause_at` continue (to freeze again at `next_pause`, if given)."""
        self.pause_at = next_pause
        self.paused.clear()
        self._live(m.Release(next_pause))


__all__ = ["LoadResult", "PlanView", "RunOutcome", "Session", "plan_view"]
