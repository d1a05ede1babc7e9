"""Hypothesis fuzzing: whatever the input, only GcodeError escapes, and it carries a line."""

from __future__ import annotations

from pathlib import Path

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cnc_emu.config import load_machine
from cnc_emu.errors import GcodeError
from cnc_emu.gcode import Program, parse_file, parse_string

MACHINE = load_machine("default")
SETTINGS = settings(
    derandomize=True,
    max_examples=200,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)


def run(text: str, machine: bool = False) -> None:
    try:
        prog = parse_string(text, "fuzz.ngc", MACHINE if machine else None, max_loop_iterations=200)
    except GcodeError as exc:
        assert exc.line >= 1, (text, exc)
        assert exc.col >= 1, (text, exc)
        assert exc.file == "fuzz.ngc"
        assert str(exc).startswith(f"fuzz.ngc:{exc.line}:{exc.col}: ")
        return
    assert isinstance(prog, Program)
    n_lines = max(1, len(text.splitlines()))
    for it in prog.items:
        assert 1 <= it.line <= n_lines, (text, it)


@SETTINGS
@given(st.binary(max_size=300))
def test_random_bytes(data: bytes) -> None:
    run(data.decode("latin-1"))


@settings(derandomize=True, max_examples=40, deadline=None)
@given(st.binary(max_size=200))
def test_random_bytes_from_a_file(tmp_path_factory, data: bytes) -> None:  # type: ignore[no-untyped-def]
    path = Path(tmp_path_factory.mktemp("fuzz")) / "f.ngc"
    path.write_bytes(data)
    try:
        parse_file(path)
    except GcodeError as exc:
        assert exc.line >= 1 and exc.col >= 1


TOKENS = st.sampled_from(
    [
        "G0",
        "G1",
        "G2",
        "G3",
        "G4",
        "G5.2",
        "G5.3",
        "G6.2",
        "G06.2",
        "G10",
        "L2",
        "L20",
        "G17",
        "G18",
        "G19",
        "G20",
        "G21",
        "G28",
        "G28.1",
        "G30",
        "G53",
        "G54",
        "G59.3",
        "G61",
        "G64",
        "G80",
        "G90",
        "G91",
        "G90.1",
        "G91.1",
        "G92",
        "G92.1",
        "G93",
        "G94",
        "M0",
        "M2",
        "M3",
        "M6",
        "M8",
        "M9",
        "M30",
        "X1",
        "X-3.5",
        "Y.5",
        "Y10",
        "Z-2",
        "Z5.",
        "F100",
        "F0",
        "F-1",
        "I1",
        "J-1",
        "K0",
        "K1",
        "K2",
        "R5",
        "R-5",
        "R0",
        "P1",
        "P2",
        "P0.5",
        "P-1",
        "S100",
        "T2",
        "N10",
        "#1",
        "#<a>",
        "#<_b>",
        "=",
        "[",
        "]",
        "+",
        "-",
        "*",
        "/",
        "**",
        "MOD",
        "EQ",
        "AND",
        "SIN",
        "ATAN",
        "SQRT",
        "EXISTS",
        "(",
        ")",
        "(MSG,hi)",
        ";",
        "%",
        "o100",
        "o<s>",
        "sub",
        "endsub",
        "call",
        "return",
        "if",
        "elseif",
        "else",
        "endif",
        "while",
        "endwhile",
        "do",
        "repeat",
        "endrepeat",
        "break",
        "continue",
        "1",
        "0",
        "2.5",
        "\n",
        "\n",
        "\n",
        " ",
        "/",
    ]
)


@SETTINGS
@given(st.lists(TOKENS, max_size=60), st.booleans())
def test_token_soup(tokens: list[str], machine: bool) -> None:
    run(" ".join(tokens), machine)


num = st.floats(min_value=-200, max_value=200, allow_nan=False).map(lambda v: f"{v:.3f}")
small = st.integers(min_value=-3, max_value=6)
axis = st.tuples(st.sampled_from("XYZ"), num).map(lambda t: f"{t[0]}{t[1]}")


@st.composite
def block(draw: st.DrawFn) -> str:
    kind = draw(st.integers(0, 11))
    axes = " ".join(draw(st.lists(axis, min_size=0, max_size=3, unique_by=lambda s: s[0])))
    if kind <= 2:
        return f"G{draw(st.sampled_from(['0', '1']))} {axes} F{draw(st.integers(0, 3000))}"
    if kind == 3:
        code = draw(st.sampled_from(["G2", "G3"]))
        if draw(st.booleans()):
            return f"{code} {axes} R{draw(num)}"
        return f"{code} {axes} I{draw(num)} J{draw(num)} P{draw(st.integers(0, 3))}"
    if kind == 4:
        return draw(
            st.sampled_from(["G17", "G18", "G19", "G20", "G21", "G90", "G91", "G93", "G94"])
        )
    if kind == 5:
        n = draw(st.integers(1, 6))
        order = draw(st.integers(2, 5))
        lines = [f"G6.2 P{order} K0 F1000"]
        k = 0
        for _ in range(n):
            k += draw(st.integers(0, 2))
            lines.append(f"K{k} {axes or 'X1'} R{draw(st.sampled_from(['1', '2', '0.5', '0']))}")
        for _ in range(draw(st.integers(0, order + 1))):
            lines.append(f"K{k + draw(st.integers(0, 1))}")
        return "\n".join(lines)
    if kind == 6:
        pts = [f"X{draw(num)} Y{draw(num)} P{draw(st.sampled_from(['1', '2', '0']))}"]
        pts += [f"X{draw(num)} Y{draw(num)} P1" for _ in range(draw(st.integers(0, 4)))]
        return "F500 G5.2 " + "\n".join(pts) + f" L{draw(st.integers(2, 5))}\nG5.3"
    if kind == 7:
        body = draw(st.lists(block(), max_size=3)) if draw(st.integers(0, 3)) == 0 else []
        return f"o1 repeat [{draw(small)}]\n" + "\n".join(body) + "\no1 endrepeat"
    if kind == 8:
        return f"#<v> = [{draw(num)} * {draw(small)} / {draw(small)}]\nG1 X[#<v>] F200"
    if kind == 9:
        return f"o2 if [{draw(small)} GT 0]\nG0 {axes}\no2 else\nG1 X1 F10\no2 endif"
    if kind == 10:
        return draw(st.sampled_from(["G92 X0", "G92.1", "G28", "G10 L2 P2 X5", "G55", "G53 G0 X0"]))
    return draw(st.sampled_from(["M3 S1000", "M5", "M8", "M9", "G4 P0.1", "T1 M6", "(MSG, x)"]))


@SETTINGS
@given(st.lists(block(), max_size=12), st.booleans())
def test_well_formed_ish_programs(blocks: list[str], machine: bool) -> None:
    run("G21 G90 G17 G94\n" + "\n".join(blocks) + "\nM2\n", machine)
