"""SVG snapshots at 100×30: idle, running (lockstep, frozen at a fixed simulated time), error;
the backplot at three zoom levels and in the iso view, MDI, jog, run from line, the compare
picture, and a terminal smaller than 80×24.

Regenerate with `pytest tests/tui --snapshot-update` after a deliberate change to the screen,
and look at the SVGs in tests/tui/__snapshots__/ before committing them. The screens use the
`constant` planner (the executable specification of the planner contract), so that work on the
real planners does not show up as a TUI regression.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from textual.pilot import Pilot
from textual.widgets._footer import FooterKey
from tui_helpers import SAMPLES, wait_until
from tui_helpers import planned as _planned

from cnc_emu.tui.app import CncEmuApp
from cnc_emu.tui.session import Session
from cnc_emu.tui.telemetry_ring import RunState

SIZE = (100, 30)
FREEZE_T = 0.3  # [s] simulated time of the running screenshot (before the drives fault at 0.44 s)


@pytest.fixture
def session() -> Iterator[Session]:
    """A fresh Session (its own controller process) per snapshot: a run that one snapshot froze
    mid-way must not decide what the next one shows (the shared Session of conftest did)."""
    sess = Session(machine="paper-star", link="virtual", lockstep=True)
    yield sess
    sess.close()


def _app(session: Session, program: Path) -> CncEmuApp:
    session.planner = "constant"
    return CncEmuApp(session, program, show_summary=False, close_session=False)


async def _ready(pilot: Pilot, app: CncEmuApp) -> None:
    """Planned, the backplot drawn, the footer laid out."""
    await wait_until(pilot, lambda: _planned(app) and app.toolpath is not None and app.drawn)
    await _footer(pilot, app)
    await pilot.pause(0.3)


async def _settle(pilot: Pilot, app: CncEmuApp) -> None:
    """A few refresh periods more: the frozen data has been drawn, and nothing changes."""
    await wait_until(pilot, lambda: app.ring.pushed > 0 and not app.ring.drain_pending())
    await wait_until(pilot, lambda: app.drawn)
    await _footer(pilot, app)
    await pilot.pause(3.0 / app.refresh_hz)


async def _footer(pilot: Pilot, app: CncEmuApp) -> None:
    """The footer composes its keys after mount: wait for them to be laid out."""
    await wait_until(pilot, lambda: any(k.region.area for k in app.query(FooterKey)))


def test_idle_screen(snap_compare, session: Session) -> None:
    app = _app(session, SAMPLES / "star.ngc")

    async def ready(pilot: Pilot) -> None:
        await _ready(pilot, app)

    assert snap_compare(app, terminal_size=SIZE, run_before=ready)


def test_running_screen(snap_compare, session: Session) -> None:
    app = _app(session, SAMPLES / "star.ngc")

    async def running(pilot: Pilot) -> None:
        await wait_until(pilot, lambda: _planned(app))
        app.session.pause_at = FREEZE_T
        await pilot.press("s")
        await wait_until(pilot, app.session.paused.is_set)
        await wait_until(
            pilot, lambda: app.last_sample is not None and app.last_sample.t >= FREEZE_T
        )
        await _settle(pilot, app)

    assert snap_compare(app, terminal_size=SIZE, run_before=running)


def test_error_screen(snap_compare, bad_program: Path, session: Session) -> None:
    app = _app(session, bad_program)

    async def error(pilot: Pilot) -> None:
        await wait_until(pilot, lambda: app.state is RunState.ERROR)
        await _footer(pilot, app)
        await pilot.pause(0.2)

    assert snap_compare(app, terminal_size=SIZE, run_before=error)


async def _frozen_run(pilot: Pilot, app: CncEmuApp) -> None:
    await _ready(pilot, app)
    app.session.pause_at = FREEZE_T
    await pilot.press("s")
    await wait_until(pilot, app.session.paused.is_set)
    await wait_until(pilot, lambda: app.last_sample is not None and app.last_sample.t >= FREEZE_T)
    await _settle(pilot, app)


@pytest.mark.parametrize(
    "keys", [(), ("z", "z"), ("Z",), ("v", "v", "v")], ids=["fit", "in", "out", "iso"]
)
def test_backplot_zoom_levels_and_iso(
    snap_compare, session: Session, keys: tuple[str, ...]
) -> None:
    """The running star at fit, zoomed in twice (×2.25), zoomed out (×0.67), and in iso."""
    app = _app(session, SAMPLES / "star.ngc")

    async def zoomed(pilot: Pilot) -> None:
        await _frozen_run(pilot, app)
        await pilot.press(*keys)
        await pilot.pause(0.3)

    assert snap_compare(app, terminal_size=SIZE, run_before=zoomed)


def test_small_terminal(snap_compare, session: Session) -> None:
    """70×20: no error plots, the program pane narrower; readable, no traceback."""
    app = _app(session, SAMPLES / "star.ngc")

    async def ready(pilot: Pilot) -> None:
        await _ready(pilot, app)

    assert snap_compare(app, terminal_size=(70, 20), run_before=ready)


def test_mdi_error(snap_compare, session: Session) -> None:
    """F5, a good block run, then a bad one: LinuxCNC's message, nothing moved."""
    app = _app(session, SAMPLES / "star.ngc")

    async def mdi(pilot: Pilot) -> None:
        await _ready(pilot, app)
        app.query_one("#mdi").cursor_blink = False  # a blinking cursor is not reproducible
        await pilot.press("f5", *"G0 X10 Y10", "enter")
        await wait_until(pilot, lambda: app.state is RunState.READY and app.outcome is not None)
        await pilot.press(*"G1 X20", "enter")
        await pilot.pause(0.3)
        app.clear_notifications()
        await pilot.pause(0.3)

    assert snap_compare(app, terminal_size=SIZE, run_before=mdi)


