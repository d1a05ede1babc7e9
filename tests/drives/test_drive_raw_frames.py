"""The emulated drive driven with hand-built CAN frames on a stock python-can virtual bus."""

from __future__ import annotations

import itertools
import struct

import can
import pytest

from cnc_emu.config import load_machine
from cnc_emu.drives.host import DriveHost
from cnc_emu.link.bus import FastVirtualBus

_chan = itertools.count()

# statusword patterns (CiA 402 Table 30, masked with 0x006F)
SOD, READY, SWITCHED_ON, ENABLED, FAULT = 0x40, 0x21, 0x23, 0x27, 0x08


@pytest.fixture
def rig():
    channel = f"raw-test-{next(_chan)}"
    machine = load_machine("paper-star")
    bus = can.Bus(interface="virtual", channel=channel)  # stock python-can virtual bus
    host = DriveHost(
        FastVirtualBus(channel=channel), machine, nodes=(1,), initial_position_mm=[5.0]
    )
    yield host, bus, machine
    bus.shutdown()
    host.bus.shutdown()


def _frames(host: DriveHost, bus: can.BusABC) -> list[can.Message]:
    host.poll(0.0)
    out = []
    while (m := bus.recv(timeout=0.0)) is not None:
        out.append(m)
    return out


def _send(bus: can.BusABC, cob: int, data: bytes) -> None:
    bus.send(can.Message(arbitration_id=cob, data=data, is_extended_id=False))


def _period(host, bus, cw: int, target: int) -> tuple[int, int, list[can.Message]]:
    _send(bus, 0x201, struct.pack("<Hi", cw, target))
    _send(bus, 0x080, b"")
    frames = _frames(host, bus)
    tpdo = [m for m in frames if m.arbitration_id == 0x181]
    assert len(tpdo) == 1, frames
    sw, pos = struct.unpack("<Hi", tpdo[0].data)
    return sw, pos, frames


def _sdo_upload(host, bus, index: int, sub: int) -> int:
    _send(bus, 0x601, struct.pack("<BHB4x", 0x40, index, sub))
    resp = [m for m in _frames(host, bus) if m.arbitration_id == 0x581]
    assert len(resp) == 1
    cmd = resp[0].data[0]
    assert cmd & 0xE0 == 0x40, f"SDO abort {bytes(resp[0].data).hex()}"
    size = 4 - ((cmd >> 2) & 3)
    return int.from_bytes(resp[0].data[4 : 4 + size], "little", signed=index == 0x6064)


def test_boot_nmt_and_402_state_machine(rig):
    host, bus, machine = rig
    boot = [m for m in _frames(host, bus) if m.arbitration_id == 0x701]
    assert boot and boot[0].data[0] == 0x00  # boot-up message
    # in pre-operational the RPDO is ignored and no TPDO is sent
    _send(bus, 0x201, struct.pack("<Hi", 0x06, 50000))
    _send(bus, 0x080, b"")
    assert not [m for m in _frames(host, bus) if m.arbitration_id == 0x181]
    assert _sdo_upload(host, bus, 0x6041, 0) & 0x6F == SOD
    _send(bus, 0x000, bytes([0x01, 1]))  # NMT start node 1
    start = 50000  # 5 mm at 10000 counts/mm
    sw, pos, _ = _period(host, bus, 0x00, start)
    assert sw & 0x6F == SOD and pos == start
    sw, _, _ = _period(host, bus, 0x06, start)
    assert sw & 0x6F == READY and sw & 0x10  # voltage enabled
    sw, _, _ = _period(host, bus, 0x07, start)
    assert sw & 0x6F == SWITCHED_ON
    sw, _, _ = _period(host, bus, 0x0F, start)
    assert sw & 0x6F == ENABLED and sw & (1 << 12)  # CSP: drive follows the command
    # move 1 mm at 100 mm/s: 10 periods of 10 counts/µm ... then hold
    target = start
    for _ in range(10):
        target += 1000
        sw, pos, _ = _period(host, bus, 0x0F, target)
    for _ in range(30):
        sw, pos, _ = _period(host, bus, 0x0F, target)
    assert abs(pos - target) <= 500  # within 50 µm after 30 ms (the abrupt stop overshoots)
    for _ in range(200):
        sw, pos, _ = _period(host, bus, 0x0F, target)
    assert abs(pos - target) <= 20  # 2 µm: Coulomb friction holds it near, the integral creeps
    assert _sdo_upload(host, bus, 0x6064, 0) == pos
    assert abs(_sdo_upload(host, bus, 0x60F4, 0)) <= 20
    assert _sdo_upload(host, bus, 0x6061, 0) == 8
    # disable operation, shutdown, disable voltage
    sw, _, _ = _period(host, bus, 0x07, target)
    assert sw & 0x6F == SWITCHED_ON
    sw, _, _ = _period(host, bus, 0x06, target)
    assert sw & 0x6F == READY
    sw, _, _ = _period(host, bus, 0x00, target)
    assert sw & 0x6F == SOD


