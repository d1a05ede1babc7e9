"""Start-up steps of CspMaster: find the drives, configure them by SDO, enable them.

A mixin of `CspMaster` (it uses the master's link, pump and cyclic helpers): NMT enter
pre-operational, SDO configuration (0x6060 = 8, 0x60C2, 0x6065, 0x6066, 0x1017, RPDO1/TPDO1
communication and mapping), the emulated axis placed at the start (0x2000) or a real axis
checked (0x6064), then controlword 0x06, 0x07, 0x0F in cyclic periods.
"""

from __future__ import annotations

import math
import struct
import time
from typing import Any

from cnc_emu.errors import LinkError
from cnc_emu.link.cia402 import DriveState, decode_state
from cnc_emu.link.sdo import PumpedSdoClient, i8, i32, u8, u16, u32
from cnc_emu.link.spec import LinkKind

AXES = ("x", "y", "z")
EMULATOR_NAME = "cnc-emu CiA402 drive"
EMULATOR_POSITION = 0x2000


class StartupSteps:
    """The start-up half of CspMaster."""

    # attributes and helpers provided by CspMaster
    spec: Any
    machine: Any
    nodes: tuple[int, ...]
    T: float
    cpm: float
    boot_timeout_s: float | None

    def _wait_for_drives(self) -> None:
        boot = self.boot_timeout_s
        if boot is None:
            boot = 30.0 if self.spec.kind is LinkKind.SERIAL_PTY else 2.0
        t_end = time.monotonic() + boot
        reset_sent = self.spec.kind is LinkKind.SERIAL_PTY or self._synchronous
        t_reset = time.monotonic() + 0.5
        while not all(self._heard):
            if time.monotonic() > t_end:
                missing = [n for n, h in zip(self.nodes, self._heard) if not h]
                child = self._link.child_stderr() if self._link else ""
                raise LinkError(
                    f"{self.spec}: no boot-up or heartbeat from node(s) {missing}{child}"
                )
            if self._link is not None and self._link.process is not None:
                if self._link.process.poll() is not None:
                    raise LinkError(
                        f"{self.spec}: drives process exited{self._link.child_stderr()}"
                    )
            if not reset_sent and time.monotonic() > t_reset:
                self._nmt(0x82, 0)  # reset communication: drives answer with boot-up
                reset_sent = True
            self._pump(0.05)
            if self._synchronous and not all(self._heard):
                raise LinkError(f"{self.spec}: in-process drives did not boot")

    def _configure(self, node: int, i: int, start_mm: float) -> None:
        timeout = 2.0 if self.spec.kind in (LinkKind.SERIAL_PTY, LinkKind.SLCAN) else 0.5
        sdo = PumpedSdoClient(node, self._pump, timeout)
        sdo.network = _LinkNetwork(self)
        self._sdo[node] = sdo
        self._nmt(0x80, node)
        try:
            dtype = struct.unpack("<I", sdo.upload(0x1000, 0))[0]
            if dtype & 0xFFFF != 402:
                raise LinkError(f"node {node}: device type 0x{dtype:08X} is not a CiA 402 drive")
            name = sdo.upload(0x1008, 0).decode("latin-1", "replace").strip("\x00 ")
            d = self.machine.drives
            value, index = _period_encoding(self.T)
            writes = [
                (0x6060, 0, i8(8)),
                (0x60C2, 1, u8(value)),
                (0x60C2, 2, i8(index)),
                (0x6065, 0, u32(int(round(d.following_error_window * self.cpm)))),
                (0x6066, 0, u16(int(round(d.following_error_timeout * 1000)))),
                (0x1017, 0, u16(int(d.heartbeat_ms))),
                (0x1400, 1, u32(0x80000000 | (0x200 + node))),
                (0x1400, 2, u8(1)),
                (0x1600, 0, u8(0)),
                (0x1600, 1, u32(0x60400010)),
                (0x1600, 2, u32(0x607A0020)),
                (0x1600, 0, u8(2)),
                (0x1400, 1, u32(0x200 + node)),
                (0x1800, 1, u32(0x80000000 | (0x180 + node))),
                (0x1800, 2, u8(1)),
                (0x1A00, 0, u8(0)),
                (0x1A00, 1, u32(0x60410010)),
                (0x1A00, 2, u32(0x60640020)),
                (0x1A00, 0, u8(2)),
                (0x1800, 1, u32(0x180 + node)),
            ]
            counts = math.floor(start_mm * self.cpm + 0.5)
            if name == EMULATOR_NAME:
                writes.append((EMULATOR_POSITION, 0, i32(counts)))
            for index_, sub, data in writes:
                sdo.download(index_, sub, data)
            actual = struct.unpack("<i", sdo.upload(0x6064, 0))[0]
        except LinkError:
            raise
        except Exception as exc:  # canopen SdoAbortedError / SdoCommunicationError
            raise LinkError(f"{self.spec}: SDO configuration of node {node} failed: {exc}") from exc
        if abs(actual - counts) > d.following_error_window * self.cpm:
            raise LinkError(
                f"node {node} ({AXES[i]}) is at {actual / self.cpm:.4f} mm, the program starts "
                f"at {start_mm:.4f} mm: move the axis there first"
            )
        self._pos[i] = actual
        self._last_target[i] = actual / self.cpm
        self._prev_target[i] = self._last_target[i]

    def _enable(self) -> None:
        """Controlword 0x06, 0x07, 0x0F (fault reset first if needed) until all enabled."""
        steps = (
            (0x06, DriveState.READY_TO_SWITCH_ON),
            (0x07, DriveState.SWITCHED_ON),
            (0x0F, DriveState.OPERATION_ENABLED),
        )
        target = self._last_target
        for cw, wanted in steps:
            for _attempt in range(20):
                self._got = [False] * len(self.nodes)
                self._send_targets(cw, target)
                self._collect(-self.T)
                self._sim_t += self.T
                states = [decode_state(sw) for sw in self._sw]
                if all(g for g in self._got) and all(s is wanted for s in states):
                    break
                if any(s is DriveState.FAULT for s in states):
                    self._send_targets(0x80, target)
                    self._collect(-self.T)
                    self._sim_t += self.T
            else:
                raise LinkError(
                    f"{self.spec}: drives did not reach {wanted.name} (statuswords "
                    + ", ".join(f"0x{sw:04X}" for sw in self._sw)
                    + ")"
                )
        self._emcy.clear()
        self._emcy_codes.clear()


class _LinkNetwork:
    """The part of canopen.Network an SdoClient uses, sending through the master."""

    def __init__(self, master: Any) -> None:
        self._master = master

    def send_message(self, can_id: int, data: bytes, remote: bool = False) -> None:
        self._master._tx(can_id, bytes(data))


def _period_encoding(period_s: float) -> tuple[int, int]:
    for index in range(-3, -10, -1):
        value = period_s / 10.0**index
        if abs(value - round(value)) < 1e-6 and round(value) <= 255:
            return int(round(value)), index
    raise LinkError(f"period {period_s} s cannot be encoded in 0x60C2")
