"""Run log: every setpoint sent and every feedback received, written incrementally.

CSV (``.csv``): a header, then one row per period ``k,t,x_cmd,y_cmd,z_cmd,x_act,y_act,z_act,
following_error_mm,sw_<node>...,fault,sync_late_us,late_tpdos,queue_depth``; positions with 9
decimals (1 nm). The lateness columns: how late the period's SYNC left after its schedule
[µs] (0 in lockstep), TPDOs of earlier periods that arrived during it, and the setpoints queued
behind it in the servo loop's queue (real time; 0 in lockstep). Rows are flushed to the
OS every `flush_every` periods and on close, so a crash keeps everything up to the last flush
and an exception handled by `CspMaster.close()` keeps everything.
NPZ (``.npz``): the same columns as arrays, rewritten atomically at each flush.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import IO

import numpy as np

AXES = ("x", "y", "z")


class RunLog:
    """Incremental writer of the per-period link record."""

    def __init__(self, path: str | Path, nodes: Sequence[int], flush_every: int = 50) -> None:
        self.path = Path(path)
        self.nodes = tuple(nodes)
        self.flush_every = max(int(flush_every), 1)
        self.columns = (
            ["k", "t"]
            + [f"{a}_cmd" for a in AXES]
            + [f"{a}_act" for a in AXES]
            + ["following_error_mm"]
            + [f"sw_{n}" for n in self.nodes]
            + ["fault", "sync_late_us", "late_tpdos", "queue_depth"]
        )
        self._npz = self.path.suffix.lower() == ".npz"
        self._fmt = "%d" + ",%.9f" * 8 + ",%d" * len(self.nodes) + ",%s,%.1f,%d,%d\n"
        self._rows: list[tuple] = []
        self._pending: list[str] = []
        self._file: IO[str] | None = None
        self.rows_written = 0
        if not self._npz:
            self._file = open(self.path, "w", encoding="utf-8", newline="")  # noqa: SIM115
            self._file.write(",".join(self.columns) + "\n")
            self._file.flush()

    def record(
        self,
        k: int,
        t: float,
        cmd_mm: Sequence[float],
        act_mm: Sequence[float],
        following_error_mm: float,
        statuswords: Sequence[int],
        fault: str,
        lateness: tuple[float, int, int] = (0.0, 0, 0),
    ) -> None:
        """Append one period (flushed every `flush_every` periods).

        `lateness`: (SYNC late [µs], late TPDOs, queue depth) of the period.
        """
        row = (k, t, *cmd_mm, *act_mm, following_error_mm, *statuswords, fault or "", *lateness)
        if self._npz:
            self._rows.append(row)
        else:
            self._pending.append(self._fmt % row)
        if self._npz:
            due = len(self._rows) - self.rows_written >= 20 * self.flush_every
        else:
            due = len(self._pending) >= self.flush_every
        if due:
            self.flush()

    def flush(self) -> None:
        """Write everything recorded so far to disk."""
        if self._npz:
            if len(self._rows) == self.rows_written:
                return
            tmp = self.path.with_name(self.path.name + ".tmp.npz")
            arrays = {}
            for i, name in enumerate(self.columns):
                col = [r[i] for r in self._rows]
                arrays[name] = np.asarray(col, dtype=str if name == "fault" else float)
            np.savez(tmp, **arrays)
            os.replace(tmp, self.path)
            self.rows_written = len(self._rows)
            return
        if self._file is None or not self._pending:
            return
        self._file.write("".join(self._pending))
        self._file.flush()
        self.rows_written += len(self._pending)
        self._pending.clear()

    def close(self) -> None:
        """Flush and close (idempotent)."""
        self.flush()
        if self._file is not None:
            self._file.close()
            self._file = None