def test_jog(snap_compare, session: Session) -> None:
    """F3, 0.1 mm increments: X+ and Z+ jogs; the title shows the jog mode."""
    app = _app(session, SAMPLES / "star.ngc")

    async def jog(pilot: Pilot) -> None:
        await _ready(pilot, app)
        await pilot.press("f3", "i")
        for key in ("right", "pageup"):
            n = app.redraws
            await pilot.press(key)
            await wait_until(pilot, lambda n=n: not app.state.active and app.redraws > n)
        await pilot.pause(0.3)

    assert snap_compare(app, terminal_size=SIZE, run_before=jog)


def test_run_from_line_dialog(snap_compare, session: Session) -> None:
    app = _app(session, SAMPLES / "star.ngc")

    async def dialog(pilot: Pilot) -> None:
        await _ready(pilot, app)
        await pilot.press("g")
        await wait_until(pilot, lambda: bool(app.screen.query("#line")))
        app.screen.query_one("#line").cursor_blink = False  # reproducible
        await pilot.pause(0.3)

    assert snap_compare(app, terminal_size=SIZE, run_before=dialog)


def test_compare_picture(snap_compare, session: Session) -> None:
    """The planners' feed profiles overlaid (the real compare; the wall-clock planning time row
    is blanked, it differs from run to run, and so is the feed-fluctuation row: its 1e-7 values
    are arc-length round-off, which moves with every change of the arithmetic)."""
    from cnc_emu.tui.screens import CompareScreen

    session.planner = "constant"
    session.load(SAMPLES / "star.ngc")
    (cols, rows), curves, figures = session.compare()
    noisy = ("planning time", "max feed fluctuation")
    rows = [r if not r[0].startswith(noisy) else [r[0]] + ["–"] * (len(r) - 1) for r in rows]
    app = _app(session, SAMPLES / "star.ngc")

    async def picture(pilot: Pilot) -> None:
        await _ready(pilot, app)
        app.push_screen(CompareScreen("compare planners — star.ngc", cols, rows, curves, figures))
        await wait_until(pilot, lambda: bool(app.screen.query("#table")))
        await pilot.pause(0.5)

    assert snap_compare(app, terminal_size=(120, 40), run_before=picture)
