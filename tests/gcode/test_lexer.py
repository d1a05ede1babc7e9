"""Lexer: words, comments, messages, numbers, columns; the fast path agrees with the slow one."""

from __future__ import annotations

import pytest

from cnc_emu.errors import GcodeError
from cnc_emu.gcode import parse_string
from cnc_emu.gcode.lexer import LexError, lex_fast, lex_line


def words(text: str) -> list[tuple[str, float]]:
    pl = lex_line(text)
    return [(letter, value) for letter, value, _col in pl.words]  # type: ignore[misc]


def test_case_blanks_and_number_forms() -> None:
    assert words("g1 x.5 Y5. z-.25 F 1 0 0") == [
        ("G", 1.0),
        ("X", 0.5),
        ("Y", 5.0),
        ("Z", -0.25),
        ("F", 100.0),
    ]
    assert words("G 1 X 1 . 5") == [("G", 1.0), ("X", 1.5)]


def test_comments_and_messages() -> None:
    pl = lex_line("G0 (move) X1 (MSG, Hello World ) ; Y2 rest")
    assert [(w[0], w[1]) for w in pl.words] == [("G", 0.0), ("X", 1.0)]
    assert pl.messages == ["Hello World"]
    assert lex_line("(msg,lower case ok)").messages == ["lower case ok"]


def test_columns_are_one_based_in_the_original_line() -> None:
    pl = lex_line("  G1  X10")
    assert [w[2] for w in pl.words] == [3, 7]


@pytest.mark.parametrize(
    ("text", "message", "col"),
    [
        ("G1 X1 (abc", "Unclosed comment found", 7),
        ("G1 (a (b) c)", "Nested comment found", 7),
        ("G1 X1 $", "Bad character '$' used", 7),
        ("G1 X", "No characters found in reading real value", 5),
        ("G1 X1.2.3", "bad number format (trailing characters) parsing '1.2.3'", 5),
        ("G1 X[1 + 2", "Unclosed expression", 5),
        ("#1 * 2", "Equal sign missing in parameter setting", 4),
        ("G1 X F10", "Unknown word starting with f", 6),
    ],
)
def test_lex_errors_have_columns(text: str, message: str, col: int) -> None:
    with pytest.raises(LexError) as info:
        lex_line(text)
    assert info.value.message == message
    assert info.value.col == col


def test_block_delete_percent_and_n() -> None:
    pl = lex_line("/ G1 X5")
    assert pl.deleted and [w[0] for w in pl.words] == ["G", "X"]
    assert lex_line("%").percent
    assert words("N120 G0 X1") == [("G", 0.0), ("X", 1.0)]


@pytest.mark.parametrize("text", ["G1 X1.5 Y-2 Z.25 F600", "x1 y2", "N10 G0 X-.5", "M3 S1000"])
def test_fast_path_agrees_with_slow_path(text: str) -> None:
    fast = lex_fast(text)
    assert fast is not None
    slow = [(w[0], w[1]) for w in lex_line(text).words]
    got = [(letter, float(num)) for letter, num in fast if letter != "N"]
    assert got == slow


@pytest.mark.parametrize("text", ["G1 X[1]", "G1 X#1", "(c) G1", "G1 X1 ; c", "o100 sub", "/G1"])
def test_fast_path_declines_what_it_cannot_lex(text: str) -> None:
    assert lex_fast(text) is None


def test_percent_delimits_the_program() -> None:
    prog = parse_string("%\nG0 X1\n%\nG0 X2 this is not parsed\n")
    assert [it.end[0] for it in prog.motions] == [1.0]


def test_block_delete_switch() -> None:
    text = "G0 X1\n/G0 X2\nG0 X3\n"
    assert [m.end[0] for m in parse_string(text).motions] == [1.0, 2.0, 3.0]
    assert [m.end[0] for m in parse_string(text, block_delete=True).motions] == [1.0, 3.0]


def test_lex_error_reported_with_file_line_col() -> None:
    with pytest.raises(GcodeError) as info:
        parse_string("G0 X1\nG1 X1 (oops\n", file="part.ngc")
    assert str(info.value) == "part.ngc:2:7: Unclosed comment found"


def test_program_end_rule_is_opt_in() -> None:
    assert len(parse_string("G0 X1\n").motions) == 1
    with pytest.raises(GcodeError) as info:
        parse_string("G0 X1\n", require_end=True)
    assert info.value.message == "File ended with no percent sign or program end"
    assert info.value.line == 1
    parse_string("G0 X1\nM30\n", require_end=True)
    parse_string("%\nG0 X1\n%\n", require_end=True)
    with pytest.raises(GcodeError, match="File ended with no percent sign$"):
        parse_string("%\nG0 X1\n", require_end=True)
    with pytest.raises(GcodeError, match="Bad character '%' used"):
        parse_string("G0 X1\n%\n")


@pytest.mark.parametrize(
    "text",
    [
        "G1 X1 Y2 Z3 F600\nX2\nY-1.5 Z.5\nG01 X3\nN10 X4 F1200\nx5 y6\nG91 X1\nG90 Z0\n",
        "G20 G1 X1 F10\nX2\nG21 X3\n",
        "G10 L2 P1 X5\nG92 Y1\nG1 X1 F100\nX2 Y2\n",
        "G93 G1 X1 F2\nX2 F3\nY3 F1\n",
        "G1 F100\nG1X1Y2\nX1.5\n",
    ],
)
def test_cam_fast_path_agrees_with_the_general_path(text: str) -> None:
    fast = parse_string(text).items
    # A trailing comment on every line sends each line through the full lexer.
    slow = parse_string("\n".join(line + " (c)" for line in text.splitlines()) + "\n").items
    assert fast == slow
    assert len(fast) >= 2
