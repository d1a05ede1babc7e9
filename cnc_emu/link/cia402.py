"""CiA 402 device control: states, controlword commands and statusword bits (pure logic).

The state machine of a power drive system (CiA 402-2 §6): the controlword 0x6040 selects the
transitions, the statusword 0x6041 reports the state. Only the transitions a CSP servo needs are
modelled; `next_state()` is a pure function so tests can walk it exhaustively.
"""

from __future__ import annotations

import enum


class DriveState(enum.Enum):
    """States of the CiA 402 power state machine."""

    NOT_READY_TO_SWITCH_ON = 0
    SWITCH_ON_DISABLED = 1
    READY_TO_SWITCH_ON = 2
    SWITCHED_ON = 3
    OPERATION_ENABLED = 4
    QUICK_STOP_ACTIVE = 5
    FAULT_REACTION_ACTIVE = 6
    FAULT = 7


class Controlword(enum.IntEnum):
    """Controlword values of the device-control commands (0x6040)."""

    SHUTDOWN = 0x06
    SWITCH_ON = 0x07
    ENABLE_OPERATION = 0x0F
    DISABLE_VOLTAGE = 0x00
    QUICK_STOP = 0x02
    FAULT_RESET = 0x80


# statusword bits
SW_READY_TO_SWITCH_ON = 1 << 0
SW_SWITCHED_ON = 1 << 1
SW_OPERATION_ENABLED = 1 << 2
SW_FAULT = 1 << 3
SW_VOLTAGE_ENABLED = 1 << 4
SW_QUICK_STOP = 1 << 5  # 1 = quick stop NOT active
SW_SWITCH_ON_DISABLED = 1 << 6
SW_WARNING = 1 << 7
SW_REMOTE = 1 << 9
SW_TARGET_REACHED = 1 << 10
SW_CSP_FOLLOWS_COMMAND = 1 << 12  # CSP: drive follows the command value
SW_CSP_FOLLOWING_ERROR = 1 << 13  # CSP: following error

_STATE_BITS = {
    DriveState.NOT_READY_TO_SWITCH_ON: 0,
    DriveState.SWITCH_ON_DISABLED: SW_SWITCH_ON_DISABLED,
    DriveState.READY_TO_SWITCH_ON: SW_READY_TO_SWITCH_ON | SW_QUICK_STOP,
    DriveState.SWITCHED_ON: SW_READY_TO_SWITCH_ON | SW_SWITCHED_ON | SW_QUICK_STOP,
    DriveState.OPERATION_ENABLED: (
        SW_READY_TO_SWITCH_ON | SW_SWITCHED_ON | SW_OPERATION_ENABLED | SW_QUICK_STOP
    ),
    DriveState.QUICK_STOP_ACTIVE: SW_READY_TO_SWITCH_ON | SW_SWITCHED_ON | SW_OPERATION_ENABLED,
    DriveState.FAULT_REACTION_ACTIVE: (
        SW_READY_TO_SWITCH_ON | SW_SWITCHED_ON | SW_OPERATION_ENABLED | SW_FAULT
    ),
    DriveState.FAULT: SW_FAULT,
}
_POWERED = (
    DriveState.READY_TO_SWITCH_ON,
    DriveState.SWITCHED_ON,
    DriveState.OPERATION_ENABLED,
    DriveState.QUICK_STOP_ACTIVE,
)
_MASK = SW_READY_TO_SWITCH_ON | SW_SWITCHED_ON | SW_OPERATION_ENABLED | SW_FAULT
_MASK_SOD = _MASK | SW_SWITCH_ON_DISABLED
_MASK_QS = _MASK_SOD | SW_QUICK_STOP


def state_bits(state: DriveState) -> int:
    """Statusword bits 0-6 that encode `state` (bit 4 voltage enabled when powered)."""
    bits = _STATE_BITS[state]
    if state in _POWERED:
        bits |= SW_VOLTAGE_ENABLED
    return bits


def decode_state(statusword: int) -> DriveState:
    """The state a statusword reports (CiA 402 Table 30 bit patterns)."""
    sw = statusword
    if sw & _MASK_SOD == SW_SWITCH_ON_DISABLED:
        return DriveState.SWITCH_ON_DISABLED
    if sw & _MASK_SOD == 0:
        return DriveState.NOT_READY_TO_SWITCH_ON
    if sw & _MASK_SOD == _MASK:
        return DriveState.FAULT_REACTION_ACTIVE
    if sw & _MASK_SOD == SW_FAULT:
        return DriveState.FAULT
    full = sw & _MASK_QS
    if full == SW_READY_TO_SWITCH_ON | SW_QUICK_STOP:
        return DriveState.READY_TO_SWITCH_ON
    if full == SW_READY_TO_SWITCH_ON | SW_SWITCHED_ON | SW_QUICK_STOP:
        return DriveState.SWITCHED_ON
    if full == _MASK & ~SW_FAULT | SW_QUICK_STOP:
        return DriveState.OPERATION_ENABLED
    if full == _MASK & ~SW_FAULT:
        return DriveState.QUICK_STOP_ACTIVE
    return DriveState.NOT_READY_TO_SWITCH_ON


def next_state(state: DriveState, controlword: int, previous_controlword: int) -> DriveState:
    """Apply one controlword to the state machine (fault reset acts on the 0->1 edge of bit 7)."""
    cw = controlword
    if state is DriveState.FAULT:
        if cw & 0x80 and not previous_controlword & 0x80:
            return DriveState.SWITCH_ON_DISABLED
        return state
    if state in (DriveState.FAULT_REACTION_ACTIVE, DriveState.NOT_READY_TO_SWITCH_ON):
        return state
    if cw & 0x80:  # fault reset outside FAULT: no transition
        return state
    if not cw & 0x02:  # disable voltage
        return DriveState.SWITCH_ON_DISABLED
    if not cw & 0x04:  # quick stop
        if state is DriveState.OPERATION_ENABLED:
            return DriveState.QUICK_STOP_ACTIVE
        if state is DriveState.QUICK_STOP_ACTIVE:
            return state
        return DriveState.SWITCH_ON_DISABLED
    low = cw & 0x0F
    if low & 0x07 == 0x06:  # shutdown
        if state is DriveState.QUICK_STOP_ACTIVE:
            return state
        return DriveState.READY_TO_SWITCH_ON
    if low == 0x07:  # switch on / disable operation
        if state in (DriveState.READY_TO_SWITCH_ON, DriveState.OPERATION_ENABLED):
            return DriveState.SWITCHED_ON
        return state
    if low == 0x0F:  # enable operation (also switch on + enable from ready)
        if state in (DriveState.READY_TO_SWITCH_ON, DriveState.SWITCHED_ON):
            return (
                DriveState.SWITCHED_ON
                if state is DriveState.READY_TO_SWITCH_ON
                else DriveState.OPERATION_ENABLED
            )
        if state is DriveState.QUICK_STOP_ACTIVE:
            return DriveState.OPERATION_ENABLED
        return state
    return state
