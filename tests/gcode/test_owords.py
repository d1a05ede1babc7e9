"""O-word control flow: subroutines, conditionals, loops, limits."""

from __future__ import annotations

import pytest

from cnc_emu.errors import GcodeError
from cnc_emu.gcode import parse_string


def xs(text: str, **kw: int) -> list[float]:
    return [m.end[0] for m in parse_string("G21 G90 F100\n" + text, **kw).motions]


def test_sub_with_args_locals_and_return_value() -> None:
    text = """
#1 = 99
#<keep> = 5
o<add> sub
  #<keep> = [#1 + #2]
  G1 X[#<keep>]
  o<add> return [#<keep> * 2]
o<add> endsub
o<add> call [1] [2]
G1 X[#<_value>]
G1 X[#1]
G1 X[#<keep>]
M2
"""
    assert xs(text) == [3.0, 6.0, 99.0, 5.0]


def test_call_before_definition_and_nesting() -> None:
    text = """
o<outer> call [2]
M2
o<inner> sub
  G1 X[#1 * 10]
o<inner> endsub
o<outer> sub
  o<inner> call [#1]
  o<inner> call [#1 + 1]
o<outer> endsub
"""
    assert xs(text) == [20.0, 30.0]


def test_if_elseif_else() -> None:
    text = """
#<i> = 0
o1 while [#<i> LT 4]
  o2 if [#<i> EQ 0]
    G1 X10
  o2 elseif [#<i> EQ 1]
    G1 X11
  o2 elseif [#<i> EQ 2]
    G1 X12
  o2 else
    G1 X13
  o2 endif
  #<i> = [#<i> + 1]
o1 endwhile
"""
    assert xs(text) == [10.0, 11.0, 12.0, 13.0]


def test_do_while_runs_at_least_once_and_repeat() -> None:
    text = """
#<n> = 10
o1 do
  G1 X[#<n>]
  #<n> = [#<n> + 1]
o1 while [#<n> LT 3]
o2 repeat [3]
  G1 X[#<n>]
  #<n> = [#<n> + 1]
o2 endrepeat
o3 repeat [0]
  G1 X99
o3 endrepeat
"""
    assert xs(text) == [10.0, 11.0, 12.0, 13.0]


def test_break_and_continue_in_while() -> None:
    text = """
#<i> = 0
o1 while [1]
  #<i> = [#<i> + 1]
  o2 if [#<i> EQ 2]
    o1 continue
  o2 endif
  o3 if [#<i> GT 4]
    o1 break
  o3 endif
  G1 X[#<i>]
o1 endwhile
"""
    assert xs(text) == [1.0, 3.0, 4.0]


def test_runaway_loop_is_an_error_not_a_hang() -> None:
    with pytest.raises(GcodeError, match="Loop iteration limit") as info:
        parse_string("o1 while [1]\no1 endwhile\n", max_loop_iterations=1000)
    assert info.value.line >= 1


def test_recursion_depth_limit() -> None:
    text = "o<r> sub\no<r> call\no<r> endsub\no<r> call\n"
    with pytest.raises(GcodeError, match="Too many nested subroutine calls") as info:
        parse_string(text)
    assert info.value.line == 2


@pytest.mark.parametrize(
    ("text", "message", "line"),
    [
        ("o<nope> call\n", "Subroutine o<nope> not defined", 1),
        ("o1 endsub\n", "1: not in a subroutine definition: 'o1 endsub'", 1),
        ("o1 if [1]\nG0 X1\n", "Missing endif", 1),
        ("o1 while [1]\n", "Missing endwhile", 1),
        ("G0 X1\no1 repeat [2]\no1 break\no1 endrepeat\n", "no matching while/do label", 3),
        ("o<s> sub\nG0 X1\n", "Missing endsub", 1),
    ],
)
def test_oword_errors(text: str, message: str, line: int) -> None:
    with pytest.raises(GcodeError) as info:
        parse_string(text)
    assert message.lower() in info.value.message.lower()
    assert info.value.line == line


def test_subroutine_body_is_not_run_when_defined() -> None:
    assert xs("o<s> sub\nG1 X5\no<s> endsub\nG1 X1\n") == [1.0]
