"""Fixtures of the TUI tests: one real Session in lockstep on the virtual link, shared."""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from tui_helpers import BAD_PROGRAM

from cnc_emu.tui.session import Session


@pytest.fixture(scope="session")
def _engine_session() -> Iterator[Session]:
    """One Session (and so one controller process) for the whole TUI test run."""
    sess = Session(machine="paper-star", link="virtual", lockstep=True)
    yield sess
    sess.close()


@pytest.fixture
def session(_engine_session: Session) -> Session:
    """The shared Session, reset to tfss/exact with nothing loaded and no freeze point.

    A run that an earlier test left frozen (snapshots freeze the run at a time) is aborted and
    waited for first, so every test starts from an idle controller process.
    """
    sess = _engine_session
    if getattr(sess, "_running", False):
        sess.abort()
        t0 = time.monotonic()
        while sess._running and time.monotonic() - t0 < 60.0:
            time.sleep(0.05)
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
