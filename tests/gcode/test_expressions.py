"""Expressions and parameters with LinuxCNC semantics (degrees, precedence, tolerances)."""

from __future__ import annotations

import math

import pytest

from cnc_emu.errors import GcodeError
from cnc_emu.gcode import parse_string


def value(expr: str, setup: str = "") -> float:
    """Evaluate ``expr`` by programming it as an X target of a rapid from X0 (machine=None)."""
    prog = parse_string(f"{setup}\nG0 X[{expr}] Y1\n")
    return prog.motions[-1].end[0]


@pytest.mark.parametrize(
    ("expr", "expected"),
    [
        ("1 + 2 * 3", 7.0),
        ("[1 + 2] * 3", 9.0),
        ("2 ** 3 ** 2", 64.0),  # left-associative, as LinuxCNC
        ("-2 ** 2", 4.0),  # unary minus binds to the operand
        ("10 - 4 - 3", 3.0),
        ("12 / 3 / 2", 2.0),
        ("7 MOD 3", 1.0),
        ("-7 MOD 3", 2.0),  # result has the sign of the divisor's magnitude
        ("1 + 1 EQ 2", 1.0),  # comparison below arithmetic
        ("1 EQ 1.00005", 1.0),  # EQ tolerance 1e-4
        ("1 NE 1.00005", 0.0),
        ("2 GT 1 AND 0", 0.0),
        ("1 OR 0 XOR 1", 0.0),
        ("3 GE 3", 1.0),
        ("3 LT 3", 0.0),
        ("3 LE 3", 1.0),
        ("SIN[30]", 0.5),
        ("COS[60]", 0.5),
        ("TAN[45]", 1.0),
        ("ASIN[1]", 90.0),
        ("ACOS[0]", 90.0),
        ("ATAN[1]/[-1]", 135.0),
        ("ABS[-3]", 3.0),
        ("SQRT[16]", 4.0),
        ("EXP[1]", math.e),
        ("LN[EXP[2]]", 2.0),
        ("FIX[-2.5]", -3.0),
        ("FUP[-2.5]", -2.0),
        ("ROUND[2.5]", 3.0),
        ("ROUND[-2.5]", -3.0),
    ],
)
def test_expression_values(expr: str, expected: float) -> None:
    assert value(expr) == pytest.approx(expected, abs=1e-12)


def test_parameters_numbered_named_global() -> None:
    setup = "#1 = 2\n#<len> = [#1 * 5]\n#<_g> = 3\n#[#1 + 1] = 7"
    assert value("#1 + #<len> + #<_g> + #3", setup) == 22.0
    assert value("EXISTS[#<len>] + EXISTS[#<nope>] * 10", setup) == 1.0
    assert value("##1", "#1 = 2\n#2 = 42") == 42.0


def test_assignments_take_effect_after_the_line() -> None:
    prog = parse_string("#1 = 1\n#1 = 5 G0 X#1\nG0 Y#1\n")
    assert prog.motions[0].end[0] == 1.0
    assert prog.motions[1].end[1] == 5.0


def test_unset_numbered_parameter_reads_zero() -> None:
    assert value("#100 + 1") == 1.0


@pytest.mark.parametrize(
    ("expr", "message"),
    [
        ("1 / 0", "Attempt to divide by zero"),
        ("SQRT[-1]", "Negative argument to sqrt"),
        ("ACOS[2]", "Argument to acos out of range"),
        ("ASIN[-2]", "Argument to asin out of range"),
        ("LN[0]", "Zero or negative argument to ln"),
        ("[-2] ** 0.5", "Attempt to raise negative to non integer power"),
        ("#<undefined>", "Named parameter #<undefined> not defined"),
        ("1 FOO 2", "Unknown operation"),
        ("ATAN[1]", "Slash missing after first atan argument"),
    ],
)
def test_expression_errors(expr: str, message: str) -> None:
    with pytest.raises(GcodeError) as info:
        parse_string(f"G0 X0\nG0 X[{expr}]\n")
    assert info.value.message == message
    assert info.value.line == 2 and info.value.col >= 1


def test_parameter_number_out_of_range() -> None:
    with pytest.raises(GcodeError, match="Parameter number out of range"):
        parse_string("#6000 = 1\n")


@pytest.mark.parametrize(
    "text",
    [
        "G0 X" + "[" * 3000 + "1" + "]" * 3000,
        "G0 X" + "-" * 3000 + "1",
        "G0 X" + "#" * 3000 + "1",
        "#1 = 1\nG0 X[" + "+".join(["#1"] * 5000) + "]",
    ],
)
def test_pathological_nesting_is_a_gcode_error(text: str) -> None:
    with pytest.raises(GcodeError, match="Expression nested too deeply") as info:
        parse_string(text)
    assert info.value.line >= 1


def test_long_flat_expression() -> None:
    assert value("+".join(["1"] * 300)) == 300.0
    assert value("+".join(["#1"] * 300), "#1 = 2") == 600.0
