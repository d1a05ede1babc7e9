"""One error root for the whole project; each package raises its own subclass of it."""

from __future__ import annotations


class CncEmuError(Exception):
    """Root of every error cnc-emu raises on purpose."""


class ConfigError(CncEmuError, ValueError):
    """A machine configuration or scenario file is invalid; names the file and the key."""

    def __init__(self, message: str, *, file: str | None = None, key: str | None = None) -> None:
        self.file = file
        self.key = key
        self.message = message
        where = ""
        if file:
            where += f"{file}: "
        if key:
            where += f"{key}: "
        super().__init__(where + message)


class GcodeError(CncEmuError, ValueError):
    """A G-code program is invalid. `str(err)` is `FILE:LINE:COL: message`."""

    def __init__(
        self, message: str, *, file: str = "<string>", line: int = 0, col: int = 0
    ) -> None:
        self.message = message
        self.file = file
        self.line = line
        self.col = col
        super().__init__(f"{file}:{line}:{col}: {message}")


class GeometryError(CncEmuError, ValueError):
    """A curve is degenerate (zero length, bad knots, non-positive weights, ...)."""


class PluginError(CncEmuError, LookupError):
    """A planner or mapper name is not registered, or a plugin failed to load."""


class PlanningError(CncEmuError, RuntimeError):
    """A planner failed, or its output violates the FeedProfile contract."""


class PlanningWarning(UserWarning):
    """A planner result that holds but did not reach its own target (e.g. an axis check that
    did not converge); the run-time limit verifier measures what the setpoints do."""


class LimitViolationError(CncEmuError, RuntimeError):
    """A run with ``--strict-limits`` stopped because a setpoint broke a machine limit."""


class InfeasibleError(PlanningError):
    """The limit set admits no motion (for example a zero or negative bound)."""


class InterpolationError(CncEmuError, RuntimeError):
    """The interpolator could not produce a valid setpoint."""


class LinkError(CncEmuError, ConnectionError):
    """The CAN or serial link failed, or a drive stopped answering."""


class DriveFaultError(CncEmuError, RuntimeError):
    """A drive reported a fault (following error, emergency) and the run was stopped."""
