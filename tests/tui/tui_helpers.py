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


def planned(app: object) -> bool:
    """The app is ready and its plan is complete (the feed plot no longer grows)."""
    from cnc_emu.tui.telemetry_ring import RunState

    plan = app.plan  # type: ignore[attr-defined]
    return app.state is RunState.READY and plan is not None and plan.complete  # type: ignore[attr-defined]


def zigzag(n: int, pitch: float = 2.0, width: float = 40.0) -> str:
    """A raster of `n` G1 moves with sharp corners (many planning chunks)."""
    out = ["G21 G90 G64 P0.01", "G0 X0 Y0 Z1", "G1 Z0 F600"]
    for i in range(n):
        x = width if i % 2 == 0 else 0.0
        out.append(
            f"G1 X{x:.3f} Y{(i // 2) * pitch:.3f} F12000"
            if i % 4 < 2
            else f"Y{(i // 2) * pitch:.3f}"
        )
    out.append("G0 Z5")
    out.append("M2")
    return "\n".join(out) + "\n"
