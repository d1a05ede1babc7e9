"""Shared helpers for the TUI tests: a real Session in lockstep on the virtual link."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from textual.pilot import Pilot

from cnc_emu.tui.session import Session

REPO = Path(__file__).resolve().parents[2]
SAMPLES = REPO / "gcode_samples"
BAD_PROGRAM = "G21 G90\nG1 X10 F600\nG1 X20 Y5 G999\nG1 X0\nM2\n"


async def wait_until(pilot: Pilot, cond: Callable[[], bool], timeout: float = 60.0) -> None:
    """Let the app run until `cond()` holds (fails the test after `timeout` seconds)."""
    t0 = time.monotonic()
    while not cond():
        if time.monotonic() - t0 > timeout:
            raise AssertionError(f"condition not met within {timeout} s")
        await pilot.pause(0.02)


@pytest.fixture(scope="session")
def _engine_session() -> Iterator[Session]:
    """One Session (and so one controller process) for the whole TUI test run."""
    sess = Session(machine="paper-star", link="virtual", lockstep=True)
    yield sess
    sess.close()


@pytest.fixture
def session(_engine_session: Session) -> Session:
    """The shared Session, reset to tfss/exact with nothing loaded and no freeze point."""
    sess = _engine_session
    sess.planner, sess.mapper = "tfss", "exact"
    sess.pause_at = None
    sess.paused.clear()
    sess.program = sess.path = None
    return sess


@pytest.fixture
def bad_program(tmp_path: Path) -> Path:
    """A program with an unknown G code on line 3."""
    p = tmp_path / "bad.ngc"
    p.write_text(BAD_PROGRAM)
    return p
