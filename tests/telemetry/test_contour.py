"""Contour error: exact distance to the setpoint polyline (brute-force oracle) and to the exact
programmed path (closed-form distance to an arc)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cnc_emu.telemetry.contour import contour_errors, polyline_distances, segment_distances


def _brute(poly: np.ndarray, pts: np.ndarray) -> np.ndarray:
    a, b = poly[:-1], poly[1:]
    out = []
    for p in pts:
        ab = b - a
        den = np.einsum("ij,ij->i", ab, ab)
        t = np.where(den > 0, np.einsum("ij,ij->i", p - a, ab) / np.where(den > 0, den, 1), 0)
        t = np.clip(t, 0, 1)
        out.append(np.min(np.linalg.norm(p - (a + t[:, None] * ab), axis=1)))
    return np.array(out)


def test_square_known_distances():
    sq = np.array([[0, 0, 0], [10, 0, 0], [10, 10, 0], [0, 10, 0], [0, 0, 0]], dtype=float)
    pts = np.array([[5, 1, 0], [11, 5, 0], [5, 5, 3], [12, 12, 0], [5, -2, 0]], dtype=float)
    d = polyline_distances(sq, pts)
    assert np.allclose(d, [1, 1, np.hypot(5, 3), np.hypot(2, 2), 2])


@settings(derandomize=True, max_examples=30, deadline=None)
@given(
    n=st.integers(2, 60),
    m=st.integers(1, 80),
    seed=st.integers(0, 2**31 - 1),
    repeat=st.booleans(),
)
def test_matches_brute_force(n, m, seed, repeat):
    rng = np.random.default_rng(seed)
    poly = np.cumsum(rng.normal(0, 1, (n, 3)), axis=0)
    if repeat:  # dwell: repeated vertices (zero-length segments)
        poly = np.repeat(poly, 3, axis=0)
    pts = poly[rng.integers(0, len(poly), m)] + rng.normal(0, 0.5, (m, 3))
    assert np.allclose(polyline_distances(poly, pts), _brute(poly, pts), atol=1e-12)


def test_far_from_its_own_period_is_still_exact():
    t = np.linspace(0, 2 * np.pi, 4000)
    poly = np.stack([50 * np.cos(t), 30 * np.sin(3 * t), 0 * t], axis=1)
    pts = poly[::-7] + 0.01  # reversed order: the period window gives no useful bound
    d = polyline_distances(poly, pts)
    assert np.allclose(d, _brute(poly, pts[: len(d)]), atol=1e-12)


def test_contour_errors_accepts_setpoints_object():
    class Sp:
        xyz = np.array([[0.0, 0, 0], [1.0, 0, 0]])

    d = contour_errors(None, Sp(), np.array([[0.5, 0.2, 0.0]]))
    assert np.allclose(d, [0.2])


def test_segment_distances_against_a_bounded_minimization():
    """Point-to-segment distance (shared by chord and contour error) against scipy's minimizer."""
    from scipy.optimize import minimize_scalar

    rng = np.random.default_rng(3)
    a = rng.normal(size=(4, 1, 3))
    b = a + rng.normal(size=(4, 1, 3))
    b[0] = a[0]  # a degenerate segment is a point
    p = rng.normal(size=(4, 6, 3)) * 2
    d = segment_distances(p, a, b)
    assert d.shape == (4, 6)
    for g in range(4):
        for k in range(6):

            def dist(t, g=g, k=k):
                return float(np.linalg.norm(p[g, k] - (a[g, 0] + t * (b[g, 0] - a[g, 0]))))

            ref = minimize_scalar(
                dist, bounds=(0.0, 1.0), method="bounded", options={"xatol": 1e-12}
            )
            best = min(ref.fun, dist(0.0), dist(1.0))
            assert abs(d[g, k] - best) <= 1e-9, (g, k, p[g, k], a[g, 0], b[g, 0])


def _path(text: str):
    from cnc_emu.config import load_machine
    from cnc_emu.controller import load_path
    from cnc_emu.gcode import parse_string

    machine = load_machine("default")
    return load_path(parse_string(text, machine=machine), machine)


@settings(max_examples=20, deadline=None, print_blob=True)
@given(
    phi=st.floats(0.05, 3.0),
    d=st.floats(-0.2, 0.2),
    z=st.floats(-0.1, 0.1),
)
def test_exact_path_distance_to_an_arc(phi, d, z):
    """Points at radius R + d beside a G2 arc: the distance is hypot(d, z), exactly."""
    from cnc_emu.telemetry.contour import path_distances

    path = _path("G21 G90 G17\nG0 X10 Y0 Z0\nG3 X-10 Y0 I-10 J0 F600\nM2\n")
    r = 10.0 + d
    q = np.array([[r * np.cos(phi), r * np.sin(phi), z]])
    got = path_distances(path, q)[0]
    assert abs(got - np.hypot(d, z)) < 1e-9, f"phi={phi} d={d} z={z}"


def test_exact_path_is_not_the_setpoint_polyline():
    """Between two coarse setpoints on an arc the polyline cuts inside; the path does not."""
    path = _path("G21 G90 G17\nG0 X10 Y0 Z0\nG3 X-10 Y0 I-10 J0 F600\nM2\n")
    sp = np.array([[10 * np.cos(a), 10 * np.sin(a), 0.0] for a in np.linspace(0, np.pi, 7)])
    mid = np.array([[10 * np.cos(np.pi / 12), 10 * np.sin(np.pi / 12), 0.0]])  # on the arc
    assert contour_errors(path, sp, mid)[0] < 1e-9
    assert contour_errors(None, sp, mid)[0] > 0.05  # the chord's sagitta


def test_contour_error_is_to_the_segments_the_run_ran_on():
    """A run stopped on the first segment is measured against it and its neighbour, not against
    a later segment it never reached (which passes through the point)."""
    path = _path("G21 G90 G61\nG0 X0 Y0 Z0\nG1 X10 F600\nG1 Y2\nG1 X0\nG1 Y4\nM2\n")
    first = [i for i, sg in enumerate(path.segments) if sg.line == 3][0]

    class Ran:
        xyz = np.array([[1.0, 0.0, 0.0], [2.0, 0.0, 0.0]])
        segment = np.array([first, first])

    q = np.array([[0.0, 2.0, 0.0]])  # on the third G1, 2 mm beside the first
    assert contour_errors(path, Ran(), q)[0] == pytest.approx(2.0, abs=1e-9)
    assert contour_errors(path, Ran.xyz, q)[0] < 1e-9  # no segment column: the whole path
