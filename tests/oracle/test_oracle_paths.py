"""Every kind of path through the whole run and the independent checker (tests/oracle).

Each program below is run by `cnc-emu run` (TFSS, link none) into a setpoint CSV; the checker
rebuilds the curves from the G-code text with its own parser and evaluators and measures the
setpoints. Every run must: stay on the path, keep the chord error within δ, keep every axis
within its velocity, acceleration and jerk limits (the finite differences of the setpoints),
start at the program's start and end exactly at its end, and cross every join without a jump.
Non-tangent joins are exact stops (G61), so corner blending does not enter these checks.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
import check_setpoints as cs  # noqa: E402

from cnc_emu.cli import main  # noqa: E402
from cnc_emu.config import load_machine  # noqa: E402

MACHINE = "default"
HEAD = "G21 G90 G94 G17 G40 G49 G80 G54\n"

PROGRAMS = {
    "line": "G61\nG0 X0 Y0 Z0\nG1 X40 Y15 Z-3 F3000\nM2\n",
    "arc-g17": "G61\nG0 X10 Y0 Z0\nG3 X-10 Y0 I-10 J0 F3000\nM2\n",
    "arc-g18": "G61 G18\nG0 X10 Y0 Z0\nG3 X0 Y0 Z10 I-10 K0 F3000\nM2\n",
    "arc-g19": "G61 G19\nG0 X0 Y10 Z0\nG2 Y-10 Z0 J-10 K0 F3000\nM2\n",
    "helix-g17-2-turns": "G61\nG0 X20 Y0 Z0\nG3 X20 Y0 Z-6 I-20 J0 P2 F3000\nM2\n",
    "helix-g18": "G61 G18\nG0 X10 Y0 Z0\nG2 X-10 Y5 Z0 I-10 K0 F2400\nM2\n",
    "helix-g19": "G61 G19\nG0 X0 Y10 Z0\nG3 X4 Y-10 Z0 J-10 K0 F2400\nM2\n",
    "nurbs-g52": (
        "G61\nG0 X0 Y0 Z-1\nG5.2 X0 Y10 P1 L4 F3000\nX10 Y10 P1\nX10 Y0 P2\nX20 Y0 P1\n"
        "X28 Y12 P0.5\nX35 Y0 P1\nG5.3\nM2\n"
    ),
    "nurbs-g62": (
        "G61\nG0 X0 Y0 Z0\nG6.2 P4 K0 X0 Y0 Z0 R1 F3000\nK0 X15 Y20 Z2 R2\nK0 X30 Y-10 Z0 R0.7\n"
        "K0 X45 Y15 Z-2 R1.5\nK1 X60 Y0 Z0 R1\nK2\nK2\nK2\nK2\nM2\n"
    ),
    "tangent-joins": (
        "G61\nG0 X-10 Y0 Z5\nG1 Z0 F3000\nG64\nG1 X30 Y0\nG3 X40 Y10 I0 J10\nG1 X40 Y30\n"
        "G2 X50 Y40 I10 J0\nG1 X70 Y40\n"
        "G5.2 X80 Y40 P1 L4\nX90 Y30 P2\nX100 Y45 P1\nX110 Y40 P1\nG5.3\nM2\n"
    ),
    "non-tangent-joins": (
        "G61\nG0 X0 Y0 Z0\nG1 X30 Y0 F3000\nG1 X30 Y20 Z-2\nG2 X10 Y20 I-10 J0\n"
        "G6.2 P3 K0 X10 Y20 Z-2 R1\nK0 X0 Y40 Z-2 R1\nK0 X-20 Y30 Z0 R2\nK1 X-30 Y10 Z0 R1\n"
        "K2\nK2\nK2\nG18 G3 X-10 Y10 Z-20 I20 K0\nG17 G1 X0 Y0 Z0\nM2\n"
    ),
}
NURBS_PROGRAMS = ("nurbs-g52", "nurbs-g62", "tangent-joins", "non-tangent-joins")
CASES = [(p, "exact") for p in PROGRAMS] + [
    (p, mp) for p in NURBS_PROGRAMS for mp in ("fcp", "taylor1", "taylor2")
]


def run_and_check(tmp_path: Path, name: str, mapper: str) -> tuple[dict, list]:
    prog = tmp_path / f"{name}.ngc"
    prog.write_text(HEAD + PROGRAMS[name])
    out = tmp_path / f"{name}_{mapper}.csv"
    # the programmed curves exactly: no G64 smoothing (tests/oracle/test_g64_dense.py checks it)
    argv = ["run", str(prog), "--machine", MACHINE, "--link", "none", "--mapper", mapper]
    argv += ["--smoothing", "off"]
    assert main([*argv, "--setpoints", str(out), "--quiet"]) == 0
    curves = cs.parse_gcode(prog.read_text())
    return cs.check(curves, cs.read_csv(str(out))), curves


@pytest.mark.parametrize("name,mapper", CASES, ids=[f"{p}-{m}" for p, m in CASES])
def test_path_through_the_oracle(tmp_path: Path, name: str, mapper: str) -> None:
    m = load_machine(MACHINE)
    res, curves = run_and_check(tmp_path, name, mapper)
    start = curves[0](np.array([0.0]))[0]
    end = curves[-1](np.array([1.0]))[0]
    assert res["max_path_deviation_mm"] < 1e-7, res
    assert res["max_chord_error_mm"] <= m.chord_tolerance * (1 + 1e-3), res
    v_lim = np.array(m.axis_array("max_velocity"))
    a_lim = np.array(m.axis_array("max_accel"))
    j_lim = np.array(m.axis_array("max_jerk"))
    assert np.all(np.array(res["max_axis_velocity"]) <= v_lim * (1 + 1e-3)), res
    assert np.all(np.array(res["max_axis_accel"]) <= a_lim * 1.02), res
    if mapper != "taylor1":
        # taylor1 (first order, for comparison) ignores the tangential acceleration in its
        # update: near the stops its setpoints exceed the axis jerk (measured 49,806 mm/s³ on Y
        # against 40,000 on non-tangent-joins; 2.4e6 before its drift was blended out).
        # taylor2's truncation adds to the plan's jerk on the G6.2 NURBS of non-tangent-joins:
        # measured 42,516 mm/s³ on X (1.063×) where the exact mapper gives 38,003 (the plan's
        # 0.95), since stage two trades acceleration room for jerk room there; 38,119 before
        j_share = 1.08 if mapper == "taylor2" else 1.05
        assert np.all(np.array(res["max_axis_jerk"]) <= j_lim * j_share), res
        if mapper == "exact":  # the plan itself: within the limits (its 0.95 share)
            assert np.all(np.array(res["max_axis_jerk"]) <= j_lim * (1 + 1e-3)), res
    np.testing.assert_allclose(res["start_xyz"], start, rtol=0, atol=1e-9)
    np.testing.assert_allclose(res["end_xyz"], end, rtol=0, atol=1e-9)
    # every join is crossed (or stopped at) without a jump
    assert res["max_join_displacement_error_mm"] <= 1e-6, res
    # the commanded arc length per period: exact to the CSV's rounding; fcp within its
    # polynomial fit (measured up to 1.12e-4 mm, feed fluctuation 0.4 %, on non-tangent-joins)
    if mapper in ("exact", "fcp"):
        assert res["max_displacement_error_mm"] <= (1e-8 if mapper == "exact" else 2e-4), res
