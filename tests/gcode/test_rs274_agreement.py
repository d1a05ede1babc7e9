"""Agreement with LinuxCNC's rs274: recorded fixtures always, and a live re-run when installed.

For every program in tests/gcode/rs274/: if rs274 accepted it, our canonical moves (end points,
arc centers, normals, turns, feeds) equal its STRAIGHT_TRAVERSE / STRAIGHT_FEED / ARC_FEED /
NURBS_FEED calls within 1e-4 mm (feeds within 1e-4 mm/min); if rs274 rejected it, we reject it
too, on the same source line and with the same message (case-insensitive) unless listed below.
"""

from __future__ import annotations

import json
import math
import random
import shutil
from pathlib import Path

import pytest
from rs274_tools import (
    PROGRAMS,
    SUB_PATH,
    SUB_PREFIX,
    TOOL_TABLE,
    CanonMove,
    canon_moves,
    run_rs274,
)

from cnc_emu.errors import GcodeError
from cnc_emu.gcode import parse_file
from cnc_emu.gcode.program import ArcMove, LineMove, NurbsMove, RapidMove

TOL = 1e-4
# rs274 messages we deliberately word differently (we still reject on the same line).
DIFFERENT_WORDING = {
    "err_48": "rs274 reports an internal conversion failure for a missing operand",
}
FIXTURES = [p for p in sorted(PROGRAMS.glob("*.ngc")) if not p.stem.startswith(SUB_PREFIX)]
TOOLS = {  # rs274 reads the tool table in inches
    "tool_table": TOOL_TABLE,
    "tool_table_units": "inch",
    "subroutine_path": [SUB_PATH],
}


def _ours(program: Path) -> list[CanonMove]:
    out: list[CanonMove] = []
    for it in parse_file(program, require_end=True, **TOOLS).items:
        if isinstance(it, RapidMove):
            out.append(CanonMove("rapid", it.end, None))
        elif isinstance(it, LineMove):
            out.append(CanonMove("line", it.end, it.feed))
        elif isinstance(it, ArcMove):
            out.append(CanonMove("arc", it.end, it.feed, it.center, it.normal, it.turns))
        elif isinstance(it, NurbsMove):
            out.append(CanonMove("nurbs", None, it.feed, n_points=len(it.points)))
    return out


def _close(a: tuple[float, ...] | None, b: tuple[float, ...] | None, scale: float = 1.0) -> bool:
    """Equal within 1e-4 mm, or within rs274's print resolution (0.5e-4 program units)."""
    if a is None or b is None:
        return a is b
    tol = max(TOL, 0.5e-4 * scale + 1e-9)
    return all(abs(x - y) <= tol for x, y in zip(a, b, strict=True))


def check_agreement(program: Path, ref: dict) -> None:
    """Assert that our interpretation of ``program`` agrees with rs274's result ``ref``."""
    if ref["rc"] != 0:
        with pytest.raises(GcodeError) as info:
            parse_file(program, require_end=True, **TOOLS)
        err = info.value
        assert err.line >= 1 and err.col >= 1
        lines = Path(err.file).read_text().splitlines()  # the program or a subroutine file
        assert lines[err.line - 1].strip() == ref["error_text"].strip(), (err, ref)
        if program.stem not in DIFFERENT_WORDING:
            assert err.message.lower() == ref["error"].lower(), (err.message, ref["error"])
        return
    ours = _ours(program)
    ends = [
        it.end
        for it in parse_file(program, require_end=True, **TOOLS).motions
        if isinstance(it, NurbsMove)
    ]
    theirs = canon_moves(ref["canon"], ends)
    assert [m.kind for m in ours] == [m.kind for m in theirs], (ours, theirs)
    nurbs = iter(
        it
        for it in parse_file(program, require_end=True, **TOOLS).motions
        if isinstance(it, NurbsMove)
    )
    before: tuple[float, ...] | None = (0.0, 0.0, 0.0)  # rs274 starts at the origin
    for a, b in zip(ours, theirs, strict=True):
        if a.kind == "nurbs":
            # rs274 prints no NURBS geometry but its count: the curve starts where rs274 was
            first = next(nurbs).points[0]
            if before is not None:
                assert _close(tuple(first), before, b.scale), (first, before)
        before = b.end
        assert _close(a.end, b.end, b.scale), (a, b)
        if a.kind != "rapid":
            assert b.feed is not None and a.feed is not None
            assert math.isclose(a.feed * 60.0, b.feed * 60.0, abs_tol=TOL), (a, b)
        if a.kind == "arc":
            assert _close(a.center, b.center, b.scale), (a, b)
            assert a.normal == b.normal and a.turns == b.turns, (a, b)
        if a.kind == "nurbs":
            assert a.n_points == b.n_points, (a, b)


