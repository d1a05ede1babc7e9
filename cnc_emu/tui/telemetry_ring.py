"""What the controller worker hands the UI: samples in a ring buffer, status snapshots, history.

The worker thread pushes; the UI thread drains on a timer. Nothing here imports Textual, so the
records can be tested on their own.
"""

from __future__ import annotations

import enum
import threading
from collections import deque
from dataclasses import dataclass, field

import numpy as np

Vec3 = tuple[float, float, float]


class RunState(enum.Enum):
    """What the session is doing, as the status line shows it."""

    EMPTY = "no program"
    ERROR = "program error"
    PLANNING = "planning"
    READY = "ready"
    RUNNING = "running"
    HOLDING = "feed hold"
    HELD = "held"
    STOPPING = "stopping"
    DONE = "done"
    ABORTED = "aborted"
    FAULT = "fault"

    @property
    def active(self) -> bool:
        """True while a run is in progress (motion or held)."""
        return self in (RunState.RUNNING, RunState.HOLDING, RunState.HELD, RunState.STOPPING)


@dataclass(frozen=True, slots=True)
class Sample:
    """One interpolation period as the UI sees it (times are simulated seconds)."""

    t: float  # [s] since cycle start
    s: float  # [mm] commanded arc length from the program start
    cmd: Vec3  # [mm] commanded position
    act: Vec3 | None  # [mm] actual position from the drives (None without a link)
    feed: float  # [mm/s] commanded feed
    chord_error: float  # [mm] between this setpoint and the previous one
    following: Vec3  # [mm] commanded − actual per axis (0 without a link)
    line: int  # source line being executed
    override: float  # feed override ratio in effect


@dataclass(frozen=True, slots=True)
class DriveStatus:
    """One drive's CiA 402 state as reported over the link."""

    axis: str
    node: int
    state: str  # DriveState name, e.g. OPERATION_ENABLED
    fault: str = ""


@dataclass(frozen=True, slots=True)
class LinkStatus:
    """Link statistics at one instant."""

    kind: str = "none"
    frames_sent: int = 0
    frames_lost: int = 0
    deadline_misses: int = 0
    jitter_p99_us: float | None = None
    frames_per_s: float = 0.0
    drives: tuple[DriveStatus, ...] = ()
    faults: tuple[str, ...] = ()


class TelemetryRing:
    """Thread-safe bounded buffer of samples plus the latest link status.

    When the UI falls behind, the oldest samples are dropped (counted in `dropped`); the plots
    then show a coarser history, the DRO is always the newest sample.
    """

    def __init__(self, maxlen: int = 200_000, link: LinkStatus | None = None) -> None:
        self._lock = threading.Lock()
        self._buf: deque[Sample] = deque(maxlen=maxlen)
        self._link = link or LinkStatus()
        self._pushed = 0
        self.dropped = 0

    def push_many(self, samples: list[Sample], link: LinkStatus | None = None) -> None:
        """Append samples (worker thread)."""
        with self._lock:
            over = len(self._buf) + len(samples) - (self._buf.maxlen or 0)
            if over > 0:
                self.dropped += over
            self._buf.extend(samples)
            self._pushed += len(samples)
            if link is not None:
                self._link = link

    def set_link(self, link: LinkStatus) -> None:
        """Replace the link snapshot (worker thread)."""
        with self._lock:
            self._link = link

    def drain(self) -> tuple[list[Sample], LinkStatus]:
        """Everything pushed since the last drain, and the newest link status (UI thread)."""
        with self._lock:
            out = list(self._buf)
            self._buf.clear()
            return out, self._link

    @property
    def pushed(self) -> int:
        """Samples pushed since creation."""
        return self._pushed


@dataclass(slots=True)
class History:
    """Growing columns of the samples seen so far, for the plots (UI thread only)."""

    t: list[float] = field(default_factory=list)
    feed: list[float] = field(default_factory=list)
    chord: list[float] = field(default_factory=list)
    fx: list[float] = field(default_factory=list)
    fy: list[float] = field(default_factory=list)
    fz: list[float] = field(default_factory=list)

    def clear(self) -> None:
        """Forget everything (a new run)."""
        for col in (self.t, self.feed, self.chord, self.fx, self.fy, self.fz):
            col.clear()

    def extend(self, samples: list[Sample]) -> None:
        """Append the columns of `samples`."""
        for smp in samples:
            self.t.append(smp.t)
            self.feed.append(smp.feed)
            self.chord.append(smp.chord_error)
            self.fx.append(smp.following[0])
            self.fy.append(smp.following[1])
            self.fz.append(smp.following[2])

    def __len__(self) -> int:
        return len(self.t)


def decimate(
    t: list[float] | np.ndarray, y: list[float] | np.ndarray, bins: int, *, peak: bool = False
) -> tuple[list[float], list[float]]:
    """At most `bins` points of (t, y); with `peak`, each bin keeps its largest |y| (errors)."""
    tt = np.asarray(t, dtype=float)
    yy = np.asarray(y, dtype=float)
    n = len(tt)
    if n <= bins or bins <= 0:
        return tt.tolist(), yy.tolist()
    edges = np.linspace(0, n, bins + 1).astype(int)
    idx = []
    for a, b in zip(edges[:-1], edges[1:]):
        if b <= a:
            continue
        idx.append(a + int(np.argmax(np.abs(yy[a:b]))) if peak else b - 1)
    sel = np.asarray(idx)
    return tt[sel].tolist(), yy[sel].tolist()
