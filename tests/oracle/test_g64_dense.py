"""Dense CAM programs under G64 through the whole pipeline, checked by the independent oracle.

Each program runs through the controller (plan, interpolate, no link); the setpoints CSV is then
checked without cnc_emu's code: the distance to the programmed polyline as rs274 reads it (or the
oracle's own parser without rs274) within P (+5 %), the end point, and the axis acceleration and
jerk from finite differences of the setpoints (≤ 1.05× and ≤ 1.10× the limits; CTE is jerk-free
by design, so only its path is checked).
"""

import dataclasses
import importlib.util
import pathlib

import numpy as np
import pytest

from cnc_emu.config import load_machine
from cnc_emu.controller import run_program
from cnc_emu.samples.programs import carving_program, pocket_program, raster_program

HERE = pathlib.Path(__file__).parent
_spec = importlib.util.spec_from_file_location("check_tolerance", HERE / "check_tolerance.py")
check_tolerance = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(check_tolerance)

PROGRAMS = {
    "pocket": (pocket_program(radius=6.0, step=2.0, blend=0.01), 0.01),
    "raster": (raster_program(size=10.0, stepover=2.5, blend=0.02), 0.02),
    "carving": (carving_program(3, shapes=3, blend=0.02), 0.02),
    "zigzag": (
        "G21 G90 G64 P0.05\nG0 X0 Y0 Z0\nF6000\n"
        + "".join(f"G1 X{0.4 * k:.3f} Y{(k % 2) * 0.3:.3f}\n" for k in range(1, 60))
        + "G1 X30 Y0\nG1 X0 Y0.001\nM2\n",
        0.05,
    ),
}


@pytest.mark.parametrize("planner", ["tfss", "scd", "cte"])
@pytest.mark.parametrize("name", sorted(PROGRAMS))
@pytest.mark.parametrize("smoothing", ["compress", "blend"])
def test_dense_program_within_tolerance_and_limits(tmp_path, name, planner, smoothing):
    text, tol = PROGRAMS[name]
    prog = tmp_path / f"{name}.ngc"
    prog.write_text(text)
    m = load_machine("default")
    m = m.replace(planning=dataclasses.replace(m.planning, smoothing=smoothing))
    csv = tmp_path / "sp.csv"
    res = run_program(str(prog), m, planner=planner, link="none")
    from cnc_emu.telemetry.outputs import write_setpoints_csv

    write_setpoints_csv(csv, res.setpoints)
    out = check_tolerance.check(str(csv), str(prog), tol)
    assert out["max_deviation_mm"] <= 1.05 * tol, out
    assert out["end_error_mm"] < 1e-6, out
    if planner == "cte":
        return
    xyz = check_tolerance.read_xyz(str(csv))
    T = m.period
    acc = np.abs(np.diff(xyz, 2, axis=0)) / T**2
    jerk = np.abs(np.diff(xyz, 3, axis=0)) / T**3
    a_lim = np.array(m.axis_array("max_accel"))
    j_lim = np.array(m.axis_array("max_jerk"))
    assert np.max(acc / a_lim) <= 1.05, np.max(acc / a_lim)
    assert np.max(jerk / j_lim) <= 1.10, np.max(jerk / j_lim)
