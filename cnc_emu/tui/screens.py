"""Modal screens: file picker, planner/mapper choice, run summary, planner comparison."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

from textual import on
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Vertical, VerticalScroll
from textual.screen import ModalScreen
from textual.widgets import DataTable, DirectoryTree, Input, Label, OptionList, Static
from textual.widgets.option_list import Option

GCODE_SUFFIXES = (".ngc", ".nc", ".gcode", ".tap", ".cnc", ".txt")


class GcodeTree(DirectoryTree):
    """A directory tree showing folders and G-code files only."""

    def filter_paths(self, paths: Iterable[Path]) -> Iterable[Path]:
        """Keep directories (not hidden) and files with a G-code suffix."""
        return [
            p
            for p in paths
            if not p.name.startswith(".")
            and (p.is_dir() or p.suffix.lower() in GCODE_SUFFIXES)
            and p.name != "__pycache__"
        ]


def picker_root(cwd: Path | None = None) -> Path:
    """`gcode_samples/` under the current directory if there is one, else the directory itself."""
    base = Path.cwd() if cwd is None else cwd
    samples = base / "gcode_samples"
    return samples if samples.is_dir() else base


class FilePicker(ModalScreen[Path | None]):
    """Pick a G-code file; Enter on a file opens it, Esc cancels, Backspace goes up."""

    BINDINGS = [
        Binding("escape", "dismiss_none", "Cancel"),
        Binding("backspace", "up", "Up"),
    ]

    def __init__(self, root: Path) -> None:
        super().__init__()
        self.root = root

    def compose(self) -> ComposeResult:
        with Vertical(id="picker", classes="modal"):
            yield Label(f"Open G-code — {self.root}", id="picker-title", classes="modal-title")
            yield GcodeTree(self.root, id="tree")
            yield Static("Enter: open  Backspace: parent folder  Esc: cancel", classes="hint")

    @on(DirectoryTree.FileSelected)
    def _picked(self, event: DirectoryTree.FileSelected) -> None:
        self.dismiss(Path(event.path))

    def action_dismiss_none(self) -> None:
        self.dismiss(None)

    def action_up(self) -> None:
        tree = self.query_one(GcodeTree)
        parent = Path(tree.path).resolve().parent
        tree.path = parent
        self.query_one("#picker-title", Label).update(f"Open G-code — {parent}")


class ChoiceScreen(ModalScreen[str | None]):
    """Choose one name from a list (planners, mappers), with a one-line description each."""

    BINDINGS = [Binding("escape", "dismiss_none", "Cancel")]

    def __init__(self, title: str, choices: list[tuple[str, str]], current: str) -> None:
        super().__init__()
        self.title_text = title
        self.choices = choices
        self.current = current

    def compose(self) -> ComposeResult:
        options = []
        for name, desc in self.choices:
            mark = "●" if name == self.current else " "
            options.append(Option(f"{mark} {name:<10} {desc}", id=name))
        with Vertical(classes="modal choice"):
            yield Label(self.title_text, classes="modal-title")
            yield OptionList(*options, id="choices")
            yield Static("Enter: choose  Esc: cancel", classes="hint")

    def on_mount(self) -> None:
        ol = self.query_one(OptionList)
        names = [n for n, _ in self.choices]
        if self.current in names:
            ol.highlighted = names.index(self.current)

    @on(OptionList.OptionSelected)
    def _chosen(self, event: OptionList.OptionSelected) -> None:
        self.dismiss(event.option.id)

    def action_dismiss_none(self) -> None:
        self.dismiss(None)


class TableScreen(ModalScreen[None]):
    """A titled table in a modal (run summary, planner comparison); any of Esc/Enter/q closes."""

    BINDINGS = [
        Binding("escape", "close", "Close"),
        Binding("enter", "close", "Close", show=False),
        Binding("q", "close", "Close", show=False),
    ]

    def __init__(
        self, title: str, columns: list[str], rows: list[list[str]], note: str = ""
    ) -> None:
        super().__init__()
        self.title_text = title
        self.columns = columns
        self.rows = rows
        self.note = note

    def compose(self) -> ComposeResult:
        with Vertical(classes="modal table-modal"):
            yield Label(self.title_text, classes="modal-title")
            yield DataTable(id="table", zebra_stripes=True, cursor_type="row")
            if self.note:
                yield Static(self.note, classes="hint")
            yield Static("Esc / Enter: close", classes="hint")

    def on_mount(self) -> None:
        table = self.query_one(DataTable)
        table.add_columns(*self.columns)
        for row in self.rows:
            table.add_row(*row)

    def action_close(self) -> None:
        self.dismiss(None)


class LineScreen(ModalScreen[int | None]):
    """Ask for the source line to run from; Enter runs, Esc cancels."""

    BINDINGS = [Binding("escape", "dismiss_none", "Cancel")]

    def __init__(self, default: int, last: int) -> None:
        super().__init__()
        self.default = max(1, default)
        self.last = last

    def compose(self) -> ComposeResult:
        with Vertical(classes="modal choice"):
            yield Label("Run from line", classes="modal-title")
            yield Input(str(self.default), type="integer", id="line")
            yield Static(
                f"line 1–{self.last}: the moves from there with that line's modal state, "
                "after a safe approach (up, across, down)   Enter: run  Esc: cancel",
                classes="hint",
            )

    @on(Input.Submitted)
    def _submitted(self, event: Input.Submitted) -> None:
        try:
            self.dismiss(int(event.value))
        except ValueError:
            self.app.bell()

    def action_dismiss_none(self) -> None:
        self.dismiss(None)


COMPARE_COLORS = ("green", "blue", "red", "magenta", "cyan", "yellow")


class CompareScreen(TableScreen):
    """The planners' feed profiles overlaid over time, each with its machining time and worst
    limit ratio in the legend, above the comparison table."""

    def __init__(
        self,
        title: str,
        columns: list[str],
        rows: list[list[str]],
        curves: dict[str, tuple[list[float], list[float]]],
        figures: dict[str, tuple[float, float, str]],
    ) -> None:
        super().__init__(title, columns, rows)
        self.curves = curves
        self.figures = figures

    def legend(self, name: str) -> str:
        """`tfss 2.748 s, worst 0.90 (accel)`."""
        t, ratio, which = self.figures[name]
        return f"{name} {t:.3f} s, worst {ratio:.2f} ({which})"

    def compose(self) -> ComposeResult:
        from textual_plotext import PlotextPlot

        with Vertical(classes="modal table-modal compare-modal"):
            yield Label(self.title_text, classes="modal-title")
            yield PlotextPlot(id="compare-plot")
            yield DataTable(id="table", zebra_stripes=True, cursor_type="row")
            yield Static("Esc / Enter: close", classes="hint")

    def on_mount(self) -> None:
        """Draw the curves (Textual runs TableScreen.on_mount as well: it fills the table)."""
        plt = self.query_one("#compare-plot").plt
        plt.title("feed [mm/s] vs t [s]")
        for i, (name, (t, v)) in enumerate(self.curves.items()):
            color = COMPARE_COLORS[i % len(COMPARE_COLORS)]
            plt.plot(t, v, label=self.legend(name), color=color, marker="braille")


class SummaryScreen(ModalScreen[None]):
    """The end-of-run summary: the same table `cnc-emu run` prints."""

    BINDINGS = [
        Binding("escape", "close", "Close"),
        Binding("enter", "close", "Close", show=False),
        Binding("s", "then('start')", "Run again"),
        Binding("c", "then('compare')", "Compare"),
    ]

    def __init__(self, title: str, renderable: Any) -> None:
        super().__init__()
        self.title_text = title
        self.renderable = renderable

    def compose(self) -> ComposeResult:
        with Vertical(classes="modal summary-modal"):
            yield Label(self.title_text, classes="modal-title")
            with VerticalScroll():
                yield Static(self.renderable, id="summary")
            yield Static("Esc / Enter: close   s: run again   c: compare planners", classes="hint")

    def action_close(self) -> None:
        self.dismiss(None)

    async def action_then(self, action: str) -> None:
        """Close, then run an app action (start again, compare)."""
        self.dismiss(None)
        await self.app.run_action(action)
