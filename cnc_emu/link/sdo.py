"""SDO client that drives the bus itself, and little-endian encoders for SDO values.

canopen's `SdoClient` waits on a queue that a notifier thread fills. `PumpedSdoClient`
fills it from the calling thread instead (it pumps the link until the answer is there), so
the same client serves lockstep in-process drives, a drives thread and a drives process.
"""

from __future__ import annotations

import struct
import time
from collections.abc import Callable

from canopen.objectdictionary import ObjectDictionary
from canopen.sdo import SdoClient


class PumpedSdoClient(SdoClient):
    """An SdoClient whose `read_response` pumps the link until a response arrived."""

    def __init__(self, node_id: int, pump: Callable[[float], None], timeout_s: float) -> None:
        super().__init__(0x600 + node_id, 0x580 + node_id, ObjectDictionary())
        self._pump = pump
        self.RESPONSE_TIMEOUT = timeout_s

    def read_response(self) -> bytes:
        deadline = time.monotonic() + self.RESPONSE_TIMEOUT
        while self.responses.empty() and time.monotonic() < deadline:
            self._pump(min(0.01, max(deadline - time.monotonic(), 0.0)))
        return super().read_response()


def u8(v: int) -> bytes:
    return struct.pack("<B", v)


def i8(v: int) -> bytes:
    return struct.pack("<b", v)


def u16(v: int) -> bytes:
    return struct.pack("<H", v)


def u32(v: int) -> bytes:
    return struct.pack("<I", v)


def i32(v: int) -> bytes:
    return struct.pack("<i", v)