def test_following_error_fault_emcy_and_reset(rig):
    host, bus, machine = rig
    _frames(host, bus)
    _send(bus, 0x000, bytes([0x01, 0]))  # NMT start all
    start = 50000
    for cw in (0x06, 0x07, 0x0F):
        sw, _, _ = _period(host, bus, cw, start)
    assert sw & 0x6F == ENABLED
    # a target step of 3 mm (window 1 mm) cannot be followed within the 5 ms timeout
    fault_frames = []
    for _k in range(40):
        sw, pos, frames = _period(host, bus, 0x0F, start + 30000)
        emcy = [m for m in frames if m.arbitration_id == 0x081]
        if emcy:
            fault_frames = emcy
            break
    assert fault_frames, "no EMCY"
    code, reg = struct.unpack_from("<HB", fault_frames[0].data)
    assert code == 0x8611 and reg & 0x01
    sw, pos_hold, _ = _period(host, bus, 0x0F, start + 30000)
    assert sw & 0x6F == FAULT and sw & (1 << 13)  # FAULT + following error bit
    # targets are ignored in FAULT: the drive holds position
    for _ in range(20):
        sw, pos, _ = _period(host, bus, 0x0F, start + 90000)
    assert abs(pos - pos_hold) < 2000 and sw & 0x6F == FAULT
    assert _sdo_upload(host, bus, 0x603F, 0) == 0x8611
    # fault reset (rising edge of bit 7) -> switch on disabled, bit 13 cleared, EMCY reset
    sw, _, frames = _period(host, bus, 0x80, pos)
    assert sw & 0x6F == SOD and not sw & (1 << 13)
    reset = [m for m in frames if m.arbitration_id == 0x081]
    assert reset and struct.unpack_from("<H", reset[0].data)[0] == 0
    for cw in (0x06, 0x07, 0x0F):
        sw, pos, _ = _period(host, bus, cw, pos)
    assert sw & 0x6F == ENABLED


def test_heartbeat_producer_and_nmt_reset(rig):
    host, bus, machine = rig
    first = [m.data[0] for m in _frames(host, bus) if m.arbitration_id == 0x701]
    assert first == [0x00, 0x7F]  # boot-up, then the first heartbeat at t = 0
    for now in (0.05, 0.1, 0.15, 0.2):
        host.poll(now)
    beats = []
    while (m := bus.recv(timeout=0.0)) is not None:
        if m.arbitration_id == 0x701:
            beats.append(m.data[0])
    assert beats == [0x7F, 0x7F]  # pre-operational, every 100 ms
    _send(bus, 0x000, bytes([0x81, 1]))  # reset node
    boot = [m for m in _frames(host, bus) if m.arbitration_id == 0x701]
    assert boot and boot[0].data[0] == 0x00 and host.all_reset
