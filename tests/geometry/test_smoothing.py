"""Corner smoothing under G64: blends, collinear merges and fitted splines.

Every check measures the produced curves independently: dense samples of the curve against the
programmed polyline (point-to-segment distances written here), curvature from finite differences
of positions where it matters, and continuity of position, tangent and curvature vector at joins.
"""

import math

import numpy as np
import pytest
from hypothesis import given, seed, settings
from hypothesis import strategies as st

from cnc_emu.config import load_machine
from cnc_emu.errors import ConfigError
from cnc_emu.gcode import parse_string
from cnc_emu.geometry import Arc, Line, Path, compress
from cnc_emu.geometry.blend import BezierCurve, g2_blend
from cnc_emu.geometry.compress import FittedSpline, fit_polyline
from cnc_emu.geometry.curves import s_derivatives
from cnc_emu.geometry.smoothing import corner_blend


def seg_dist(x: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Distance from each point of x to the polyline poly (brute force)."""
    a, b = poly[:-1], poly[1:]
    ab = b - a
    ap = x[:, None, :] - a[None]
    t = np.clip(np.sum(ap * ab[None], axis=2) / np.sum(ab * ab, axis=1)[None], 0.0, 1.0)
    r = ap - t[..., None] * ab[None]
    return np.sqrt(np.min(np.sum(r * r, axis=2), axis=1))


def frame(curve, u):
    d = curve.derivatives(np.array([u]), 3)
    c1, c2, _ = s_derivatives(d)
    return d[0][0], c1[0], c2[0]


def assert_g2(a, b, tol_p=1e-9, tol_t=1e-7, tol_k=1e-5):
    pa, ta, ka = frame(a, a.interval[1])
    pb, tb, kb = frame(b, b.interval[0])
    assert np.linalg.norm(pa - pb) < tol_p
    assert np.linalg.norm(ta - tb) < tol_t
    assert np.linalg.norm(ka - kb) < tol_k * max(1.0, np.linalg.norm(ka))


@seed(1010)
@settings(max_examples=60, deadline=None)
@given(
    turn=st.floats(2.0, 165.0),
    la=st.floats(0.005, 30.0),
    lb=st.floats(0.005, 30.0),
    tol=st.sampled_from([0.001, 0.01, 0.1]),
)
def test_line_line_blend_stays_within_tolerance_and_is_g2(turn, la, lb, tol):
    th = math.radians(turn)
    q = np.array([1.0, 2.0, 3.0])
    p0 = q - la * np.array([1.0, 0.0, 0.0])
    p2 = q + lb * np.array([math.cos(th), math.sin(th), 0.0])
    a, b = Line(p0, q), Line(q, p2)
    bl = corner_blend(a, b, tol, 0.5 * la, 0.5 * lb)
    assert bl is not None, (turn, la, lb, tol)
    assert bl.trim_a <= 0.5 * la + 1e-12 and bl.trim_b <= 0.5 * lb + 1e-12
    x = bl.curve(np.linspace(0.0, 1.0, 2001))
    assert np.all(np.isfinite(x))
    dev = seg_dist(x, np.array([p0, q, p2]))
    assert dev.max() <= tol * (1 + 1e-9), (turn, la, lb, tol, dev.max())
    ta = Line(p0, q - bl.trim_a * a.direction)
    tb = Line(q + bl.trim_b * b.direction, p2)
    assert_g2(ta, bl.curve)
    assert_g2(bl.curve, tb)


def test_arc_line_blend_matches_the_arc_curvature():
    arc = Arc((10, 0, 0), (0, 10, 0), (0, 0, 0), turns=1)  # quarter circle, ends going -x
    line = Line((0, 10, 0), (0, 20, 0))  # leaves going +y: a 90° corner
    bl = corner_blend(arc, line, 0.02, 0.5 * arc.length, 5.0)
    assert bl is not None
    from cnc_emu.geometry.smoothing import trim

    ta = trim(arc, 0.0, arc.length - bl.trim_a)
    assert isinstance(ta, Arc)
    assert np.allclose(ta.end, bl.curve.start, atol=1e-9)
    assert_g2(ta, bl.curve)
    # deviation against the arc itself (dense) and the line
    ua = np.linspace(0, arc.length, 20001)
    poly = np.vstack([arc(ua), line(np.array([line.length]))])
    dev = seg_dist(bl.curve(np.linspace(0, 1, 1001)), poly)
    assert dev.max() <= 0.02 * (1 + 1e-6)


def test_reversal_and_degenerate_corners_are_not_blended():
    a, b = Line((0, 0, 0), (10, 0, 0)), Line((10, 0, 0), (0, 0.0001, 0))  # 179.999°
    assert corner_blend(a, b, 0.1, 5.0, 5.0) is None
    assert corner_blend(a, Line((10, 0, 0), (10, 10, 0)), 0.0, 5.0, 5.0) is None
    assert corner_blend(a, Line((10, 0, 0), (10, 10, 0)), 0.1, 1e-9, 5.0) is None


def test_bezier_derivatives_match_finite_differences():
    rng = np.random.default_rng(7)
    c = BezierCurve(rng.normal(size=(6, 3)))
    u = np.linspace(0.1, 0.9, 9)
    h = 1e-5
    d = c.derivatives(u, 3)
    for k in range(1, 4):
        fd = (c.derivatives(u + h, 3)[k - 1] - c.derivatives(u - h, 3)[k - 1]) / (2 * h)
        assert np.allclose(d[k], fd, rtol=1e-5, atol=1e-5)
    assert np.allclose(c(np.array([0.0, 1.0])), c.points[[0, -1]])


def test_g2_blend_hermite_data():
    pa, pb = np.array([0.0, 0, 0]), np.array([1.0, 1, 0])
    ta, tb = np.array([1.0, 0, 0]), np.array([0.0, 1, 0])
    ka, kb = np.array([0.0, 0.3, 0]), np.array([-0.2, 0, 0])
    c = g2_blend(pa, ta, ka, pb, tb, kb, 1.3)
    _, t0, k0 = frame(c, 0.0)
    _, t1, k1 = frame(c, 1.0)
    assert np.allclose(t0, ta) and np.allclose(t1, tb)
    assert np.allclose(k0, ka, atol=1e-9) and np.allclose(k1, kb, atol=1e-9)


@seed(2020)
@settings(max_examples=25, deadline=None)
@given(
    radius=st.floats(2.0, 50.0),
    sweep=st.floats(0.5, 5.5),
    n=st.integers(5, 300),
    noise=st.floats(0.0, 0.004),
    tol=st.sampled_from([0.005, 0.02, 0.1]),
)
def test_fitted_spline_within_tolerance_exact_ends_and_c2(radius, sweep, n, noise, tol):
    rng = np.random.default_rng(n)
    th = np.linspace(0.0, sweep, n + 1)
    pts = np.column_stack([radius * np.cos(th), radius * np.sin(th), 0.1 * th])
    pts[1:-1] += rng.normal(scale=noise, size=(n - 1, 3))
    fit = fit_polyline(pts, tol)
    if fit is None:  # allowed: the run then stays as its lines
        return
    assert isinstance(fit, FittedSpline)
    u = np.linspace(0.0, 1.0, 40 * n + 1)
    x = fit(u)
    assert np.allclose(x[0], pts[0], atol=1e-12) and np.allclose(x[-1], pts[-1], atol=1e-12)
    dev = seg_dist(x, pts)
    assert dev.max() <= tol * 1.001, (radius, sweep, n, noise, tol, dev.max())
    # C²: the curvature vector is continuous across every inner knot
    for kn in np.unique(fit.knots[4:-4])[:20]:
        _, _, kl = frame(fit, kn - 1e-9)
        _, _, kr = frame(fit, kn + 1e-9)
        assert np.linalg.norm(kl - kr) < 1e-4 * max(1.0, np.linalg.norm(kl))


ZIGZAG = """G21 G90 G64 P0.05
G0 X0 Y0 Z0
G1 X10 F3000
G1 Y0.001
G1 X0.0005 Y0.001
G1 X0.0005 Y0.002
G1 X10 Y0.002
G1 X0 Y0.002
G1 X0 Y5
G1 X0 Y5
M2
"""


@pytest.mark.parametrize("mode", ["blend", "compress"])
def test_tiny_moves_and_reversals_stay_finite_and_within_tolerance(mode):
    m = load_machine("default")
    path = Path.from_program(parse_string(ZIGZAG, "zz.ngc", m), m, smoothing=mode)
    poly = np.array([[0, 0, 0], [10, 0, 0], [10, 0.001, 0], [0.0005, 0.001, 0]])
    poly = np.vstack([poly, [[0.0005, 0.002, 0], [10, 0.002, 0], [0, 0.002, 0], [0, 5, 0]]])
    for seg in path.segments:
        c = seg.curve
        x = c(np.linspace(*c.interval, 200))
        assert np.all(np.isfinite(x))
        assert seg_dist(x, poly).max() <= 0.05 * (1 + 1e-9)
    # the 180° reversal at X10 Y0.002 → X0 stays a stop
    assert any(j.stop and j.turn_angle > math.radians(179) for j in path.junctions)
    for i in range(len(path.junctions)):
        a, b = path.segments[i].curve, path.segments[i + 1].curve
        assert np.linalg.norm(a.end - b.start) < 1e-9


def test_smoothing_off_leaves_the_programmed_moves():
    m = load_machine("default")
    prog = parse_string(ZIGZAG, "zz.ngc", m)
    off = Path.from_program(prog, m, smoothing="off")
    assert all(isinstance(s.curve, Line) for s in off.segments)
    assert off.extras["smoothing"]["blends"] == 0
    bl = Path.from_program(prog, m, smoothing="blend")
    assert bl.extras["smoothing"]["blends"] > 0
    assert bl.length < off.length


def test_exact_stop_modes_are_not_blended():
    m = load_machine("default")
    src = "G21 G90 G61\nG0 X0 Y0 Z0\nG1 X10 F3000\nG1 Y10\nG1 X0\nM2\n"
    path = Path.from_program(parse_string(src, "s.ngc", m), m, smoothing="compress")
    assert len(path.segments) == 3 and all(j.stop for j in path.junctions)


def test_smoothing_mode_in_the_machine_toml(tmp_path):
    from cnc_emu.config import load_machine as lm

    text = (tmp_path / "m.toml").as_posix()
    base = open(__import__("cnc_emu.presets", fromlist=["x"]).__path__[0] + "/default.toml").read()
    (tmp_path / "m.toml").write_text(base + '\n[planning]\nsmoothing = "blend"\n')
    assert lm(text).planning.smoothing == "blend"
    (tmp_path / "m.toml").write_text(base + '\n[planning]\nsmoothing = "spline"\n')
    with pytest.raises(ConfigError, match="planning.smoothing"):
        lm(text)


def test_g64_q_sets_the_merge_and_q0_keeps_every_move():
    m = load_machine("default")
    body = "G0 X0 Y0 Z0\nG1 X1 F3000\nX2 Y0.001\nX3\nX4 Y0.002\nX5\nM2\n"
    merged = Path.from_program(
        parse_string("G21 G90 G64 P0.05\n" + body, "q.ngc", m), m, smoothing="blend"
    )
    assert merged.extras["smoothing"]["merged_moves"] == 5 and len(merged) == 1
    tight = Path.from_program(
        parse_string("G21 G90 G64 P0.05 Q0.0001\n" + body, "q.ngc", m), m, smoothing="blend"
    )
    assert tight.extras["smoothing"]["merged_moves"] < 5  # Q below the 0.001 mm bumps
    assert len(tight) > len(merged)
    for mode in ("blend", "compress"):
        kept = Path.from_program(
            parse_string("G21 G90 G64 P0.05 Q0\n" + body, "q.ngc", m), m, smoothing=mode
        )
        sm = kept.extras["smoothing"]
        assert sm["merged_moves"] == 0 and sm["fitted_moves"] == 0 and sm["blends"] == 4


def _polyline_of(src: str) -> np.ndarray:
    m = load_machine("default")
    off = Path.from_program(parse_string(src, "p.ngc", m), m, smoothing="off")
    return np.vstack([off.segments[0].curve.start] + [s.curve.end for s in off.segments])


def _max_deviation(path: Path, poly: np.ndarray) -> float:
    return max(
        float(seg_dist(s.curve(np.linspace(*s.curve.interval, 400)), poly).max())
        for s in path.segments
    )


# two moves too few for a spline, a 0.0006 mm kink between them, between long lines
LEFTOVER = "G21 G90 G64 P0.01\nG0 X0 Y0 Z0\nG1 X10 F3000\nX10.3 Y0.0006\nX10.6\nX10.6 Y10\nM2\n"


def test_compress_merges_near_collinear_moves_no_spline_fits():
    m = load_machine("default")
    path = Path.from_program(parse_string(LEFTOVER, "l.ngc", m), m, smoothing="compress")
    assert path.extras["smoothing"]["merged_moves"] == 2
    assert path.extras["smoothing"]["fitted_moves"] == 0
    assert _max_deviation(path, _polyline_of(LEFTOVER)) <= 0.01


# a 0.04 mm move between two 31° corners (a corner cluster), inside one G1 run
CLUSTER = "G21 G90 G64 P0.02\nG0 X0 Y0 Z0\nG1 X4 F3000\nX4.03 Y0.03\nX8 Y0.06\nM2\n"


def test_a_short_move_between_two_corners_becomes_one_blend(monkeypatch):
    import cnc_emu.geometry.smoothing as sm

    m = load_machine("default")
    prog = parse_string(CLUSTER, "c.ngc", m)
    poly = _polyline_of(CLUSTER)

    def peak_jerk(path: Path) -> float:
        peaks = []
        for s in path.segments:
            d = s.curve.derivatives(np.linspace(*s.curve.interval, 2001), 3)
            peaks.append(np.linalg.norm(s_derivatives(d)[2], axis=1).max())
        return float(max(peaks))

    one = Path.from_program(prog, m, smoothing="blend")
    kinds = [type(s.curve).__name__ for s in one.segments]
    assert kinds == ["Line", "BezierCurve", "Line"], kinds
    assert _max_deviation(one, poly) <= 0.02
    assert_g2(one.segments[0].curve, one.segments[1].curve)
    assert_g2(one.segments[1].curve, one.segments[2].curve)
    monkeypatch.setattr(sm, "CLUSTER_MOVES", 0)
    two = Path.from_program(prog, m, smoothing="blend")
    assert [type(s.curve).__name__ for s in two.segments].count("BezierCurve") == 2
    assert peak_jerk(one) < 0.5 * peak_jerk(two)


# a 0.008 mm move after an 8 mm line, then a 62° climb (3D_Chips has 55 of these)
TINY_AFTER_LONG = (
    "G21 G90 G64 P0.1\nG0 X0 Y0 Z0\nG1 Y8 F3000\nY8.008 Z0.002\nY8.094 Z0.36\nY8.3 Z1.2\n"
    "Y8.6 Z2.3\nY9 Z3.4\nM2\n"
)


@pytest.mark.parametrize("lazy", [False, True])
def test_a_tiny_move_next_to_a_long_line_is_merged_into_it(lazy):
    from cnc_emu.geometry.lazy_path import LazyPath

    m = load_machine("default")
    prog = parse_string(TINY_AFTER_LONG, "t.ngc", m)
    path = (LazyPath if lazy else Path).from_program(prog, m, smoothing="compress")
    segs = [path.segments[i] for i in range(len(path))]
    kinds = [type(s.curve).__name__ for s in segs]
    assert kinds == ["Line", "BezierCurve", "SubCurve"], kinds  # one blend, not two 8 µm ones
    if not lazy:
        assert path.extras["smoothing"]["merged_moves"] == 2
    assert segs[1].curve.length > 0.1
    poly = _polyline_of(TINY_AFTER_LONG)
    for s in segs:
        assert seg_dist(s.curve(np.linspace(*s.curve.interval, 400)), poly).max() <= 0.1


def test_sub_curve_speed_is_the_norm_of_its_first_derivative() -> None:
    """SubCurve.speed asks the base curve's own pass (the NURBS' compiled one), clipped to the
    piece: the same values as the norm of the piece's first derivative."""
    from cnc_emu.geometry import Nurbs
    from cnc_emu.geometry.smoothing import SubCurve

    rnd = np.random.default_rng(3)
    base = Nurbs(
        5,
        np.concatenate((np.zeros(6), np.sort(rnd.uniform(0, 1, 7)), np.ones(6))),
        rnd.uniform(-5, 5, size=(13, 3)),
    )
    sub = SubCurve(base, 0.2, 0.7)
    u = np.linspace(0.1, 0.8, 301)  # outside the piece too: clipped to its ends
    want = np.linalg.norm(sub.derivatives(u, 1)[1], axis=1)
    np.testing.assert_allclose(sub.speed(u), want, rtol=1e-14, atol=0.0)
    assert sub.speed(np.array([0.1]))[0] == sub.speed(np.array([0.2]))[0]


