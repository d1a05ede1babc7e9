"""cnc-emu: a CNC controller emulator.

G-code (RS274/NGC, Fanuc G6.2 and LinuxCNC G5.2 NURBS) -> curves -> feed planning plugins ->
fixed-period interpolation -> CiA 402 drives over a CAN or serial link -> telemetry.
"""

__version__ = "0.1.0"
