"""Lazily compiled numba kernels for the planners' scalar loops.

numba is imported on a kernel's first call, not with the package (``cache=True``: compiled once
per installation). Every kernel has a plain Python/numpy reference next to it that does the same
float operations (no fastmath), used when numba is missing and by the tests that compare them.
"""

from __future__ import annotations

import importlib.util
from collections.abc import Callable
from typing import Any

HAVE_NUMBA = importlib.util.find_spec("numba") is not None


def lazy_njit(fn: Callable[..., Any]) -> Callable[..., Any]:
    """``fn`` compiled with ``numba.njit(cache=True, nogil=True, error_model="numpy")`` on its
    first call (a float division by zero gives inf or NaN, as in the numpy reference, instead of
    raising ZeroDivisionError)."""
    compiled: list[Any] = []

    def call(*args: Any) -> Any:
        if not compiled:
            from numba import njit

            compiled.append(njit(cache=True, nogil=True, error_model="numpy")(fn))
        return compiled[0](*args)

    call.__name__ = fn.__name__
    call.__doc__ = fn.__doc__
    return call