def _run_points(seed: int, n: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    th = np.linspace(0.0, rng.uniform(0.5, 4.0), n + 1)
    r = rng.uniform(3.0, 40.0)
    pts = np.column_stack([r * np.cos(th), r * np.sin(th), rng.uniform(-0.2, 0.2) * th])
    pts[1:-1] += rng.normal(scale=rng.uniform(0.0, 0.002), size=(n - 1, 3))
    return pts


def test_compiled_fit_is_the_numpy_fit_bit_for_bit(monkeypatch):
    """The compiled deviation and normal-equation kernels give the numpy form's fits (same
    control points, deviations and samples)."""
    from cnc_emu.geometry import compress, deboor

    if not deboor.HAVE_NUMBA:
        pytest.skip("numba not installed")
    runs = [(_run_points(seed, n), tol) for seed, n in enumerate((5, 9, 30, 120, 400))
            for tol in (0.005, 0.05)]  # fmt: skip
    fast = [compress._fit_polyline(p, tol) for p, tol in runs]
    monkeypatch.setattr(deboor, "HAVE_NUMBA", False)
    monkeypatch.setattr(compress, "HAVE_NUMBA", False)
    slow = [compress._fit_polyline(p, tol) for p, tol in runs]
    assert sum(f is not None for f in fast) >= 5
    for f, s in zip(fast, slow):
        assert (f is None) == (s is None)
        if f is not None:
            assert np.array_equal(f.points, s.points) and np.array_equal(f.knots, s.knots)
            assert f.deviation == s.deviation and np.array_equal(f._dev, s._dev)
            assert np.array_equal(f._dev_u, s._dev_u)


def test_polyline_distance_kernel_matches_segment_distances():
    from cnc_emu.geometry import deboor
    from cnc_emu.geometry.compress import _deviation_reference

    if not deboor.HAVE_NUMBA:
        pytest.skip("numba not installed")
    rng = np.random.default_rng(3)
    pts = np.cumsum(rng.normal(size=(40, 3)), axis=0)
    pts[7] = pts[6]  # a degenerate interval (a point)
    seg = rng.integers(0, 39, 3000)
    x = pts[seg] + rng.normal(scale=0.5, size=(3000, 3))
    got = deboor.polyline_distances(x, seg, pts, 2)
    ref = _deviation_reference(x, seg, pts)
    # the same float operations (to the last bit where numpy's einsum sums as it does here)
    assert np.allclose(got, ref, rtol=1e-15, atol=1e-15)


def test_a_repeated_run_gets_the_same_fit_object():
    from cnc_emu.geometry import compress

    pts = _run_points(11, 40)
    a = fit_polyline(pts, 0.05)
    assert a is not None
    assert fit_polyline(pts.copy(), 0.05) is a
    assert fit_polyline(pts, 0.04) is not a
    assert len(compress._fit_cache) <= compress.FIT_CACHE_SIZE


def _lobed_run(seed: int) -> np.ndarray:
    """A closed-ish lobed curve as CAM-like chords of very different lengths (0.1–0.7 mm, up to
    9° turns, sagging by up to ~0.6 of a 0.02 mm tolerance), its depth following arc length."""
    rng = np.random.default_rng(seed)
    th = np.cumsum(rng.uniform(0.01, 0.06, 120))
    a, ph = rng.uniform(0.0, 0.2, 4), rng.uniform(0.0, 6.3, 4)
    r = 8.0 * (1 + sum(a[i] * np.sin((i + 2) * th + ph[i]) for i in range(4)))
    xy = np.column_stack([r * np.cos(th), r * np.sin(th)])
    sl = np.concatenate(([0.0], np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))))
    return np.column_stack([xy, -0.2 - 0.4 * (1 + np.sin(6.0 * sl / sl[-1]))])


