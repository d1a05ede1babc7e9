"""The program pane: G-code source with line numbers, the executing line and parse errors.

A line-API scroll view (one `render_line` per visible row), so a 20,000-block program costs no more
to show than a 20-line one. The error message is shown as an extra row under its line.
"""

from __future__ import annotations

import textwrap
from dataclasses import dataclass

from rich.segment import Segment
from rich.style import Style
from textual.geometry import Size
from textual.reactive import reactive
from textual.scroll_view import ScrollView
from textual.strip import Strip

from cnc_emu.tui.telemetry_ring import SourceError

__all__ = ["ProgramView", "SourceError"]


@dataclass(frozen=True, slots=True)
class _Row:
    line: int  # 1-based source line; 0 for an inserted message row
    text: str
    is_message: bool = False


class ProgramView(ScrollView, can_focus=True):
    """Source lines with a gutter; `current_line` is highlighted and kept in view."""

    COMPONENT_CLASSES = {
        "program--gutter",
        "program--current",
        "program--error",
        "program--message",
    }

    DEFAULT_CSS = """
    ProgramView > .program--gutter { color: $text-muted; }
    ProgramView > .program--current { background: $accent 40%; text-style: bold; }
    ProgramView > .program--error { background: $error 35%; }
    ProgramView > .program--message { color: $error; text-style: bold; }
    ProgramView { scrollbar-size-horizontal: 0; }
    """

    current_line: reactive[int] = reactive(0, always_update=True)

    def __init__(self, *, id: str | None = None, classes: str | None = None) -> None:  # noqa: A002
        super().__init__(id=id, classes=classes)
        self._rows: list[_Row] = []
        self._row_of_line: dict[int, int] = {}
        self._gutter = 4
        self._lines: list[str] = []
        self._wrap = 60
        self.error: SourceError | None = None

    @property
    def line_count(self) -> int:
        """Number of source lines shown."""
        return sum(1 for r in self._rows if not r.is_message)

    def set_source(self, lines: list[str], error: SourceError | None = None) -> None:
        """Show `lines` (without newlines); `error`, if any, gets message rows under its line."""
        self.error = error
        self._lines = lines
        self._wrap = self._wrap_width()
        self._build()
        self.scroll_to(0, 0, animate=False)
        self.current_line = error.line if error is not None else 0
        self.refresh()

    def _wrap_width(self) -> int:
        width = self.size.width or 60
        return max(16, width - len(str(len(self._lines))) - 3)

    def _build(self) -> None:
        lines, error = self._lines, self.error
        self._gutter = max(4, len(str(len(lines))))
        rows: list[_Row] = []
        notes: list[str] = []
        if error is not None:
            col = max(0, error.col - 1)
            head = " " * col + "^ " if error.col > 0 and col < self._wrap - 12 else ""
            notes = textwrap.wrap(
                head + error.message,
                self._wrap,
                subsequent_indent=" " * len(head),
                drop_whitespace=False,
            ) or [head]
        for n, text in enumerate(lines, start=1):
            rows.append(_Row(n, text.expandtabs(4)))
            if error is not None and n == error.line:
                rows.extend(_Row(0, note, is_message=True) for note in notes)
        if error is not None and not 1 <= error.line <= len(lines):
            rows.extend(_Row(0, note, is_message=True) for note in notes)
        self._rows = rows
        self._row_of_line = {r.line: i for i, r in enumerate(rows) if not r.is_message}
        width = self._gutter + 1 + max((len(r.text) for r in rows), default=0)
        self.virtual_size = Size(width, len(rows))

    def on_resize(self) -> None:
        """Re-wrap the error message to the new width."""
        if self.error is not None and self._wrap != self._wrap_width():
            self._wrap = self._wrap_width()
            self._build()
            self.refresh()

    def watch_current_line(self, line: int) -> None:
        """Keep the highlighted line in view, a third of the way down the pane."""
        self.refresh()
        # after the next refresh the virtual size of a just-loaded source is in effect
        self.call_after_refresh(self._follow, line)

    def _follow(self, line: int) -> None:
        row = self._row_of_line.get(line)
        if row is None or line != self.current_line:
            return
        if self.error is not None and line == self.error.line:
            row += 1  # keep the message row visible too
        height = max(1, self.size.height)
        top = int(self.scroll_offset.y)
        if not top + 1 <= row <= top + height - 2:
            self.scroll_to(y=max(0, row - height // 3), animate=False)

    def render_line(self, y: int) -> Strip:
        """One visible row: gutter, text, and the current/error styling."""
        scroll_x, scroll_y = self.scroll_offset
        index = y + int(scroll_y)
        width = self.size.width
        base = self.rich_style
        if index >= len(self._rows):
            return Strip.blank(width, base)
        row = self._rows[index]
        gutter_style = base + self.get_component_rich_style("program--gutter")
        if row.is_message:
            style = base + self.get_component_rich_style("program--message")
            gutter = Segment(" " * self._gutter + " ", gutter_style)
            text = Segment(row.text, style)
            line_style = style
        else:
            line_style = base
            if self.error is not None and row.line == self.error.line:
                line_style = base + self.get_component_rich_style("program--error")
            elif row.line == self.current_line:
                line_style = base + self.get_component_rich_style("program--current")
            gutter = Segment(f"{row.line:>{self._gutter}} ", gutter_style + _no_bg(line_style))
            text = Segment(row.text, line_style)
        full = self._gutter + 1 + max(len(row.text), width)
        strip = Strip([gutter, text]).extend_cell_length(full, line_style)
        return strip.crop(int(scroll_x), int(scroll_x) + width)


def _no_bg(style: Style) -> Style:
    """Only the background of `style` (so the gutter shares the line's highlight)."""
    return Style(bgcolor=style.bgcolor) if style.bgcolor is not None else Style()
