"""SVG snapshots at 100×30: idle, running (lockstep, frozen at a fixed simulated time), error.

Regenerate with `pytest tests/tui --snapshot-update` after a deliberate change to the screen,
and look at the SVGs in tests/tui/__snapshots__/ before committing them. The screens use the
`constant` planner (the executable specification of the planner contract), so that work on the
real planners does not show up as a TUI regression.
"""

from __future__ import annotations

from pathlib import Path

from textual.pilot import Pilot
from textual.widgets._footer import FooterKey
from tui_helpers import SAMPLES, wait_until
from tui_helpers import planned as _planned

from cnc_emu.tui.app import CncEmuApp
from cnc_emu.tui.session import Session
from cnc_emu.tui.telemetry_ring import RunState

SIZE = (100, 30)
FREEZE_T = 0.4  # [s] simulated time of the running screenshot (before the drives fault)


def _app(session: Session, program: Path) -> CncEmuApp:
    session.planner = "constant"
    return CncEmuApp(session, program, show_summary=False, close_session=False)


async def _settle(pilot: Pilot, app: CncEmuApp) -> None:
    """A few refresh periods more: the frozen data has been drawn, and nothing changes."""
    await wait_until(pilot, lambda: app.ring.pushed > 0 and not app.ring.drain_pending())
    await _footer(pilot, app)
    await pilot.pause(3.0 / app.refresh_hz)


async def _footer(pilot: Pilot, app: CncEmuApp) -> None:
    """The footer composes its keys after mount: wait for them to be laid out."""
    await wait_until(pilot, lambda: any(k.region.area for k in app.query(FooterKey)))


def test_idle_screen(snap_compare, session: Session) -> None:
    app = _app(session, SAMPLES / "star.ngc")

    async def ready(pilot: Pilot) -> None:
        await wait_until(pilot, lambda: _planned(app))
        await _footer(pilot, app)
        await pilot.pause(0.2)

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
