"""The interpreter's columnar record of G1 moves (program.StraightRecord) and the lazy path's
screen that takes the sure runs from it: the same result as the screen of every item."""

from __future__ import annotations

import dataclasses
import random

import numpy as np
import pytest

from cnc_emu.bench.pipeline import SEED
from cnc_emu.config import load_machine
from cnc_emu.gcode import parse_string
from cnc_emu.gcode.program import LineMove, Program
from cnc_emu.geometry import lazy_path as lp
from cnc_emu.samples.cam import generate_cam_program

MACHINE = load_machine("default")


def _same(a: tuple, b: tuple) -> None:
    segs_a, stops_a, dwell_a, events_a, feeds_a, len_a = a
    segs_b, stops_b, dwell_b, events_b, feeds_b, len_b = b
    assert len(segs_a) == len(segs_b)
    for x, y in zip(segs_a, segs_b, strict=True):
        # a kept move is the programmed item itself; a built one compares by its segment
        assert x is y or (type(x) is type(y) and not isinstance(x, LineMove) and x.line == y.line)
    assert stops_a == stops_b
    assert dwell_a == dwell_b
    assert events_a == events_b
    assert feeds_a.tobytes() == feeds_b.tobytes()
    assert len_a == len_b  # bit for bit: the same additions in the same order


def _degenerate_program(rng: random.Random, n: int) -> str:
    """G1 runs with zero, tiny (either side of 2 * MIN_LENGTH) and ordinary steps, arcs,
    rapids, dwells and spindle events."""
    lines = ["G21 G90 G17 G64 F1200", "G0 X0 Y0 Z0", "M3 S1000"]
    x = y = 0.0
    for _ in range(n):
        r = rng.random()
        if r < 0.05:
            lines.append(f"G1 X{x:.12f}")  # zero length: no move at all
        elif r < 0.25:
            x += rng.choice((1e-10, 1.5e-9, 1.9999e-9, 2e-9, 2.0001e-9, 3e-9, 1e-8))
            lines.append(f"G1 X{x:.12f} Y{y:.12f}")
        elif r < 0.30:
            lines.append("G4 P0.1")
        elif r < 0.33:
            lines.append("M5" if rng.random() < 0.5 else "M3 S2000")
        elif r < 0.37:
            lines.append(f"G2 X{x + 2.0:.6f} Y{y:.6f} I1 J0")
            x += 2.0
        elif r < 0.40:
            lines.append(f"G0 X{x:.6f} Y{y + 1.0:.6f}")
            y += 1.0
        else:
            x += rng.uniform(-1.0, 1.0)
            y += rng.uniform(-1.0, 1.0)
            x, y = max(-100.0, min(100.0, x)), max(-80.0, min(80.0, y))
            lines.append(f"G1 X{x:.6f} Y{y:.6f} F{rng.choice((600, 1200, 3000))}")
    lines.append("M2")
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_record_screen_equals_item_screen(seed: int) -> None:
    prog = parse_string(_degenerate_program(random.Random(seed), 600), "t", MACHINE)
    assert prog.straight is not None and prog.straight.items is prog.items
    vals = np.frombuffer(prog.straight.values).reshape(-1, 4)
    assert (vals[:, 1] < 2 * 1e-9).any()  # some recorded move is not sure
    with_rec = lp._deferred_program(prog, MACHINE)
    _same(with_rec, lp._deferred_program(prog, MACHINE, use_record=False))
    _same(with_rec, lp._deferred_program(Program(items=prog.items, file=prog.file), MACHINE))


def test_record_on_a_cam_program() -> None:
    prog = parse_string(generate_cam_program(400, SEED), "cam", MACHINE)
    assert prog.screen is not None and prog.screen.items is prog.items
    mask = lp._sure_moves(prog.screen)
    assert mask.sum() > len(prog.items) // 2
    _same(lp._deferred_program(prog, MACHINE), lp._deferred_program(prog, MACHINE, False))


def test_record_ignored_for_other_items() -> None:
    prog = parse_string(_degenerate_program(random.Random(7), 200), "t", MACHINE)
    items = list(prog.items)
    k = next(i for i, it in enumerate(items) if isinstance(it, LineMove))
    items[k] = dataclasses.replace(items[k], end=(1e-12, 0.0, 0.0), feed=1.0)
    changed = dataclasses.replace(prog, items=tuple(items))
    assert changed.straight is prog.straight and changed.screen is prog.screen
    # both bound to the original items only: the screen of the changed ones is computed anew
    assert lp._screen(changed) is not prog.screen
    _same(
        lp._deferred_program(changed, MACHINE),
        lp._deferred_program(changed, MACHINE, use_record=False),
    )


def test_record_with_cutter_compensation() -> None:
    src = (
        "G21 G90 G17 F600\nG0 X0 Y0\nG41.1 D2 G1 X10 Y0\nG1 X10 Y10\nG1 X0 Y10\n"
        "G1 X0 Y0\nG40 G1 X-5 Y-5\nM2\n"
    )
    prog = parse_string(src, "comp", MACHINE)
    assert prog.straight is None  # the compensation replaced recorded moves: not bound
    _same(lp._deferred_program(prog, MACHINE), lp._deferred_program(prog, MACHINE, False))


def _same_screen(a, b) -> None:
    """Bit-identical columns (NaN where NaN)."""
    assert a.items is b.items
    for name in ("kind", "chord", "estimate", "feed", "rapids", "rapid_dir"):
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype and x.shape == y.shape, name
        assert x.tobytes() == y.tobytes(), name


@pytest.mark.parametrize("seed", [4, 5])
def test_interpreter_screen_equals_item_screen(seed: int) -> None:
    from cnc_emu.gcode.program import MoveScreen
    from cnc_emu.gcode.screen import screen_items

    prog = parse_string(_degenerate_program(random.Random(seed), 600), "t", MACHINE)
    scr = prog.screen
    assert scr is not None and scr.items is prog.items and lp._screen(prog) is scr
    _same_screen(scr, screen_items(prog.items))  # every item one by one
    kinds = set(scr.kind.tolist())
    assert {MoveScreen.LINE, MoveScreen.RAPID, MoveScreen.ARC, MoveScreen.OTHER} <= kinds
    assert np.isnan(scr.chord[scr.kind == MoveScreen.OTHER]).all()  # dwells, events


def test_interpreter_screen_of_a_cam_program() -> None:
    from cnc_emu.gcode.program import MoveScreen
    from cnc_emu.gcode.screen import screen_items

    prog = parse_string(generate_cam_program(400, SEED), "cam", MACHINE)
    _same_screen(prog.screen, screen_items(prog.items))
    assert (prog.screen.kind == MoveScreen.NURBS).any()
    _same(lp._deferred_program(prog, MACHINE), lp._deferred_program(prog, MACHINE, False))
