"""Plugin registry: names resolved from entry points, one resolver, specific errors.

Importing this module loads no plugin; a name is imported only when it is resolved.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from importlib.metadata import entry_points
from typing import Any

from cnc_emu.errors import PluginError

PLANNER_GROUP = "cnc_emu.planners"
MAPPER_GROUP = "cnc_emu.mappers"

# Registered at run time (tests, notebooks) without an installed distribution.
_EXTRA: dict[str, dict[str, Any]] = {PLANNER_GROUP: {}, MAPPER_GROUP: {}}


@dataclass(frozen=True, slots=True)
class PluginInfo:
    name: str
    group: str
    origin: str  # distribution name, or "runtime"
    target: str  # module:attr
    description: str


def register(group: str, name: str, obj: Any) -> None:
    """Register a plugin class at run time (for tests and embedding)."""
    _EXTRA.setdefault(group, {})[name] = obj


def unregister(group: str, name: str) -> None:
    _EXTRA.get(group, {}).pop(name, None)


_EPS_CACHE: dict[tuple[str, tuple[str, ...]], dict[str, Any]] = {}


def _eps(group: str) -> dict[str, Any]:
    """The entry points of ``group`` (scanning the installed distributions takes ~16 ms, so
    the answer is kept for as long as ``sys.path`` is the same)."""
    key = (group, tuple(sys.path))
    if key not in _EPS_CACHE:
        _EPS_CACHE[key] = {ep.name: ep for ep in entry_points(group=group)}
    return _EPS_CACHE[key]


def names(group: str) -> list[str]:
    return sorted(set(_eps(group)) | set(_EXTRA.get(group, {})))


def resolve(group: str, name: str) -> Any:
    """The plugin class registered under ``name`` in ``group``; PluginError lists known names."""
    if name in _EXTRA.get(group, {}):
        return _EXTRA[group][name]
    eps = _eps(group)
    if name not in eps:
        kind = group.rsplit(".", 1)[-1].rstrip("s")
        raise PluginError(f"unknown {kind} {name!r} (known: {', '.join(names(group))})")
    try:
        return eps[name].load()
    except Exception as exc:  # a broken third-party plugin must not crash the host
        raise PluginError(f"plugin {name!r} failed to load: {exc}") from exc


def describe(group: str) -> list[PluginInfo]:
    """Every plugin of ``group`` with its origin and first docstring line."""
    out: list[PluginInfo] = []
    eps = _eps(group)
    for name in names(group):
        if name in _EXTRA.get(group, {}):
            obj: Any = _EXTRA[group][name]
            origin, target = "runtime", f"{obj.__module__}:{obj.__qualname__}"
        else:
            ep = eps[name]
            origin = ep.dist.name if ep.dist is not None else "?"
            target = ep.value
            try:
                obj = ep.load()
            except Exception as exc:
                out.append(PluginInfo(name, group, origin, target, f"(failed to load: {exc})"))
                continue
        doc = (getattr(obj, "description", None) or obj.__doc__ or "").strip().splitlines()
        out.append(PluginInfo(name, group, origin, target, doc[0] if doc else ""))
    return out
