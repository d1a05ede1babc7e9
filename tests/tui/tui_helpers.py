"""Helpers shared by the TUI tests (a module with a unique name, not `conftest`)."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

from textual.pilot import Pilot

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
