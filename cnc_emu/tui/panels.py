"""DRO, status panel and the three live plots."""

from __future__ import annotations

import io
import math
from dataclasses import dataclass

from rich.table import Table
from rich.text import Text
from textual.app import RenderResult
from textual.widgets import Static
from textual_plotext import PlotextPlot
from textual_plotext.plot import Plot

from cnc_emu.tui.telemetry_ring import History, LinkStatus, RunState, Sample, decimate


@dataclass(frozen=True, slots=True)
class DroView:
    """Everything the DRO shows, computed by the app from the newest sample and the plan."""

    sample: Sample | None
    override: float
    length_mm: float
    duration_s: float  # planned machining time at 100 %
    remaining_s: float
    planner: str
    mapper: str
    state: RunState


def _fmt_time(t: float) -> str:
    if not math.isfinite(t):
        return "--:--.-"
    m, s = divmod(max(0.0, t), 60.0)
    return f"{int(m):02d}:{s:04.1f}"


class Dro(Static):
    """Digital read-out: commanded and actual X Y Z, feed, override, progress, planner."""

    def show(self, view: DroView) -> None:
        """Redraw from `view`."""
        smp = view.sample
        tab = Table.grid(padding=(0, 1), expand=True)
        tab.add_column(justify="left", style="bold", no_wrap=True)
        tab.add_column(justify="right", no_wrap=True)
        tab.add_column(justify="right", no_wrap=True)
        tab.add_row("", Text("cmd", style="dim"), Text("act", style="dim"))
        for i, ax in enumerate("XYZ"):
            cmd = f"{smp.cmd[i]:9.3f}" if smp else "--"
            act = f"{smp.act[i]:9.3f}" if smp and smp.act is not None else "--"
            tab.add_row(ax, cmd, act)
        feed = f"{smp.feed:8.2f} mm/s" if smp else "--"
        tab.add_row("F", feed, f"{view.override * 100:3.0f} %")
        done = smp.s if smp else 0.0
        tab.add_row("S", f"{done:8.2f}", f"/ {view.length_mm:.2f} mm")
        elapsed = smp.t if smp else 0.0
        tab.add_row("T", _fmt_time(elapsed), f"left {_fmt_time(view.remaining_s)}")
        tab.add_row("", Text(f"{view.planner} / {view.mapper}", style="cyan"), "")
        self._table = tab
        self.update(tab, layout=False)  # a fixed-size pane: content, not structure

    def plain(self) -> str:
        """The read-out as plain text (for tests and logs)."""
        from rich.console import Console

        con = Console(width=max(20, self.content_size.width), record=True, file=io.StringIO())
        con.print(getattr(self, "_table", ""))
        return con.export_text()


SHORT_STATE = {
    "NOT_READY_TO_SWITCH_ON": "not ready",
    "SWITCH_ON_DISABLED": "switch-on disabled",
    "READY_TO_SWITCH_ON": "ready",
    "SWITCHED_ON": "switched on",
    "OPERATION_ENABLED": "op. enabled",
    "QUICK_STOP_ACTIVE": "quick stop",
    "FAULT_REACTION_ACTIVE": "fault reaction",
    "FAULT": "FAULT",
}


class StatusPanel(Static):
    """Run state, link statistics, each drive's CiA 402 state and any faults."""

    def show(self, state: RunState, link: LinkStatus, message: str = "") -> None:
        """Redraw the panel."""
        state_style = {
            RunState.ERROR: "bold red",
            RunState.FAULT: "bold red",
            RunState.ABORTED: "bold yellow",
            RunState.HOLDING: "bold yellow",
            RunState.HELD: "bold yellow",
            RunState.RUNNING: "bold green",
            RunState.DONE: "bold cyan",
        }.get(state, "bold")
        out = Text()
        out.append(f" {state.label.upper()} ", style=state_style + " reverse")
        jit = "--" if link.jitter_p99_us is None else f"{link.jitter_p99_us:.0f} µs"
        out.append(f"  link {link.kind}  ", style="bold")
        out.append(f"{link.frames_per_s:,.0f} frames/s  jitter p99 {jit}\n")
        out.append(
            f" frames sent {link.frames_sent:,}  lost {link.frames_lost}"
            f"  deadline misses {link.deadline_misses}"
        )
        if link.queue_ms is not None:  # real time: the servo process's lateness and queue
            late = "--" if link.sync_late_us is None else f"{link.sync_late_us:.0f} µs"
            out.append(
                f"  late SYNC {late}  late TPDOs {link.late_tpdos}  queue {link.queue_ms:.0f} ms"
            )
        out.append("\n")
        if link.drives:
            out.append(" 402:", style="dim")
            for d in link.drives:
                style = "bold red" if "FAULT" in d.state else ""
                if d.state == "OPERATION_ENABLED":
                    style = "green"
                out.append(f" {d.axis.upper()}#{d.node} ", style="bold")
                out.append(SHORT_STATE.get(d.state, d.state.lower()), style=style)
        elif link.kind == "none":
            out.append(" drives: none (setpoints only)", style="dim")
        else:
            out.append(" drives: start a run to bring them up", style="dim")
        out.append("\n")
        for f in link.faults:
            out.append(f" fault: {f}\n", style="bold red")
        if message:
            out.append(f" {message}", style="italic")
        if out == getattr(self, "_shown", None):
            return
        self._shown = out
        self.update(out, layout=False)  # a fixed-size pane: content, not structure


