"""Each sample's machining time per planner and max chord error stay within 1 % of the record.

The record is tests/data/expected_figures.json (the README table). After an intended change,
re-measure with:  python tests/test_expected_figures.py --record
"""

import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
RECORD = ROOT / "tests" / "data" / "expected_figures.json"
CASES = (
    ("star.ngc", "paper-star"),
    ("fan.ngc", "paper-fan"),
    ("fan_f6000.ngc", "paper-fan"),
    ("cam_part.ngc", "default"),
    ("cam_part_g52.ngc", "default"),
)
PLANNERS = ("tfss", "scd", "cte")
REL = 0.01


def measure(program: str, machine: str, planner: str) -> dict:
    from cnc_emu.config import load_machine
    from cnc_emu.controller import run_program

    res = run_program(
        ROOT / "gcode_samples" / program,
        load_machine(machine),
        planner=planner,
        mapper="exact",
        link="none",
    )
    s = res.summary
    return {
        "machine": machine,
        "machining_time_s": round(s["machining_time_s"], 6),
        "max_chord_error_mm": float(f"{s['max_chord_error_mm']:.6g}"),
        "max_axis_jerk": round(s["max_axis_jerk"], 1),
        "max_feed_fluctuation": float(f"{s['max_feed_fluctuation']:.3g}"),
    }


def _record() -> dict:
    return json.loads(RECORD.read_text()) if RECORD.exists() else {}


PARAMS = [(p, m, pl) for p, m in CASES for pl in PLANNERS]


@pytest.mark.parametrize("program,machine,planner", PARAMS)
def test_expected_figures(program, machine, planner):
    assert (ROOT / "gcode_samples" / program).exists(), f"gcode_samples/{program} is missing"
    rec = _record().get(program, {}).get(planner)
    assert rec is not None, f"no recorded figures for {program}/{planner}: re-record (see top)"
    got = measure(program, machine, planner)
    for key in ("machining_time_s", "max_chord_error_mm"):
        assert got[key] == pytest.approx(rec[key], rel=REL), (program, planner, key, got, rec)


if __name__ == "__main__" and "--record" in sys.argv:
    sys.path.insert(0, str(ROOT))
    out: dict = {}
    for program, machine in CASES:
        for planner in PLANNERS:
            out.setdefault(program, {})[planner] = measure(program, machine, planner)
            print(program, planner, out[program][planner], flush=True)
    RECORD.write_text(json.dumps(out, indent=2) + "\n")
