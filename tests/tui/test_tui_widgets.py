"""Widget-level tests: ring buffer, decimation and the program pane (no controller needed)."""

from __future__ import annotations

import asyncio
import threading

import numpy as np
from textual.app import App, ComposeResult

from cnc_emu.tui.program_view import ProgramView, SourceError
from cnc_emu.tui.telemetry_ring import History, Sample, TelemetryRing, decimate


def _sample(k: int) -> Sample:
    return Sample(
        t=k * 1e-3,
        s=float(k),
        cmd=(k, 0.0, 0.0),
        act=None,
        feed=1.0,
        chord_error=0.0,
        following=(0.0, 0.0, 0.0),
        line=1,
        override=1.0,
    )


def test_ring_keeps_order_and_counts_drops_across_threads() -> None:
    ring = TelemetryRing(maxlen=1000)
    got: list[Sample] = []

    def producer() -> None:
        for k in range(0, 5000, 50):
            ring.push_many([_sample(k + i) for i in range(50)])

    th = threading.Thread(target=producer)
    th.start()
    while th.is_alive():
        got.extend(ring.drain()[0])
    th.join()
    got.extend(ring.drain()[0])
    ts = [s.s for s in got]
    assert ts == sorted(ts)
    assert len(got) + ring.dropped == 5000
    assert ring.pushed == 5000


def test_decimate_keeps_peaks_and_bounds_points() -> None:
    t = np.arange(10_000) * 1e-3
    y = np.zeros_like(t)
    y[4321] = -7.0  # a single-sample spike must survive decimation
    td, yd = decimate(t, y, 100, peak=True)
    assert len(td) <= 100
    assert min(yd) == -7.0
    assert t[4321] in td
    td2, _ = decimate(t, y, 100)
    assert td2[-1] == t[-1]  # without peak: the last point of each bin, so the end is kept
    assert decimate([0.0, 1.0], [2.0, 3.0], 100) == ([0.0, 1.0], [2.0, 3.0])


def test_history_columns() -> None:
    h = History()
    h.extend([_sample(k) for k in range(5)])
    assert len(h) == 5 and h.t[-1] == 4e-3
    h.clear()
    assert len(h) == 0


class _Pane(App[None]):
    def compose(self) -> ComposeResult:
        yield ProgramView(id="p")


def test_program_view_error_row_and_follow_current_line() -> None:
    async def go() -> None:
        app = _Pane()
        async with app.run_test(size=(40, 12)) as pilot:
            view = app.query_one(ProgramView)
            lines = [f"N{i} G1 X{i}" for i in range(1, 201)]
            view.set_source(lines, SourceError(150, 4, "bad word"))
            await pilot.pause()
            assert view.line_count == 200
            assert view.virtual_size.height == 201  # one message row
            top = int(view.scroll_offset.y)
            assert top <= 150 <= top + view.size.height  # the error row is in view
            rendered = "".join(seg.text for seg in view.render_line(150 - top))
            assert "   ^ bad word" in rendered  # under column 4 of the line
            view.set_source(lines)
            view.current_line = 180
            await pilot.pause()
            top = int(view.scroll_offset.y)
            assert top < 179 < top + view.size.height
            text = "".join(seg.text for seg in view.render_line(179 - top))
            assert text.strip().startswith("180 N180")

    asyncio.run(go())


def test_status_line_shows_the_servo_lateness_in_real_time_only() -> None:
    from cnc_emu.tui.panels import StatusPanel
    from cnc_emu.tui.telemetry_ring import LinkStatus, RunState

    shown: list = []
    panel = StatusPanel()
    panel.update = lambda content, layout=True: shown.append(content)  # type: ignore[method-assign]
    rt = LinkStatus(kind="serial-pty", queue_ms=100.0, sync_late_us=12.4, late_tpdos=3)
    panel.show(RunState.RUNNING, rt)
    panel.show(RunState.RUNNING, LinkStatus(kind="virtual"))  # lockstep: no servo queue
    assert "late SYNC 12 µs  late TPDOs 3  queue 100 ms" in str(shown[0])
    assert "late SYNC" not in str(shown[1])
