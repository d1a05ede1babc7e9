"""Hosting emulated drives on a python-can bus: synchronous polling or a serving thread.

`DriveHost.poll(now)` drains the bus without blocking and hands every frame to the drives,
then runs their heartbeat producers on the clock value `now`: a lockstep master calls it in
its own thread, so the simulation is deterministic. `serve_forever()` / `start_thread()` do the
same paced by the wall clock, for real-time runs and for the `cnc-emu drives` process.
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable, Iterable, Sequence

import can

from cnc_emu.config import AXIS_NAMES, AxisDriveConfig, MachineConfig
from cnc_emu.drives.drive import EmulatedDrive


def set_fifo_priority(priority: int) -> bool:
    """SCHED_FIFO for the calling thread (best effort); True if granted."""
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (AttributeError, OSError):
        return False
    return True


def pin_to_cpu(cpu: int) -> bool:
    """Restrict the calling thread to CPU `cpu` (best effort); True if done."""
    try:
        os.sched_setaffinity(0, {cpu})
    except (AttributeError, OSError, ValueError):
        return False
    return True


class DriveHost:
    """Emulated drives for `nodes` on `bus` (the i-th node drives axis x, y, z in that order,
    with that axis' ``[axes.A.drive]`` servo)."""

    def __init__(
        self,
        bus: can.BusABC,
        machine: MachineConfig,
        nodes: Sequence[int] = (1, 2, 3),
        initial_position_mm: Iterable[float] | None = None,
    ) -> None:
        self.bus = bus
        pos = list(initial_position_mm) if initial_position_mm is not None else [0.0] * len(nodes)
        self._lock = threading.RLock()
        self.drives: dict[int, EmulatedDrive] = {}
        self._routes: dict[int, list[Callable[[can.Message], None]]] = {}
        self._nmt: list[EmulatedDrive] = []
        self._sync: list[Callable[[], None]] = []
        self.frames_in = 0
        self.frames_out = 0
        # serial lines: the answers of one poll go out in one write
        self._send_many = getattr(bus, "send_many", None)
        self._batch: list[can.Message] | None = [] if self._send_many is not None else None
        for i, node in enumerate(nodes):
            name = AXIS_NAMES[i] if i < len(AXIS_NAMES) else None
            axis = machine.axes[name].drive if name in machine.axes else AxisDriveConfig()
            drive = EmulatedDrive(
                node,
                machine.drives,
                machine.period,
                self._send,
                pos[i] if i < len(pos) else 0.0,
                axis=axis,
            )
            drive.routes_changed = self._rebuild_routes
            self.drives[node] = drive
        self._rebuild_routes()
        self._flush()  # boot-up messages
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._recv_nowait = getattr(bus, "recv_nowait", None)

    def _send(self, msg: can.Message) -> None:
        self.frames_out += 1
        if self._batch is not None:
            self._batch.append(msg)
        else:
            self.bus.send(msg)

    def _flush(self) -> None:
        batch = self._batch
        if batch:
            self._batch = []
            self._send_many(batch)

    def _rebuild_routes(self) -> None:
        routes: dict[int, list[Callable[[can.Message], None]]] = {}
        for drive in getattr(self, "drives", {}).values():
            for cid, handler in drive.routes().items():
                routes.setdefault(cid, []).append(handler)
        self._routes = routes
        self._nmt = list(getattr(self, "drives", {}).values())
        self._sync = [d.on_sync for d in self._nmt]

    def handle(self, msg: can.Message) -> None:
        """Dispatch one frame to the drives it concerns."""
        self.frames_in += 1
        cid = msg.arbitration_id
        if cid == 0x080:
            for on_sync in self._sync:
                on_sync()
        elif cid == 0x000:
            for drive in self._nmt:
                drive.on_nmt(msg.data)
        else:
            handlers = self._routes.get(cid)
            if handlers:
                for handler in handlers:
                    handler(msg)

    def poll(self, now: float | None = None, timeout: float = 0.0) -> int:
        """Handle every frame waiting on the bus (the first wait up to `timeout` s).

        `now` [s] drives the heartbeat producers (None: no heartbeat this call).
        Returns the number of frames handled.
        """
        n = 0
        with self._lock:
            fast = self._recv_nowait
            if fast is not None and timeout == 0.0:
                while True:
                    msg = fast()
                    if msg is None:
                        break
                    self.handle(msg)
                    n += 1
            else:
                msg = self.bus.recv(timeout=timeout)
                while msg is not None:
                    self.handle(msg)
                    n += 1
                    msg = self.bus.recv(timeout=0.0)
            if now is not None:
                for drive in self._nmt:
                    drive.tick(now)
            if self._batch:
                self._flush()
        return n

    @property
    def all_reset(self) -> bool:
        """True once every drive received an NMT reset."""
        return all(d.reset_requested for d in self.drives.values())

    def serve_forever(
        self,
        *,
        exit_on_reset: bool = False,
        poll_s: float = 0.005,
        rt_priority: int = 0,
        cpu: int | None = None,
    ) -> None:
        """Serve frames paced by the wall clock until `stop()` (or an NMT reset of all).

        `rt_priority` > 0 asks for SCHED_FIFO at that priority for the serving thread, `cpu`
        pins it to one CPU (both best effort: ignored where not permitted).
        """
        runtime = None
        if rt_priority > 0 and threading.current_thread() is threading.main_thread():
            # a process of its own (cnc-emu drives): no gen-2 collections, FIFO, pinned
            from cnc_emu.link.runtime import RealtimeRuntime

            runtime = RealtimeRuntime(rt_priority, cpu)
        else:
            if rt_priority > 0:
                set_fifo_priority(rt_priority)
            if cpu is not None:
                pin_to_cpu(cpu)
        t0 = time.monotonic()
        try:
            while not self._stop.is_set():
                self.poll(time.monotonic() - t0, timeout=poll_s)
                if exit_on_reset and self.all_reset:
                    return
        finally:
            if runtime is not None:
                runtime.restore()

    def start_thread(self, rt_priority: int = 0, cpu: int | None = None) -> None:
        """Serve in a daemon thread (real-time runs)."""
        if self._thread is not None:
            return
        self._stop.clear()
        self._thread = threading.Thread(
            target=self.serve_forever,
            kwargs={"rt_priority": rt_priority, "cpu": cpu},
            name="drives",
            daemon=True,
        )
        self._thread.start()

    def stop(self) -> None:
        """Stop the serving thread, if any."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