class LivePlot(PlotextPlot):
    """A plotext plot whose data the app replaces while it runs; built off the event loop.

    Each draw fills a new plotext figure (cheap: it only stores the data) and hands it to a
    thread, which builds the picture (plotext's cost: tens of milliseconds, hundreds under
    load) while the event loop goes on drawing the DRO. The widget shows the newest picture
    built; a repaint of the screen (a dialog closing, a layout elsewhere) builds nothing.
    """

    def __init__(self, *, id: str | None = None, classes: str | None = None) -> None:  # noqa: A002
        super().__init__(id=id, classes=classes)
        self._fig: Plot | None = None  # the newest figure drawn
        self._version = 0  # of the data drawn
        self._built: tuple[tuple, Text] | None = None  # (key, picture) of the newest build
        self._building: tuple | None = None  # key of the build in progress
        self.builds = 0  # pictures built (tests)

    @property
    def pending(self) -> bool:
        """A picture of newer data (or of another size) is still to be built (a hidden plot
        builds when it is shown)."""
        if self._fig is None or self.size.width <= 0 or self.size.height <= 0:
            return False
        return self._built is None or self._built[0] != self._key()

    def _key(self) -> tuple:
        return (self._version, self.size.width, self.size.height, self.app.theme)

    def render(self) -> RenderResult:
        """The newest picture built (a build of newer data is started if none is running)."""
        self._build_if_needed()
        return self._built[1] if self._built is not None else Text("")

    def on_resize(self) -> None:
        self._build_if_needed()

    def _build_if_needed(self) -> None:
        if not self.pending or self._building is not None or not self.is_mounted:
            return
        key, fig = self._key(), self._fig
        theme = self._get_plotext_theme_name(self.app.theme)
        self._building = key
        self.run_worker(lambda: self._build(fig, key, theme), thread=True, group=f"plot-{id(self)}")

    def _build(self, fig: Plot, key: tuple, theme: str) -> None:
        """Worker thread: plotext builds `fig` at the widget's size."""
        _, w, h, _ = key
        fig.plotsize(w, h)
        fig._set_size(w, h)  # as PlotextPlot.render does (textual-plotext issue 5)
        fig.theme(theme)
        text = Text.from_ansi(fig.build())
        try:
            self.app.call_from_thread(self._built_ready, key, text)
        except RuntimeError:
            pass  # the app has ended meanwhile

    def _built_ready(self, key: tuple, text: Text) -> None:
        self._building = None
        self._built = (key, text)
        self.builds += 1
        self.refresh()
        self._build_if_needed()  # data came meanwhile: its picture next

    def _axes(self, title: str) -> Plot:
        """A new figure with `title` (the next picture's)."""
        fig = Plot()
        fig.title(title)
        return fig

    def _show(self, fig: Plot) -> None:
        self._fig = fig
        self._version += 1
        self._build_if_needed()

    @property
    def _bins(self) -> int:
        return max(20, self.size.width - 6)


class FeedPlot(LivePlot):
    """Commanded feed against time, over the planned profile and the MTTP bound."""

    def draw_feed(
        self,
        hist: History,
        planned: tuple[list[float], list[float]] | None,
        bound: tuple[list[float], list[float]] | None,
        planned_fraction: float = 1.0,
    ) -> None:
        """Replace the data and refresh; while the plan grows the title shows how much of the
        path is planned."""
        title = "feed [mm/s] vs t [s]"
        if planned_fraction < 1.0:
            title += f" — planned {planned_fraction * 100:.0f} % of the path…"
        self.shown_title = title
        plt = self._axes(title)
        if bound is not None and bound[0]:
            bt, bv = decimate(bound[0], bound[1], self._bins, peak=True)
            plt.plot(bt, bv, label="MTTP bound", color="red", marker="braille")
        if planned is not None and planned[0]:
            pt, pv = decimate(planned[0], planned[1], self._bins, peak=True)
            plt.plot(pt, pv, label="planned", color="blue", marker="braille")
        if len(hist):
            t, v = decimate(hist.t, hist.feed, self._bins, peak=True)
            plt.plot(t, v, label="commanded", color="green", marker="braille")
        self._show(plt)


class ChordPlot(LivePlot):
    """Chord error against time with the tolerance line."""

    def draw_chord(self, hist: History, tolerance_mm: float) -> None:
        """Replace the data and refresh (µm)."""
        plt = self._axes("chord error [µm]")
        if len(hist):
            t, e = decimate(hist.t, hist.chord, self._bins, peak=True)
            plt.plot(t, [x * 1e3 for x in e], label="chord", color="green", marker="braille")
            plt.plot([t[0], t[-1]], [tolerance_mm * 1e3] * 2, label="tol", color="red")
        else:
            plt.plot([0, 1], [tolerance_mm * 1e3] * 2, label="tol", color="red")
        self._show(plt)


class FollowPlot(LivePlot):
    """Following error per axis against time."""

    def draw_following(self, hist: History, axes: tuple[str, ...] = ("x", "y", "z")) -> None:
        """Replace the data and refresh (µm)."""
        plt = self._axes("following error [µm]")
        cols = {ax: hist.column(f"f{ax}") for ax in ("x", "y", "z")}
        colors = {"x": "red", "y": "green", "z": "blue"}
        if len(hist):
            for ax in axes:
                t, e = decimate(hist.t, cols[ax], self._bins, peak=True)
                plt.plot(t, [x * 1e3 for x in e], label=ax, color=colors[ax], marker="braille")
        else:
            plt.plot([0, 1], [0, 0], color="gray")
        self._show(plt)
