"""Fault kinds the master reports, and the fault injector of the virtual link."""

from __future__ import annotations

import enum
import random
from collections import deque

import can

from cnc_emu.link.spec import InjectSpec


class FaultKind(enum.Enum):
    """Why a run must stop; the first one detected is latched in `CspMaster.fault`."""

    TPDO_LOST = "tpdo_lost"  # a drive's TPDO missing for consecutive periods
    BUS_SILENT = "bus_silent"  # no drive answered for consecutive periods
    DRIVE_FAULT = "drive_fault"  # statusword FAULT / EMCY / drive left OPERATION ENABLED
    FOLLOWING_ERROR = "following_error"  # drive FAULT with statusword bit 13 (CSP)
    HEARTBEAT_TIMEOUT = "heartbeat_timeout"  # no heartbeat within the consumer time
    NMT_STATE = "nmt_state"  # a drive rebooted or left NMT OPERATIONAL
    BAD_SETPOINT = "bad_setpoint"  # NaN or a jump larger than vmax·T: clamped
    LINK_ERROR = "link_error"  # the transport failed (serial line closed, ...)
    UNDERRUN = "underrun"  # real time: the setpoint queue ran (nearly) dry


class FaultInjector:
    """Drops, delays and silences frames between the master and the bus (deterministic).

    Times are seconds of the cyclic phase on the master's clock (simulated in lockstep).
    """

    def __init__(self, spec: InjectSpec) -> None:
        self.spec = spec
        self._rng = random.Random(spec.seed)
        self._held: deque[tuple[float, float, can.Message]] = deque()
        self.armed = False  # only the cyclic phase is affected
        self.dropped = 0
        self.delayed = 0

    def _silent(self, now: float) -> bool:
        s = self.spec.silence_at_s
        return s is not None and now >= s

    def _drop(self) -> bool:
        p = self.spec.drop
        return p > 0.0 and self._rng.random() < p

    def outgoing(self, msg: can.Message, now: float) -> bool:
        """True if `msg` from the master reaches the bus."""
        if not self.armed:
            return True
        if self._silent(now) or self._drop():
            self.dropped += 1
            return False
        return True

    def incoming(self, msg: can.Message, now: float) -> can.Message | None:
        """`msg` from the bus if it reaches the master now; held back when delayed."""
        if not self.armed:
            return msg
        spec = self.spec
        if self._silent(now) or self._drop():
            self.dropped += 1
            return None
        hb = spec.heartbeat_stop
        if hb is not None and msg.arbitration_id == 0x700 + hb.node and now >= hb.at_s:
            self.dropped += 1
            return None
        if spec.delay_ms > 0.0 and now >= spec.delay_at_s:
            self._held.append((now + spec.delay_ms / 1000.0, now, msg))
            self.delayed += 1
            return None
        return msg

    def release(self, deadline: float) -> list[tuple[float, can.Message]]:
        """(time it reached the link, frame) of held frames due by `deadline`."""
        out = []
        held = self._held
        while held and held[0][0] <= deadline + 1e-12:
            _, origin, msg = held.popleft()
            out.append((origin, msg))
        return out