@pytest.mark.parametrize("program", FIXTURES, ids=[p.stem for p in FIXTURES])
def test_agrees_with_recorded_rs274(program: Path) -> None:
    ref = json.loads((PROGRAMS / f"{program.stem}.rs274.json").read_text())
    check_agreement(program, ref)


@pytest.mark.skipif(shutil.which("rs274") is None, reason="LinuxCNC rs274 not installed")
@pytest.mark.parametrize("program", FIXTURES, ids=[p.stem for p in FIXTURES])
def test_agrees_with_live_rs274(program: Path) -> None:
    check_agreement(program, run_rs274(program))


def test_fixture_set_is_complete() -> None:
    assert len(FIXTURES) >= 60
    assert sum(1 for p in FIXTURES if p.stem.startswith("err_")) >= 50
    for p in FIXTURES:
        assert (PROGRAMS / f"{p.stem}.rs274.json").exists(), p


@pytest.mark.skipif(shutil.which("rs274") is None, reason="LinuxCNC rs274 not installed")
def test_random_programs_agree_with_live_rs274(tmp_path_factory: pytest.TempPathFactory) -> None:
    """Differential test: random well-formed-ish programs, rs274 as the oracle."""
    from hypothesis import HealthCheck, given, settings
    from hypothesis import strategies as st
    from test_fuzz_gcode import block

    out = tmp_path_factory.mktemp("diff")
    counter = iter(range(10**6))

    @settings(
        derandomize=True,
        max_examples=60,
        deadline=None,
        database=None,
        suppress_health_check=list(HealthCheck),
    )
    @given(st.lists(block(), max_size=10))
    def check(blocks: list[str]) -> None:
        # G6.2 is not LinuxCNC; LinuxCNC's G5.2 under G93 and degenerate G5.2 curves are known
        # differences (documented), so those blocks are left out here.
        kept = [b for b in blocks if "G6.2" not in b and "G5.2" not in b]
        path = out / f"p{next(counter)}.ngc"
        path.write_text("G21 G90 G17 G94\n" + "\n".join(kept) + "\nM2\n")
        check_agreement(path, run_rs274(path))

    check()


def _random_cycle_program(rng: random.Random) -> str:
    """Canned cycles with random words: planes, G90/G91, G98/G99, sticky and missing words."""
    lines = ["G21 G90 G17 F300", "G0 X-30 Y-30 Z5", rng.choice(["G98", "G99"])]
    if rng.random() < 0.3:
        lines.append(rng.choice(["G18", "G19"]))
    if rng.random() < 0.3:
        lines.append("G91")
    for _ in range(rng.randint(1, 5)):
        code = rng.choice(["G81", "G82", "G83", "G73", "G85", "G89", ""])
        words = [f"{a}{rng.randint(-20, 20)}" for a in "XYZ" if rng.random() < 0.6]
        if rng.random() < 0.7:
            words.append(f"R{rng.randint(-5, 10)}")
        if code in ("G82", "G89") or rng.random() < 0.1:
            words.append(f"P{rng.choice([0.1, 0.5, 1])}")
        if code in ("G83", "G73") or rng.random() < 0.1:
            words.append(f"Q{rng.choice([0.5, 1.5, 3])}")
        if rng.random() < 0.3:
            words.append(f"L{rng.randint(1, 4)}")
        if rng.random() < 0.2:
            words.append(rng.choice(["G98", "G99"]))
        lines.append(" ".join([code, *words]).strip())
        if rng.random() < 0.15:
            lines.append(f"G0 X{rng.randint(-5, 5)}")
    return "\n".join([*lines, "G80", "M2"]) + "\n"


@pytest.mark.skipif(shutil.which("rs274") is None, reason="LinuxCNC rs274 not installed")
def test_random_canned_cycles_agree_with_live_rs274(tmp_path: Path) -> None:
    """Differential test: 60 seeded random canned-cycle programs, rs274 as the oracle."""
    rng = random.Random(12)
    for k in range(60):
        path = tmp_path / f"cycles_{k}.ngc"
        path.write_text(_random_cycle_program(rng))
        try:
            check_agreement(path, run_rs274(path))
        except AssertionError as exc:
            raise AssertionError(f"program {k}:\n{path.read_text()}\n{exc}") from None
