"""The messages between the TUI's `Session` and its controller and planner processes.

Each message is a small frozen record sent whole over a `multiprocessing` pipe; the receiver
dispatches on its type. Requests go from the session to a process, replies come back.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from cnc_emu.states import RunState


# ------------------------------------------------------------------ session → controller process
@dataclass(frozen=True, slots=True)
class LoadPath:
    """The Path the planner process built (pickled), so that a later run starts at once."""

    blob: bytes  # pickle of the cnc_emu.geometry.Path
    machine: str
    planner: str


@dataclass(frozen=True, slots=True)
class Prewarm:
    """Real time on the virtual link: bring a standby servo process's drives up at `position`."""

    machine: str
    link: str
    position: tuple[float, float, float]  # [mm]


@dataclass(frozen=True, slots=True)
class Warm:
    """Plan a tiny program once with `planner` on `machine`, before any run needs it."""

    machine: str
    planner: str


@dataclass(frozen=True, slots=True)
class Compare:
    """Run every planner in lockstep; reply `Compared`."""

    program: Any
    machine: str
    planners: list[str]
    mapper: str
    link: str


@dataclass(frozen=True, slots=True)
class Run:
    """Run `program` (None: the one of the last `Load`) to its end. `chunks`: the plan so far
    from the planner process (more follow as `Chunk` until `ChunksEnd` unless `done`); None:
    the controller plans itself."""

    program: Any
    opts: dict[str, Any]
    chunks: list[Any] | None = None
    done: bool = True


@dataclass(frozen=True, slots=True)
class Hold:
    """Feed hold: decelerate to rest along the path."""


@dataclass(frozen=True, slots=True)
class Resume:
    """Continue after a feed hold."""


@dataclass(frozen=True, slots=True)
class Override:
    ratio: float  # [-] feed override, 0.1 to 1.5


@dataclass(frozen=True, slots=True)
class Abort:
    """Controlled stop along the path, then end the run."""


@dataclass(frozen=True, slots=True)
class Release:
    """Let a run frozen at its pause time continue (to freeze again at `next_pause`)."""

    next_pause: float | None  # [s]


@dataclass(frozen=True, slots=True)
class Chunk:
    """One planned chunk (a FeedProfile); from the planner process it carries its plan's `gen`."""

    chunk: Any
    gen: int = 0


@dataclass(frozen=True, slots=True)
class ChunksEnd:
    """The forwarded plan is complete."""


@dataclass(frozen=True, slots=True)
class PlanFailed:
    """The forwarded plan ended on an error."""

    message: str


@dataclass(frozen=True, slots=True)
class Quit:
    """End the process."""


# ------------------------------------------------------------------ controller process → session
@dataclass(frozen=True, slots=True)
class LinkUpdate:
    status: Any  # cnc_emu.tui.telemetry_ring.LinkStatus


@dataclass(frozen=True, slots=True)
class LimitsBroken:
    kinds: list[str]  # kinds of limit broken for the first time in this run


@dataclass(frozen=True, slots=True)
class Window:
    arrays: dict[str, Any]  # telemetry columns of one window (numpy arrays)
    link: Any  # LinkStatus


@dataclass(frozen=True, slots=True)
class Paused:
    t: float  # [s] the end of the window that reached the pause time


@dataclass(frozen=True, slots=True)
class RunEnded:
    state: RunState
    summary: Any  # cnc_emu.telemetry.summary.RunSummary
    message: str
    link: Any  # LinkStatus
    warm: bool = False  # the run took over a standby servo process


@dataclass(frozen=True, slots=True)
class Compared:
    result: Any  # (table, curves, worst) of `_Engine.compare`


@dataclass(frozen=True, slots=True)
class Failed:
    """A request failed: the error class name (of cnc_emu.errors) and its message."""

    error: str
    message: str
    gen: int = 0  # the plan it belongs to (planner process)


# ------------------------------------------------------------------ session ↔ planner process
@dataclass(frozen=True, slots=True)
class Plan:
    gen: int  # the request's number: replies of an abandoned plan are told apart by it
    program: Any
    machine: str
    planner: str
    key: Any = None  # names the program's Path: the same key as last time reuses it


@dataclass(frozen=True, slots=True)
class PathBuilt:
    """The Path of a `Plan` request, built once in the planner process (pickled)."""

    gen: int
    blob: bytes


@dataclass(frozen=True, slots=True)
class Cancel:
    """Abandon the plan in progress."""


@dataclass(frozen=True, slots=True)
class Planned:
    gen: int
    seconds: float = field(default=0.0)  # [s] planning wall time


@dataclass(frozen=True, slots=True)
class Cancelled:
    gen: int
