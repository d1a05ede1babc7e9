"""The link: setpoints to CiA 402 drives over a python-can bus, and feedback back.

Public API::

    from cnc_emu.link import open_link, LinkSpec, parse_link_spec, parse_inject
    from cnc_emu.link.master import CspMaster, PeriodFeedback, LinkStats, FaultKind

Links: ``virtual`` (in-process drives), ``virtual:NAME``, ``socketcan:IFACE``, ``slcan:PORT``,
``serial-pty`` (drives in a separate process on a pseudo-terminal, slcan protocol), ``none``.
See `cnc_emu.link.master` for the per-period protocol, clocks and fault detection,
`cnc_emu.link.servo` for the real-time servo process and its shared-memory setpoint ring, and
`cnc_emu.link.capacity` for the link budget checked before start.
"""

from cnc_emu.link.spec import (
    InjectSpec,
    LinkKind,
    LinkSpec,
    TimedNode,
    parse_inject,
    parse_link_spec,
)
from cnc_emu.link.transport import Link, open_link

__all__ = [
    "InjectSpec",
    "Link",
    "LinkKind",
    "LinkSpec",
    "TimedNode",
    "open_link",
    "parse_inject",
    "parse_link_spec",
]
