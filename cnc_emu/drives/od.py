"""Object dictionary of the emulated CiA 402 CSP servo drive, built in code.

Communication objects (CiA 301): 0x1000 device type, 0x1001 error register, 0x1008 device
name, 0x1017 producer heartbeat time, 0x1400/0x1600 RPDO1 communication/mapping,
0x1800/0x1A00 TPDO1 communication/mapping. Drive profile (CiA 402): 0x603F error code,
0x6040 controlword, 0x6041 statusword, 0x6060/0x6061 modes of operation (display),
0x6064 position actual value, 0x6065 following error window, 0x6066 following error time
out, 0x607A target position, 0x60C2 interpolation time period, 0x60F4 following error
actual value. Manufacturer object 0x2000 (emulator only): power-up position in counts.
"""

from __future__ import annotations

from canopen import objectdictionary as odm
from canopen.objectdictionary import ObjectDictionary, ODArray, ODRecord, ODVariable

DEVICE_NAME = "cnc-emu CiA402 drive"
DEVICE_TYPE = 0x00020192  # CiA 402 servo drive
EMULATOR_POSITION = 0x2000  # manufacturer specific: place the emulated axis (counts)

RW = "rw"
RO = "ro"


def _var(
    name: str, index: int, subindex: int, data_type: int, access: str = RW, default: object = 0
) -> ODVariable:
    var = ODVariable(name, index, subindex)
    var.data_type = data_type
    var.access_type = access
    var.default = default
    var.pdo_mappable = index >= 0x6000
    return var


def _single(
    od: ObjectDictionary,
    name: str,
    index: int,
    data_type: int,
    access: str = RW,
    default: object = 0,
) -> None:
    od.add_object(_var(name, index, 0, data_type, access, default))


def _record(
    od: ObjectDictionary, name: str, index: int, members: list[tuple[str, int, str, object]]
) -> None:
    rec = ODRecord(name, index)
    rec.add_member(_var("Highest sub-index supported", index, 0, odm.UNSIGNED8, RO, len(members)))
    for sub, (mname, dtype, access, default) in enumerate(members, start=1):
        rec.add_member(_var(mname, index, sub, dtype, access, default))
    od.add_object(rec)


def _mapping(od: ObjectDictionary, name: str, index: int, entries: list[int]) -> None:
    arr = ODArray(name, index)
    arr.add_member(_var("Number of mapped objects", index, 0, odm.UNSIGNED8, RW, len(entries)))
    for sub in range(1, 9):
        default = entries[sub - 1] if sub <= len(entries) else 0
        arr.add_member(_var(f"Mapped object {sub}", index, sub, odm.UNSIGNED32, RW, default))
    od.add_object(arr)


def build_object_dictionary(node_id: int, heartbeat_ms: int = 100) -> ObjectDictionary:
    """The drive's object dictionary with CiA 301 communication and CiA 402 CSP objects."""
    od = ObjectDictionary()
    od.node_id = node_id
    _single(od, "Device type", 0x1000, odm.UNSIGNED32, RO, DEVICE_TYPE)
    _single(od, "Error register", 0x1001, odm.UNSIGNED8, RO, 0)
    _single(od, "Manufacturer device name", 0x1008, odm.VISIBLE_STRING, "const", DEVICE_NAME)
    _single(od, "Producer heartbeat time", 0x1017, odm.UNSIGNED16, RW, heartbeat_ms)
    _record(
        od,
        "RPDO1 communication parameter",
        0x1400,
        [
            ("COB-ID used by RPDO", odm.UNSIGNED32, RW, 0x200 + node_id),
            ("Transmission type", odm.UNSIGNED8, RW, 1),
        ],
    )
    _mapping(od, "RPDO1 mapping parameter", 0x1600, [0x60400010, 0x607A0020])
    _record(
        od,
        "TPDO1 communication parameter",
        0x1800,
        [
            ("COB-ID used by TPDO", odm.UNSIGNED32, RW, 0x180 + node_id),
            ("Transmission type", odm.UNSIGNED8, RW, 1),
        ],
    )
    _mapping(od, "TPDO1 mapping parameter", 0x1A00, [0x60410010, 0x60640020])
    _single(od, "Emulator power-up position", EMULATOR_POSITION, odm.INTEGER32, RW, 0)
    _single(od, "Error code", 0x603F, odm.UNSIGNED16, RO, 0)
    _single(od, "Controlword", 0x6040, odm.UNSIGNED16, RW, 0)
    _single(od, "Statusword", 0x6041, odm.UNSIGNED16, RO, 0)
    _single(od, "Modes of operation", 0x6060, odm.INTEGER8, RW, 8)
    _single(od, "Modes of operation display", 0x6061, odm.INTEGER8, RO, 8)
    _single(od, "Position actual value", 0x6064, odm.INTEGER32, RO, 0)
    _single(od, "Following error window", 0x6065, odm.UNSIGNED32, RW, 10000)
    _single(od, "Following error time out", 0x6066, odm.UNSIGNED16, RW, 5)
    _single(od, "Target position", 0x607A, odm.INTEGER32, RW, 0)
    _record(
        od,
        "Interpolation time period",
        0x60C2,
        [
            ("Interpolation time period value", odm.UNSIGNED8, RW, 1),
            ("Interpolation time index", odm.INTEGER8, RW, -3),
        ],
    )
    _single(od, "Following error actual value", 0x60F4, odm.INTEGER32, RO, 0)
    return od


def interpolation_period_encoding(period_s: float) -> tuple[int, int]:
    """(value, index) for 0x60C2 so that value·10^index = period_s exactly (value ≤ 255)."""
    for index in range(-3, -10, -1):
        value = period_s / 10.0**index
        if abs(value - round(value)) < 1e-6 and round(value) <= 255:
            return int(round(value)), index
    raise ValueError(f"period {period_s} s cannot be encoded in 0x60C2")


def interpolation_period_seconds(value: int, index: int) -> float:
    """0x60C2 value·10^index in seconds."""
    return float(value) * 10.0**index
