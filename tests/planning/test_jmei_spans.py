"""The compiled span builder of stage two against its numpy reference."""

from __future__ import annotations

import numpy as np
import pytest

from cnc_emu.planning.jmei import _build_spans, _reachable_peaks


@pytest.mark.parametrize("seed", range(8))
def test_compiled_spans_equal_the_numpy_reference(monkeypatch, seed: int) -> None:
    """Bells, plain spans (cruise before or after the transition, at the higher or the lower
    speed), spans without room to cruise, spans from rest (the tiny-peak bells) and empty
    spans: the same profile, anchors, slots and durations to the bit."""
    pytest.importorskip("numba")
    from cnc_emu.planning import jit

    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 300))
    s_c = np.concatenate(
        ([0.0], np.cumsum(rng.uniform(0.0, 20.0, n) * (rng.uniform(size=n) > 0.03)))
    )
    v_c = rng.uniform(0.0, 300.0, n + 1)
    v_c[rng.integers(0, n + 1, n // 4)] = 0.0  # rest: tiny-peak bells where the span is long
    am = rng.uniform(500.0, 3000.0, n)
    jm = rng.uniform(5e3, 6e4, n)
    dist = np.diff(s_c)
    top = np.maximum(v_c[:-1], v_c[1:]) * rng.choice([1.0, 1.2, 3.0], n)
    peaks = _reachable_peaks(v_c[:-1], v_c[1:], dist, top, am, jm)
    low = rng.uniform(size=n) < 0.3
    results = []
    for compiled in (True, False):
        monkeypatch.setattr(jit, "HAVE_NUMBA", compiled)
        results.append(_build_spans(s_c, v_c, peaks, am, jm, low))
    (pa, aa, ra, da), (pb, ab, rb, db) = results
    for name in ("t", "s", "v", "a", "j"):
        assert np.array_equal(getattr(pa, name), getattr(pb, name)), name
    assert np.array_equal(aa, ab) and np.array_equal(ra, rb) and np.array_equal(da, db)
    # the cases occur: bells, cruising spans, tiny-peak bells from rest
    bell = peaks > np.maximum(v_c[:-1], v_c[1:]) * (1 + 1e-12) + 1e-12
    assert np.any(bell) and np.any(~bell)
    assert np.any((np.minimum(v_c[:-1], v_c[1:]) == 0.0) & low & (dist > 5.0))


@pytest.mark.parametrize("pieces", [None, "some"])
def test_compiled_probe_equals_the_numpy_reference(monkeypatch, pieces) -> None:
    """probe_profile's samples (all pieces, or some with their durations given) by the numba
    kernel and by numpy: the same to the bit."""
    pytest.importorskip("numba")
    from cnc_emu.planning import jit
    from cnc_emu.planning.jmei import jmei, probe_profile

    gs = np.linspace(0.0, 100.0, 301)
    gv = 100.0 + 80.0 * np.sin(gs / 7.0)
    gv[0] = gv[-1] = 0.0
    prof = jmei(gs, gv, 2000.0, 20000.0).profile
    dt = np.diff(prof.t)
    sel = None if pieces is None else np.arange(1, prof.pieces, 3)
    kw = {} if pieces is None else {"dt": dt, "pieces": sel}
    out = []
    for compiled in (True, False):
        monkeypatch.setattr(jit, "HAVE_NUMBA", compiled)
        out.append(probe_profile(prof, gs, per_interval=4, min_per_piece=5, **kw))
    assert len(out[0][0]) > 4 * len(gs) // 2
    for x, y in zip(*out):
        assert np.array_equal(x, y)
