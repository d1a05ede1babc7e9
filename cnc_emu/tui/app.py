"""The cnc-emu Textual app: program pane, live plots, DRO, status and the footer controls.

The controller runs in a child process behind `Session` (the only module that touches it); a
thread worker waits on it and pushes its telemetry into a `TelemetryRing`, which a timer drains
12 times a second: the UI never blocks, and the display never delays the control loop.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
from textual import work
from textual.app import App, ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal, Vertical
from textual.reactive import reactive
from textual.widgets import Footer, Input, Static

from cnc_emu.errors import CncEmuError
from cnc_emu.tui.backplot import Backplot, Toolpath
from cnc_emu.tui.manual import (
    JOG_INCREMENTS,
    JOG_RATES,
    MdiState,
    approach_program,
    jog_program,
    jog_target,
    run_from_line,
)
from cnc_emu.tui.panels import ChordPlot, Dro, DroView, FeedPlot, FollowPlot, StatusPanel
from cnc_emu.tui.program_view import ProgramView
from cnc_emu.tui.screens import (
    ChoiceScreen,
    CompareScreen,
    FilePicker,
    LineScreen,
    SummaryScreen,
    picker_root,
)
from cnc_emu.tui.session import Session
from cnc_emu.tui.telemetry_ring import (
    History,
    LinkStatus,
    LoadResult,
    PlanGrowth,
    PlanView,
    RunOutcome,
    RunState,
    Sample,
    TelemetryRing,
)

OVERRIDE_MIN = 0.1
OVERRIDE_MAX = 1.5
OVERRIDE_STEP = 0.1
# [s] at least between two draws of a plot while data flows; the DRO and the status are drawn
# on every tick. One plotext plot at most is built per tick (the stalest), so that a frame never
# waits for all of them, and the tick that brings a run's first samples draws text only.
PLOT_PERIODS_S = {"backplot": 0.25, "feed": 0.5, "chord": 1.0, "follow": 1.0}


class CncEmuApp(App[int]):
    """Load a program, pick a planner and mapper, run it on the emulated machine and watch it."""

    CSS_PATH = "app.tcss"
    TITLE = "cnc-emu"
    ENABLE_COMMAND_PALETTE = False
    BINDINGS = [
        Binding("o", "open", "Open"),
        Binding("p", "choose_planner", "Planner"),
        Binding("m", "choose_mapper", "Mapper"),
        Binding("s", "start", "Start"),
        Binding("space", "hold", "Hold"),
        Binding("x", "stop", "Stop"),
        Binding("plus,equals_sign", "override(1)", "Feed+"),
        Binding("minus", "override(-1)", "Feed-"),
        Binding("c", "compare", "Compare"),
        Binding("g", "run_from_line", "From line"),
        Binding("v", "backplot('next_view')", "View"),
        Binding("z", "backplot('zoom(1)')", "Zoom+"),
        Binding("Z", "backplot('zoom(-1)')", "Zoom-", show=False),
        Binding("0", "backplot('fit')", "Fit", show=False),
        Binding("e", "backplot('color_by')", "Feed/chord", show=False),
        Binding("h", "backplot('pan(-1,0)')", "Pan", show=False),
        Binding("l", "backplot('pan(1,0)')", "Pan", show=False),
        Binding("k", "backplot('pan(0,1)')", "Pan", show=False),
        Binding("j", "backplot('pan(0,-1)')", "Pan", show=False),
        Binding("r", "rerun", "Re-run", show=False),
        Binding("f3", "jog_mode", "Jog"),
        Binding("f5", "mdi_mode", "MDI"),
        Binding("q", "quit", "Quit"),
        # manual (F3): arrows X and Y, Page Up / Page Down Z; i increment, comma/period rate
        Binding("left", "jog(0,-1)", "X-", show=False, priority=True),
        Binding("right", "jog(0,1)", "X+", show=False, priority=True),
        Binding("up", "jog(1,1)", "Y+", show=False, priority=True),
        Binding("down", "jog(1,-1)", "Y-", show=False, priority=True),
        Binding("pageup", "jog(2,1)", "Z+", show=False, priority=True),
        Binding("pagedown", "jog(2,-1)", "Z-", show=False, priority=True),
        Binding("i", "jog_increment", "Increment", show=False, priority=True),
        Binding("comma", "jog_rate(-1)", "Rate-", show=False, priority=True),
        Binding("full_stop", "jog_rate(1)", "Rate+", show=False, priority=True),
        Binding("t", "touch_off", "Touch off", show=False, priority=True),
    ]

    state: reactive[RunState] = reactive(RunState.EMPTY)
    mode: reactive[str] = reactive("auto")  # auto (programs), jog (F3) or mdi (F5)

    def __init__(
        self,
        session: Session,
        program: Path | None = None,
        *,
        refresh_hz: float = 12.0,
        show_summary: bool = True,
        close_session: bool = True,
    ) -> None:
        super().__init__()
        self.session = session
        self.close_session = close_session
        self.initial_program = program
        self.refresh_hz = refresh_hz
        self.show_summary = show_summary
        self.history = History()
        self.ring = TelemetryRing(link=LinkStatus(kind=session.link_kind))
        self.plan: PlanView | None = None
        self.loaded: LoadResult | None = None
        self.last_sample: Sample | None = None
        self.link = LinkStatus(kind=session.link_kind)
        self.outcome: RunOutcome | None = None
        self.override = 1.0
        self.message = ""
        self.redraws = 0  # plot refreshes, for tests and the refresh-rate check
        self._start_after_plan = False
        self._after_approach = False  # the run is the approach before the program (`s`)
        self._shown_link = self.link
        self.toolpath: Toolpath | None = None
        self._plotted_plan: tuple[float, bool] | None = None
        self.mdi = MdiState(session.machine)
        self.machine_pos: tuple[float, float, float] = (0.0, 0.0, 0.0)  # where motion ended
        self.manual = False  # the run in progress (or last) is an MDI block or a jog
        self.partial = False  # ... or the loaded program from a line on
        self._state_before_manual = RunState.EMPTY
        self.jog_increment: float | None = JOG_INCREMENTS[1]
        self.jog_rate = JOG_RATES[2]
        self.jog_axis = 0
        self._mdi_index = 0  # position in the MDI history while browsing with the arrows
        self._title = ""
        self._stale: set[str] = set()  # plots whose data changed since they were drawn
        self._drawn_at = dict.fromkeys(PLOT_PERIODS_S, -math.inf)

    # ----------------------------------------------------------------- layout
    def compose(self) -> ComposeResult:
        yield Static(id="titlebar")
        with Horizontal(id="main"):
            with Vertical(id="left"):
                yield ProgramView(id="program")
                yield Dro(id="dro")
                yield Input(placeholder="MDI: one block, Enter runs it", id="mdi")
            with Vertical(id="right"):
                with Horizontal(id="upper"):
                    yield Backplot(id="backplot")
                    yield FeedPlot(id="feed")
                with Horizontal(id="lower"):
                    yield ChordPlot(id="chord")
                    yield FollowPlot(id="follow")
                yield StatusPanel(id="status")
        yield Footer()

    def on_resize(self) -> None:
        """Below 80×24 the screen drops the error plots and narrows the program pane."""
        small = self.size.width < 80 or self.size.height < 24
        self.screen.set_class(small, "small")

    def on_mount(self) -> None:
        self.on_resize()
        self.query_one("#program").border_title = "program"
        self.query_one("#dro").border_title = "DRO"
        self.query_one("#status").border_title = "status"
        self.query_one("#backplot").border_title = "backplot"
        self.session.warm_up()
        self.session.prewarm(self.machine_pos)  # real time: the drives come up meanwhile
        self.session.on_limits = self._limits_broken
        self._redraw_all()
        self.set_interval(1.0 / self.refresh_hz, self._poll)
        if self.initial_program is not None:
            self.open_program(self.initial_program)
        else:
            self.message = "o: open a program"
            self._redraw_text()

    # ----------------------------------------------------------------- loading and planning
    def open_program(self, path: Path) -> None:
        """Load `path`: show its source, and its parse error if any; plan it if it is valid."""
        if self.state.active:
            self.notify("stop the run before opening another program", severity="warning")
            return
        result = self.session.load(Path(path))
        self.loaded = result
        self.plan = None
        self.toolpath = None
        self._plotted_plan = None
        self.last_sample = None
        self.history.clear()
        self.outcome = None
        self.ring = TelemetryRing(link=LinkStatus(kind=self.session.link_kind))
        self.link = self._shown_link = LinkStatus(kind=self.session.link_kind)
        self.query_one(ProgramView).set_source(result.lines, result.error)
        self.query_one(Backplot).set_path(None, self.session.machine.max_feed)
        if result.error is None:
            self._toolpath_worker(result.program)
        if result.error is not None:
            self.state = RunState.ERROR
            self.message = f"{result.error_text} — run refused"
        else:
            self.message = f"{len(result.lines)} lines"
            self.replan()
        self._redraw_all()

    def replan(self) -> None:
        """Plan the loaded program again with the current planner and mapper (in a worker)."""
        if self.loaded is None or self.loaded.error is not None:
            return
        self.state = RunState.PLANNING
        self.plan = None
        self._plotted_plan = None
        self.message = f"planning {self.loaded.path.name} with {self.session.planner}…"
        self._redraw_text()
        self._plan_worker()

    @work(thread=True, exclusive=True, group="toolpath")
    def _toolpath_worker(self, program: object) -> None:
        try:  # the Path the planner process builds (while it starts planning)
            path = self.session.toolpath(program)
        except CncEmuError:
            return  # the plan shows the error
        self.call_from_thread(self._toolpath_ready, program, path)

    def _toolpath_ready(self, program: object, toolpath: Toolpath) -> None:
        if self.loaded is None or self.loaded.program is not program:
            return  # another program was opened meanwhile
        self.toolpath = toolpath
        bp = self.query_one(Backplot)
        bp.set_path(toolpath, self.session.machine.max_feed)
        bp.tolerance_mm = self.session.chord_tolerance_mm
        if self.plan is not None:
            bp.set_plan(self.plan.grid_s, np.asarray(self.plan.planned_v), self.plan.planned_mm)

    def action_backplot(self, action: str) -> None:
        """Forward a view action (next_view, zoom(n), fit, pan(dx,dy)) to the backplot."""
        self.call_later(self.query_one(Backplot).run_action, action)

    @work(thread=True, exclusive=True, group="plan")
    def _plan_worker(self) -> None:
        def grew(growth: PlanGrowth) -> None:
            self.call_from_thread(self._plan_grew, growth.view())

        try:
            growth = self.session.plan_stream(grew)
        except CncEmuError as exc:
            if str(exc) != "plan cancelled":
                self.call_from_thread(self._plan_failed, str(exc))
            return
        self.call_from_thread(self._planned, growth.view())

    def _plan_grew(self, plan: PlanView) -> None:
        """One more chunk planned: the preview grows; the run may start from the first one."""
        if plan.planner != self.session.planner or plan.mapper != self.session.mapper:
            return  # a newer choice is being planned
        self.plan = plan
        first = self.state is RunState.PLANNING
        if first:
            self.state = RunState.READY
        if not self.state.active:
            self.message = f"planning {plan.fraction * 100:.0f} % — s: start now"
        self._stale |= {"feed", "backplot"}
        if first:
            self._redraw_all()
        if self._start_after_plan:
            self._start_after_plan = False
            self.action_start()

    def _planned(self, plan: PlanView) -> None:
        if plan.planner != self.session.planner or plan.mapper != self.session.mapper:
            return  # a newer choice is being planned
        self.plan = plan
        if self.state is RunState.PLANNING:
            self.state = RunState.READY
        if not self.state.active:
            self.message = (
                f"{plan.planner}: {plan.length_mm:.2f} mm in {plan.duration_s:.3f} s — s: start"
            )
        self._redraw_all()
        if self._start_after_plan:
            self._start_after_plan = False
            self.action_start()

    def _plan_failed(self, text: str) -> None:
        self.state = RunState.ERROR
        self.message = f"planning failed: {text}"
        self._start_after_plan = False
        self._redraw_all()

    # ----------------------------------------------------------------- running
    def action_start(self) -> None:
        """Cycle start; after a run, start the same program again (re-planned if needed)."""
        if self.state.active:
            if self.state in (RunState.HOLDING, RunState.HELD):
                self.action_hold()
            return
        if self.loaded is None:
            self.action_open()
            return
        if self.state is RunState.ERROR:
            self.notify("the program has errors: the run is refused", severity="error")
            self.bell()
            return
        if self.state is RunState.PLANNING or self.plan is None:
            self._start_after_plan = True
            if self.state is not RunState.PLANNING:
                self.replan()
            return
        approach = approach_program(self.loaded.program, self.machine_pos, self.session.machine)
        if approach is not None:  # the machine stands elsewhere: there first, then the program
            self._after_approach = True
            self._begin_run(approach, "approach to the program start")
            self.session.prewarm(approach.motions[-1].end)  # the program's drives, meanwhile
            return
        self._begin_run(None)

    def _begin_run(self, program: object, what: str = "", manual: bool = True) -> None:
        """Start a run of the loaded program (None), of a manual one (MDI block, jog) or of a
        part of the loaded one (run from line: `manual` False)."""
        self.manual = program is not None and manual
        self.partial = program is not None and not manual
        self._manual_what = what
        if self.manual:
            self._state_before_manual = self.state
        self.history.clear()
        self.last_sample = None
        self.outcome = None
        self.ring = TelemetryRing(link=LinkStatus(kind=self.session.link_kind))
        self.state = RunState.RUNNING
        self.message = f"{what or 'starting'}: bringing the drives up…"
        self._run_worker(self.ring, program)
        self._redraw_text()  # the plots follow tick by tick: the key press costs no plot build
        self._stale |= set(PLOT_PERIODS_S)

    def action_run_from_line(self) -> None:
        """Ask for a line, then run the program from it (see `run_from_line`)."""
        if self.state.active or self.loaded is None or self.loaded.error is not None:
            self.notify("load a valid program (and stop any run) first", severity="warning")
            return
        view = self.query_one(ProgramView)

        def chosen(line: int | None) -> None:
            if line is not None:
                self.run_from_line(line)

        self.push_screen(LineScreen(view.current_line or 1, len(self.loaded.lines)), chosen)

    def run_from_line(self, line: int) -> None:
        """Run the loaded program from source line `line` with the modal state it has there,
        after a safe approach from where the machine is."""
        if self.state.active or self.loaded is None or self.loaded.program is None:
            return
        try:
            prog = run_from_line(self.loaded.program, line, self.machine_pos, self.session.machine)
        except CncEmuError as exc:
            self.message = f"run from line {line}: {exc}"
            self.bell()
            self._redraw_text()
            return
        self._begin_run(prog, f"run from line {line}", manual=False)

    # ----------------------------------------------------------------- MDI (F5) and jog (F3)
    def action_mdi_mode(self) -> None:
        """MDI: the command line below the DRO takes one block; F5 again leaves."""
        self.mode = "auto" if self.mode == "mdi" else "mdi"

    def action_jog_mode(self) -> None:
        """Manual: the arrows jog X and Y, Page Up / Page Down Z; F3 again leaves."""
        self.mode = "auto" if self.mode == "jog" else "jog"

    def watch_mode(self, mode: str) -> None:
        mdi = self.query_one("#mdi", Input)
        mdi.display = mode == "mdi"
        if mode == "mdi":
            self._mdi_index = len(self.mdi.history)
            mdi.focus()
        elif self.focused is mdi:
            self.set_focus(None)
        self._redraw_text()

    def check_action(self, action: str, parameters: tuple[object, ...]) -> bool | None:
        """Arrows and Page Up/Down jog only in manual mode (else they scroll, or browse the
        MDI history); i, comma, period and t only there too."""
        if action in ("jog", "jog_increment", "jog_rate", "touch_off"):
            return self.mode == "jog"
        return True

    def on_key(self, event: object) -> None:
        """MDI history: up and down in the command line."""
        key = getattr(event, "key", "")
        mdi = self.query_one("#mdi", Input)
        if self.mode != "mdi" or self.focused is not mdi or key not in ("up", "down"):
            return
        hist = self.mdi.history
        if not hist:
            return
        step = -1 if key == "up" else 1
        self._mdi_index = min(len(hist), max(0, self._mdi_index + step))
        mdi.value = hist[self._mdi_index] if self._mdi_index < len(hist) else ""
        mdi.cursor_position = len(mdi.value)
        event.stop()  # type: ignore[attr-defined]

    def on_input_submitted(self, event: Input.Submitted) -> None:
        """Run the MDI block (refused during a run; an error shows and moves nothing)."""
        if event.input.id != "mdi":
            return
        self.run_mdi(event.value)

    def run_mdi(self, text: str) -> None:
        """One block through the interpreter with the current modal state, then planned and
        run from where the machine is."""
        mdi = self.query_one("#mdi", Input)
        if self.state.active:
            self.message = "MDI refused: a run is in progress"
            self.notify(self.message, severity="warning")
            self.bell()
            self._redraw_text()
            return
        res = self.mdi.execute(text, self.machine_pos)
        self._mdi_index = len(self.mdi.history)
        if res.error:
            self.message = f"MDI:{res.line}:{res.col}: {res.error}"
            mdi.add_class("error")
            self.notify(self.message, severity="error")
            self.bell()
            self._redraw_text()
            return
        mdi.remove_class("error")
        mdi.value = ""
        if res.program is None:
            self.message = f"MDI ok: {text.strip()}"
            self._redraw_text()
            return
        self._begin_run(res.program, f"MDI {text.strip()}")

    def action_jog(self, axis: int, direction: int) -> None:
        """Jog `axis` by the increment (or continuously to the soft limit: press again, or
        Space, to stop). Ignored while a program runs."""
        if self.state.active:
            if self.manual and self.jog_increment is None:
                self.action_stop()  # a continuous jog: any jog key stops it
            elif not self.manual:
                self.message = "jog ignored: a program is running"
                self._redraw_text()
            return
        self.jog_axis = axis
        m = self.session.machine
        target = jog_target(m, self.machine_pos, axis, direction, self.jog_increment)
        prog = jog_program(m, self.machine_pos, target, self.jog_rate)
        if prog is None:
            self.message = f"jog {'XYZ'[axis]}: at the soft limit"
            self.bell()
            self._redraw_text()
            return
        step = "continuous" if self.jog_increment is None else f"{self.jog_increment:g} mm"
        self._begin_run(prog, f"jog {'XYZ'[axis]}{'+' if direction > 0 else '-'} {step}")

    def action_jog_increment(self) -> None:
        """Next jog increment: continuous, 1, 0.1, 0.01 mm."""
        i = JOG_INCREMENTS.index(self.jog_increment)
        self.jog_increment = JOG_INCREMENTS[(i + 1) % len(JOG_INCREMENTS)]
        self._redraw_text()

    def action_jog_rate(self, steps: int) -> None:
        """Jog rate down or up through the preset rates."""
        i = JOG_RATES.index(self.jog_rate)
        self.jog_rate = JOG_RATES[min(len(JOG_RATES) - 1, max(0, i + steps))]
        self._redraw_text()

    def action_touch_off(self) -> None:
        """Touch off the last jogged axis: its work coordinate here becomes 0 (G10 L20 P1)."""
        if self.state.active:
            return
        ax = "XYZ"[self.jog_axis]
        res = self.mdi.execute(f"G10 L20 P1 {ax}0", self.machine_pos)
        self.message = res.error or f"touch-off: G54 {ax} = {self.mdi.g54[self.jog_axis]:.3f}"
        self._redraw_text()

    def action_rerun(self) -> None:
        """Reload the file from disk and run it again."""
        if self.state.active or self.loaded is None:
            return
        self.open_program(self.loaded.path)
        if self.state is not RunState.ERROR:
            self._start_after_plan = True

    @work(thread=True, exclusive=True, group="run")
    def _run_worker(self, ring: TelemetryRing, program: object = None) -> None:
        try:
            outcome = self.session.run(ring, override=self.override, program=program)
        except CncEmuError as exc:
            outcome = RunOutcome(state=RunState.FAULT, summary=None, message=str(exc))
        self.call_from_thread(self._run_finished, outcome)

    def _limits_broken(self, kinds: list[str]) -> None:
        """The run-time verifier found setpoints over a machine limit (from the run's thread)."""
        text = f"limit broken: {', '.join(kinds)} (counts in the run summary)"
        self.call_from_thread(self.notify, text, severity="warning", timeout=8)

    def _run_finished(self, outcome: RunOutcome) -> None:
        self._poll()
        after_approach, self._after_approach = self._after_approach, False
        if after_approach and outcome.state is RunState.DONE:
            self.state = self._state_before_manual
            self.manual = False
            self.action_start()  # at the program start now: the program itself
            return
        self.session.prewarm(self.machine_pos)  # the next run starts where this one ended
        self.outcome = outcome
        self.state = outcome.state
        self.message = outcome.message
        if self.manual:
            if outcome.state in (RunState.DONE, RunState.ABORTED):
                self.state = self._state_before_manual
            self.message = f"{self._manual_what}: {outcome.message}"
        self._redraw_all()
        if outcome.summary and self.show_summary and not self.manual:
            self.push_screen(SummaryScreen(f"run summary — {outcome.state.label}", outcome.table))

    def action_hold(self) -> None:
        """Feed hold (decelerate along the path) or resume; Space stops a continuous jog."""
        if self.manual and self.jog_increment is None and self.state is RunState.RUNNING:
            self.action_stop()
            return
        if self.state is RunState.RUNNING:
            self.session.feed_hold()
            self.state = RunState.HOLDING
        elif self.state in (RunState.HOLDING, RunState.HELD):
            self.session.resume()
            self.state = RunState.RUNNING
        self._redraw_text()

    def action_stop(self) -> None:
        """Controlled stop along the path, then end the run."""
        if self.state.active and self.state is not RunState.STOPPING:
            self.session.abort()
            self.state = RunState.STOPPING
            self._redraw_text()

    def action_override(self, steps: int) -> None:
        """Feed override in 10 % steps between 10 % and 150 %."""
        new = round(min(OVERRIDE_MAX, max(OVERRIDE_MIN, self.override + steps * OVERRIDE_STEP)), 2)
        if new != self.override:
            self.override = new
            self.session.set_feed_override(new)
        self._redraw_text()

    # ----------------------------------------------------------------- choices
    def action_open(self) -> None:
        """File picker rooted at gcode_samples/ (or the current directory)."""
        if self.state.active:
            self.notify("stop the run first", severity="warning")
            return

        def picked(path: Path | None) -> None:
            if path is not None:
                self.open_program(path)

        self.push_screen(FilePicker(picker_root()), picked)

    def action_choose_planner(self) -> None:
        """Pick a planner from the registry; the loaded program is re-planned."""
        self._choose("planner", self.session.planner_choices(), self.session.planner)

    def action_choose_mapper(self) -> None:
        """Pick a parameter mapper from the registry; the loaded program is re-planned."""
        self._choose("mapper", self.session.mapper_choices(), self.session.mapper)

    def _choose(self, what: str, choices: list[tuple[str, str]], current: str) -> None:
        if self.state.active:
            self.notify(f"stop the run before changing the {what}", severity="warning")
            return

        def chosen(name: str | None) -> None:
            if name is None or name == current:
                return
            self.select(what, name)

        self.push_screen(ChoiceScreen(f"Choose {what}", choices, current), chosen)

    def select(self, what: str, name: str) -> None:
        """Set the planner or mapper by name and re-plan."""
        if what == "planner":
            self.session.planner = name
        else:
            self.session.mapper = name
        self.replan()
        self._redraw_all()

    def action_compare(self) -> None:
        """Compare every registered planner on the loaded program (in a worker)."""
        if self.loaded is None or self.loaded.error is not None or self.state.active:
            self.notify("load a valid program (and stop any run) to compare", severity="warning")
            return
        self.message = "comparing planners…"
        self._redraw_text()
        self._compare_worker()

    @work(thread=True, exclusive=True, group="compare")
    def _compare_worker(self) -> None:
        try:
            table = self.session.compare()
        except CncEmuError as exc:
            self.call_from_thread(self.notify, f"compare failed: {exc}", severity="error")
            return
        self.call_from_thread(self._show_compare, table)

    def _show_compare(self, result: tuple) -> None:
        self.message = ""
        self._redraw_text()
        (cols, rows), curves, figures = result
        sess = self.session
        name = self.loaded.path.name if self.loaded else ""
        title = f"compare planners — {name} on {sess.machine_name} (mapper {sess.mapper}, lockstep)"
        self.push_screen(CompareScreen(title, cols, rows, curves, figures))

    # ----------------------------------------------------------------- refresh
    def _poll(self) -> None:
        samples, link = self.ring.drain()
        self.link = link
        first = False
        if samples:
            first = not len(self.history)
            if first:
                self.message = ""
            self.history.extend(samples)
            self.last_sample = samples[-1]
            self.machine_pos = samples[-1].cmd
            if not self.manual:
                self.query_one(ProgramView).current_line = samples[-1].line
            if self.state is RunState.HOLDING and samples[-1].feed <= 1e-9:
                self.state = RunState.HELD
            self._stale |= set(PLOT_PERIODS_S)
        if samples or self.state.active or link != self._shown_link:
            self._redraw_text()
        self._shown_link = link
        if not first:  # the first samples of a run: the DRO goes out alone in this frame
            self._draw_due(time.monotonic())

    @property
    def drawn(self) -> bool:
        """Every plot shows the data there is (none waits for its turn or its build)."""
        plots = (FeedPlot, ChordPlot, FollowPlot)
        return not self._stale and not any(self.query_one(p).pending for p in plots)

    def _draw_due(self, now: float) -> None:
        """Draw the backplot and at most one plotext plot, of those stale and due."""
        drew = False
        if (
            "backplot" in self._stale
            and now - self._drawn_at["backplot"] >= PLOT_PERIODS_S["backplot"]
        ):
            self._redraw_backplot()
            drew = True
        due = [
            p
            for p in ("feed", "chord", "follow")
            if p in self._stale and now - self._drawn_at[p] >= PLOT_PERIODS_S[p]
        ]
        if due:
            self._draw_plot(min(due, key=self._drawn_at.__getitem__))
            drew = True
        self.redraws += drew

    def _mode_text(self) -> str:
        if self.mode == "mdi":
            return " │ MDI"
        if self.mode == "jog":
            step = "cont." if self.jog_increment is None else f"{self.jog_increment:g} mm"
            return f" │ JOG {step} @ {self.jog_rate:g} mm/s"
        return ""

    def _redraw_text(self) -> None:
        sess = self.session
        name = self.loaded.path.name if self.loaded else "(no program)"
        clock = "lockstep" if sess.lockstep else "real time"
        title = (
            f" cnc-emu │ {name} │ machine {sess.machine_name} │ {sess.planner}/{sess.mapper}"
            f" │ link {sess.link_kind} ({clock}) │ {self.state.label}{self._mode_text()}"
        )
        if title != self._title:
            self._title = title
            self.query_one("#titlebar", Static).update(title, layout=False)
        plan = self.plan
        smp = self.last_sample
        remaining = float("nan")
        if plan is not None:
            s_done = smp.s if smp is not None else 0.0
            remaining = plan.remaining_s(s_done) / max(self.override, 1e-9)
        self.query_one(Dro).show(
            DroView(
                sample=smp,
                override=self.override,
                length_mm=plan.length_mm if plan else 0.0,
                duration_s=plan.duration_s if plan else 0.0,
                remaining_s=remaining,
                planner=sess.planner,
                mapper=sess.mapper,
                state=self.state,
            )
        )
        self.query_one(StatusPanel).show(self.state, self.link, self.message)

    def _redraw_all(self) -> None:
        """Text and every plot now (a program loaded, a plan complete, a run ended)."""
        self._redraw_text()
        self._redraw_backplot()
        for plot in ("feed", "chord", "follow"):
            self._draw_plot(plot)
        self.redraws += 1

    def _draw_plot(self, which: str) -> None:
        """Rebuild one plotext plot ("feed", "chord" or "follow") from the history and plan."""
        self._stale.discard(which)
        self._drawn_at[which] = time.monotonic()
        if which == "feed":
            plan = self.plan
            planned = (plan.planned_t, plan.planned_v) if plan else None
            bound = (plan.bound_t, plan.bound_v) if plan and plan.bound_t else None
            frac = plan.fraction if plan is not None else 1.0
            self.query_one(FeedPlot).draw_feed(self.history, planned, bound, frac)
        elif which == "chord":
            self.query_one(ChordPlot).draw_chord(self.history, self.session.chord_tolerance_mm)
        else:
            self.query_one(FollowPlot).draw_following(self.history, self.session.axis_names)

    def _redraw_backplot(self) -> None:
        self._stale.discard("backplot")
        self._drawn_at["backplot"] = time.monotonic()
        bp = self.query_one(Backplot)
        plan = self.plan
        if plan is not None and (plan.planned_mm, plan.complete) != self._plotted_plan:
            self._plotted_plan = (plan.planned_mm, plan.complete)
            bp.set_plan(plan.grid_s, np.asarray(plan.planned_v), plan.planned_mm)
        tp = self.toolpath
        if len(self.history):
            seg = -1
            if tp is not None and not self.manual and not self.partial:
                s_now = float(self.history.column("s")[-1])
                i = np.searchsorted(tp.s, s_now, side="right") - 1
                seg = int(tp.seg[int(np.clip(i, 0, len(tp.seg) - 1))])
            bp.set_run(self.history.xyz, self.history.feed, seg, self.history.chord)
        else:
            bp.clear_run()
            bp.set_tool(np.asarray(self.machine_pos))

    def on_unmount(self) -> None:
        """Never leave a worker behind: stop any run, then (if owned) the controller process."""
        if self.close_session:
            self.session.close()
        else:
            self.session.abort()

    def action_quit(self) -> None:  # type: ignore[override]
        """Abort any run, then leave."""
        if self.state.active:
            self.session.abort()
        self.exit(0)
