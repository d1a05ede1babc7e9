"""The independent checker itself (against geomdl and closed forms), then the star through it."""

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
import check_setpoints as cs  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
STAR = ROOT / "gcode_samples" / "star.ngc"
CLI = [sys.executable, "-m", "cnc_emu"]


def test_oracle_de_boor_matches_geomdl():
    geomdl = pytest.importorskip("geomdl.NURBS")
    pts = [[0, 0, 0], [10, 20, 0], [30, -10, 5], [40, 15, 0], [60, 0, 0], [70, 10, 2]]
    w = [1, 2, 0.5, 1.5, 1, 1]
    kv = [0, 0, 0, 0, 0.3, 0.7, 1, 1, 1, 1]
    crv = geomdl.Curve()
    crv.degree = 3
    crv.ctrlpts = [[p[0] * wi, p[1] * wi, p[2] * wi, wi] for p, wi in zip(pts, w)]
    crv.ctrlptsw = crv.ctrlpts
    crv.knotvector = kv
    u = np.linspace(0, 1, 41)
    ref = np.array([crv.evaluate_single(float(x)) for x in u])
    np.testing.assert_allclose(cs.NurbsC(3, kv, pts, w)(u), ref, atol=1e-10)


def test_oracle_parser_and_arc_sagitta(tmp_path):
    prog = "G21 G90\nG0 X10 Y0\nG3 X-10 Y0 I-10 J0 F600\nG1 X-10 Y-5\nM2\n"
    curves = cs.parse_gcode(prog)
    assert [type(c).__name__ for c in curves] == ["LineC", "ArcC", "LineC"]
    arc = curves[1]
    assert arc.sweep == pytest.approx(math.pi)
    # setpoints every 0.1 rad on the arc
    th = np.arange(0, 31) * 0.1
    xyz = np.c_[10 * np.cos(th), 10 * np.sin(th), 0 * th]
    data = {"t": th * 1e-2, "x": xyz[:, 0], "y": xyz[:, 1], "z": xyz[:, 2], "s": 10.0 + 10 * th}
    res = cs.check(curves, data)
    assert res["max_path_deviation_mm"] < 1e-9
    assert res["max_chord_error_mm"] == pytest.approx(10 * (1 - math.cos(0.05)), rel=1e-9)
    assert res["max_feed_fluctuation"] < 1e-10  # s = 10 θ is the arc length
    data["s"] = 10.0 + 10.1 * th  # commanded 1 % more than the arc gives
    assert cs.check(curves, data)["max_feed_fluctuation"] == pytest.approx(0.01 / 1.01, rel=1e-9)
    # a setpoint off the path shows as deviation
    bump = np.where(np.arange(31) == 7, 1e-4, 0.0)  # radially out by 1 µm
    data["x"], data["y"] = data["x"] * (1 + bump), data["y"] * (1 + bump)
    assert cs.check(curves, data)["max_path_deviation_mm"] == pytest.approx(1e-3, rel=1e-6)


def test_oracle_g62_parser():
    prog = """G0 X0 Y0 Z0
G6.2 P4 K0 X0 Y0 Z0 R1 F600
K0 X10 Y10 Z0 R2
K0 X20 Y-10 Z0 R1
K0 X30 Y0 Z0 R1
K1
K1
K1
K1
"""
    (c,) = cs.parse_gcode(prog)
    assert c.p == 3 and len(c.h) == 4
    np.testing.assert_allclose(c(np.array([0.0, 1.0])), [[0, 0, 0], [30, 0, 0]], atol=1e-12)


def run_star(tmp_path, mapper):
    out = tmp_path / f"star_{mapper}.csv"
    js = tmp_path / f"star_{mapper}.json"
    cmd = CLI + [
        "run",
        str(STAR),
        "--machine",
        "paper-star",
        "--link",
        "none",
        "--mapper",
        mapper,
        "--setpoints",
        str(out),
        "--summary-json",
        str(js),
        "--quiet",
    ]
    subprocess.run(cmd, check=True, cwd=ROOT, capture_output=True, timeout=300)
    return cs.check(cs.parse_gcode(STAR.read_text()), cs.read_csv(out)), json.loads(js.read_text())


@pytest.mark.skipif(not STAR.exists(), reason="gcode_samples/star.ngc not there yet")
def test_star_meets_the_issue_aims(tmp_path):
    res, summary = run_star(tmp_path, "exact")
    lim_a, lim_j, delta = 2500.0, 50000.0, 1e-4  # paper-star
    assert res["max_path_deviation_mm"] < 1e-8
    assert res["max_chord_error_mm"] <= delta
    assert max(res["max_axis_accel"]) <= 1.02 * lim_a
    assert max(res["max_axis_jerk"]) <= 1.05 * lim_j
    assert res["max_feed_fluctuation"] <= 1e-6
    assert res["max_displacement_error_mm"] <= 1e-8
    # the controller's own figures agree with the oracle
    assert summary["max_chord_error_mm"] == pytest.approx(res["max_chord_error_mm"], rel=1e-3)
    assert summary["max_axis_jerk"] == pytest.approx(max(res["max_axis_jerk"]), rel=1e-3)


@pytest.mark.skipif(not STAR.exists(), reason="gcode_samples/star.ngc not there yet")
def test_star_fcp_fluctuation(tmp_path):
    res, _ = run_star(tmp_path, "fcp")
    assert res["max_feed_fluctuation"] <= 1e-3
    assert res["max_chord_error_mm"] <= 1e-4 * 1.01


def test_oracle_g52_and_plane_parsers_against_rs274_and_closed_forms():
    """G5.2 control-point counts as rs274 prints them (NURBS_FEED(n, ...)); G18/G19 arcs and a
    helix against their closed forms."""
    rs = ROOT / "tests" / "gcode" / "rs274"
    prog = (rs / "nurbs_g52.ngc").read_text()
    canon = json.loads((rs / "nurbs_g52.rs274.json").read_text())["canon"]
    counts = [int(c.split("NURBS_FEED(")[1].split(",")[0]) for c in canon if "NURBS_FEED(" in c]
    nurbs = [c for c in cs.parse_gcode(prog) if isinstance(c, cs.NurbsC)]
    assert [len(c.h) for c in nurbs] == counts == [5, 3]
    np.testing.assert_allclose(nurbs[0](np.array([0.0, 1.0])), [[0, 0, -1], [20, 0, -1]])
    np.testing.assert_allclose(cs.linuxcnc_g52_knots(5, 4), [0, 0, 0, 0, 1, 2, 2, 2, 2])
    # G18: G3 turns about +Y (Z toward X), G19: about +X (Y toward Z)
    a18 = cs.parse_gcode("G18\nG0 X10 Y0 Z0\nG3 X-10 Z0 I-10 K0 Y4\n")[-1]
    np.testing.assert_allclose(a18(np.array([0.5]))[0], [0.0, 2.0, -10.0], atol=1e-12)
    a19 = cs.parse_gcode("G19\nG0 X0 Y10 Z0\nG3 Y-10 Z0 J-10 K0\n")[-1]
    np.testing.assert_allclose(a19(np.array([0.5]))[0], [0.0, 0.0, 10.0], atol=1e-12)
    h = cs.parse_gcode("G0 X5 Y0 Z0\nG2 X5 Y0 Z-3 I-5 J0 P3\n")[-1]
    assert h.sweep == pytest.approx(-6 * math.pi) and h.h == pytest.approx(-3.0)
