"""jmei's limiting points: the flat stretch of the bound around a crossing, found in chunks."""

from __future__ import annotations

import numpy as np
import pytest

from cnc_emu.planning.jmei import _flat_end


def _walk(gv: list[float], k: int, lim: float, step: int) -> int:
    """The point-by-point walk (the reference)."""
    i = k
    while 0 <= i + step < len(gv) and gv[i + step] <= lim:
        i += step
    return i


@pytest.mark.parametrize("seed", range(6))
def test_flat_end_equals_the_point_by_point_walk(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 700))
    # plateaus of every length (longer than a chunk too) between rises
    gv = np.repeat(rng.uniform(0, 10, size=n // 40 + 1), rng.integers(1, 200, size=n // 40 + 1))
    gv = gv[:n] if len(gv) >= n else np.concatenate((gv, np.full(n - len(gv), 3.0)))
    gv[rng.integers(0, n, size=n // 10)] *= 0.5
    for k in rng.integers(0, n, size=40).tolist():
        lim = float(gv[k]) * (1.0 + 1e-3)
        for step in (-1, 1):
            got = _flat_end(gv, k, lim, step, chunk=int(rng.integers(1, 80)))
            assert got == _walk(gv.tolist(), k, lim, step), (seed, k, step)
