"""Random cutter-compensation programs against rs274 (a local tool, not a test module).

``python tests/gcode/random_comp_compare.py [SEED] [N]`` writes N seeded random programs (G41,
G42, G41.1, G42.1 with tools of the fixture table, XY or XZ plane, lines, arcs, rapids and helical
moves, then G40 and an exit move) to a temporary directory, checks each like the agreement tests
do and prints the ones that differ, then the count.
"""

from __future__ import annotations

import random
import sys
import tempfile
from pathlib import Path

import pytest
from rs274_tools import run_rs274
from test_rs274_agreement import check_agreement


def random_comp_program(rng: random.Random) -> str:
    xz = rng.random() < 0.3
    a1, a2 = ("Z", "X") if xz else ("X", "Y")
    lines = ["G21 G90 G18 F300" if xz else "G21 G90 G17 F300", "G0 X-30 Y-30 Z5"]
    side = rng.choice(["G41", "G42", f"G41.1 D{rng.randint(1, 6)}", f"G42.1 D{rng.randint(1, 6)}"])
    if side in ("G41", "G42"):
        lines.append(f"T{rng.choice([1, 2, 10, 11, 12, 13, 20])} M6")
    lines += [side, f"G1 {a1}0 {a2}0"]
    x = y = 0
    for _ in range(rng.randint(2, 7)):
        nx = x + rng.choice([-1, 1]) * rng.randint(5, 40)
        ny = y + rng.choice([-1, 1]) * rng.randint(5, 40)
        if rng.random() < 0.3:
            nx = x
        elif rng.random() < 0.3:
            ny = y
        r = rng.random()
        if r < 0.35:
            chord = ((nx - x) ** 2 + (ny - y) ** 2) ** 0.5
            radius = chord / 2 * rng.choice([1.0001, 1.2, 2, 3])
            lines.append(f"{rng.choice(['G2', 'G3'])} {a1}{nx} {a2}{ny} R{radius:.4f}")
        elif r < 0.45 and not xz:
            lines.append(f"G1 {a1}{nx} {a2}{ny} Z{rng.randint(-3, 3)}")
        elif r < 0.5:
            lines.append(f"G0 {a1}{nx} {a2}{ny}")
        else:
            lines.append(f"G1 {a1}{nx} {a2}{ny}")
        x, y = nx, ny
    lines += ["G40", f"G1 {a1}{x + 50} {a2}{y + 50}", "M2"]
    return "\n".join(lines) + "\n"


def main(seed: int = 1, n: int = 60) -> int:
    rng = random.Random(seed)
    bad = 0
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(n):
            path = Path(tmp) / f"comp_{seed}_{k}.ngc"
            path.write_text(random_comp_program(rng))
            try:
                check_agreement(path, run_rs274(path))
            except (Exception, pytest.fail.Exception) as exc:  # every kind of disagreement
                bad += 1
                text = path.read_text().replace("\n", " | ")
                print(f"differs: {text}\n   {type(exc).__name__}: {str(exc)[:200]}")
    print(f"seed {seed}: {n - bad} of {n} agree")
    return 0


if __name__ == "__main__":
    args = [int(a) for a in sys.argv[1:]]
    sys.exit(main(*args))
