"""Write a long CAM-style program (default 100,000 lines) for parse and planning benchmarks.

Usage: python gcode_samples/make_long_program.py OUT.ngc [N_BLOCKS] [SEED]
The program is mostly short G1 segments with G2/G3 turn-arounds and cubic G6.2 finishing
blocks, inside the default machine's travel. N_BLOCKS must be at least 20,000.
"""

from __future__ import annotations

import sys
from pathlib import Path

from cnc_emu.gcode.bench import generate_cam_program

MIN_BLOCKS = 20_000


def main(argv: list[str]) -> int:
    if len(argv) < 2:
        print(__doc__, file=sys.stderr)
        return 2
    n = int(argv[2]) if len(argv) > 2 else 100_000
    seed = int(argv[3]) if len(argv) > 3 else 0
    if n < MIN_BLOCKS:
        print(f"N_BLOCKS must be at least {MIN_BLOCKS}", file=sys.stderr)
        return 2
    Path(argv[1]).write_text(generate_cam_program(n, seed))
    print(f"wrote {n} blocks to {argv[1]}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
