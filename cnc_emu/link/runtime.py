"""Interpreter and scheduler settings for the real-time loop (and putting them back)."""

from __future__ import annotations

import gc
import os
import sys
import threading


class RealtimeRuntime:
    """Interpreter and scheduler settings of the real-time loop, and their restoration.

    GIL switch interval 0.1 ms (the drives thread gets the interpreter quickly), no full
    garbage collection (a gen-2 pass can take tens of ms; objects alive at start are frozen),
    SCHED_FIFO at `priority` for the calling thread, and the thread pinned to `cpu` (-1: the
    highest allowed CPU; None: not pinned); all best effort.
    """

    def __init__(self, priority: int, cpu: int | None = None) -> None:
        self._switch = sys.getswitchinterval()
        sys.setswitchinterval(1e-4)
        self._gc = gc.get_threshold()
        gc.collect()
        gc.freeze()
        gc.set_threshold(self._gc[0], 1_000_000, 1_000_000)
        self._tid = threading.get_native_id()
        self._sched: tuple[int, int] | None = None
        self.fifo = False
        if priority > 0:
            try:
                saved = (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority)
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
            except (AttributeError, OSError):
                pass
            else:
                self._sched = saved
                self.fifo = True
        self._affinity: set[int] | None = None
        self.cpu: int | None = None
        if cpu is not None:
            try:
                allowed = os.sched_getaffinity(0)
                chosen = max(allowed) if cpu < 0 else cpu
                os.sched_setaffinity(0, {chosen})
            except (AttributeError, OSError, ValueError):
                pass
            else:
                self._affinity = set(allowed)
                self.cpu = chosen
        self._done = False

    def restore(self) -> None:
        """Put everything back (idempotent)."""
        if self._done:
            return
        self._done = True
        sys.setswitchinterval(self._switch)
        gc.set_threshold(*self._gc)
        gc.unfreeze()
        if self._sched is not None:
            try:
                os.sched_setscheduler(self._tid, self._sched[0], os.sched_param(self._sched[1]))
            except OSError:
                pass
        if self._affinity is not None:
            try:
                os.sched_setaffinity(self._tid, self._affinity)
            except OSError:
                pass
