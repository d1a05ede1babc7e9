"""Shared curves and paths for the interpolation tests (built here, not from samples)."""

import numpy as np

from cnc_emu.geometry import Nurbs


def star_nurbs(weight: float = 3.0) -> Nurbs:
    """A closed degree-3 rational star: sharp, strongly non-arc-length parametrized."""
    ang = np.linspace(0, 2 * np.pi, 11)[:-1]
    r = np.where(np.arange(10) % 2 == 0, 50.0, 20.0)
    pts = np.c_[r * np.cos(ang), r * np.sin(ang), np.linspace(0, 5, 10)]
    pts = np.vstack([pts, pts[:1]])
    n = len(pts)
    kv = np.concatenate([[0] * 3, np.linspace(0, 1, n - 2), [1] * 3])
    w = np.ones(n)
    w[::2] = weight
    return Nurbs(3, kv, pts, w)