def test_irregular_chords_are_fitted_with_two_spans_per_move(monkeypatch):
    """One uniform span per move cannot follow chords of very different lengths within the
    tolerance; the compressor then fits the run with two spans per move instead of splitting
    it at its sharpest turns into pieces with corner blends between (which hold the feed far
    lower)."""
    pts = _lobed_run(4)
    tol = 0.02
    assert fit_polyline(pts, 0.95 * tol) is None  # one span per move cannot fit it
    fit = fit_polyline(pts, 0.95 * tol, compress.RETRY_MOVES_PER_SPAN)
    assert fit is not None
    assert seg_dist(fit(np.linspace(0.0, 1.0, 20_001)), pts).max() <= 0.95 * tol
    src = "G21 G90 G64 P0.02\n" + f"G0 X{pts[0, 0]:.4f} Y{pts[0, 1]:.4f} Z{pts[0, 2]:.4f}\n"
    src += "F6000\n" + "".join(f"G1 X{x:.4f} Y{y:.4f} Z{z:.4f}\n" for x, y, z in pts[1:]) + "M2\n"
    m = load_machine("hsc")

    def smoothed() -> Path:
        return Path.from_program(parse_string(src, "lobes.ngc", m), m, smoothing="compress")

    path = smoothed()
    assert _max_deviation(path, _polyline_of(src)) <= tol
    monkeypatch.setattr(compress, "RETRY_MOVES_PER_SPAN", compress.MOVES_PER_SPAN)
    one_span = smoothed()  # without the retry: split at the sharpest turns, blends between

    got, old = path.extras["smoothing"], one_span.extras["smoothing"]
    assert got["fitted_moves"] == len(pts) - 1
    # one spline, against pieces with a blend between
    assert (got["fitted_runs"], got["blends"]) == (1, 0)
    assert old["fitted_runs"] > 1 and old["blends"] > 0


def test_distance_to_polyline_compiled_equals_numpy(monkeypatch) -> None:
    """The blends' deviation (``_dist_to_polyline``) by the compiled kernel over every interval
    is the numpy minimum over all segments, to the bit (polylines of 2 to 60 points)."""
    pytest.importorskip("numba")
    from cnc_emu.geometry import deboor, smoothing
    from cnc_emu.geometry.curves import segment_distances

    rng = np.random.default_rng(11)
    for m in (2, 3, 4, 7, 60):
        x = rng.normal(size=(80, 3))
        poly = np.cumsum(rng.normal(size=(m, 3)), axis=0)
        poly[1] = poly[0] if m > 2 else poly[1]  # a degenerate interval (a point)
        ref = segment_distances(x[:, None, :], poly[None, :-1], poly[None, 1:]).min(axis=1)
        assert np.array_equal(smoothing._dist_to_polyline(x, poly), ref), m
        monkeypatch.setattr(deboor, "HAVE_NUMBA", False)
        assert np.array_equal(smoothing._dist_to_polyline(x, poly), ref), m
        monkeypatch.setattr(deboor, "HAVE_NUMBA", True)
