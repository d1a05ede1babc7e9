"""Records the master returns: one period's feedback and the link statistics of a run."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cnc_emu.link.faults import FaultKind


@dataclass(frozen=True, slots=True)
class PeriodFeedback:
    """What one period sent and received."""

    k: int  # period index from the first step()
    t: float  # [s] k·T
    target_mm: np.ndarray  # (3,) target sent this period (after validation)
    actual_mm: np.ndarray  # (3,) position actual at this SYNC (follows target k-1)
    statusword: tuple[int, ...]  # per node, last received
    following_error_mm: float  # |actual_k - target_(k-1)|
    fault: FaultKind | None  # latched fault, None while healthy
    message: str = ""  # what the fault is
    latency_us: float = 0.0  # real time: SYNC sent this late after its schedule
    late_tpdos: int = 0  # TPDOs of earlier periods that arrived during this one


@dataclass(frozen=True, slots=True)
class LinkStats:
    """Link statistics of a run (the summary's link keys, docs/contracts.md, plus detail)."""

    link: str
    periods: int
    frames_sent: int  # every frame the master sent (NMT, SDO, RPDO, SYNC)
    frames_received: int  # TPDOs received in time during the cyclic phase
    frames_lost: int  # TPDOs not received before their period's deadline
    frames_late: int  # TPDOs that arrived after their period
    deadline_misses: int
    period_jitter_p50_us: float
    period_jitter_p99_us: float
    period_jitter_max_us: float
    max_following_error_mm: float
    fault: str | None
    wall_time_s: float
