"""The G-code corpus: every tests/gcode/corpus/NAME.ngc has NAME.expected.jsonl (the canonical
output of `cnc-emu parse`, reviewed by hand when recorded) or NAME.error ("LINE:COL: message").

A first-line comment ``(machine: NAME)`` selects a machine config (soft limits); otherwise none.
Re-record after a deliberate change with ``python tests/gcode/test_corpus_gcode.py``.
"""

from __future__ import annotations

import json
import math
import re
import sys
from pathlib import Path
from typing import Any

import pytest

from cnc_emu.commands.parse import item_to_dict
from cnc_emu.config import load_machine
from cnc_emu.errors import GcodeError
from cnc_emu.gcode import parse_file

CORPUS = Path(__file__).resolve().parent / "corpus"
FILES = sorted(CORPUS.glob("*.ngc"))
LOOP_LIMIT = 10_000


def _run(path: Path) -> list[dict[str, Any]]:
    first = path.read_text().splitlines()[0]
    m = re.match(r"\(machine:\s*([\w-]+)\)", first)
    machine = load_machine(m.group(1)) if m else None
    program = parse_file(path, machine, max_loop_iterations=LOOP_LIMIT)
    return [item_to_dict(it) for it in program.items]


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, float) or isinstance(b, float):
        return (
            isinstance(a, int | float)
            and isinstance(b, int | float)
            and math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-9)
        )
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    return a == b


@pytest.mark.parametrize("path", FILES, ids=[p.stem for p in FILES])
def test_corpus(path: Path) -> None:
    expected_err = path.with_suffix(".error")
    if expected_err.exists():
        with pytest.raises(GcodeError) as info:
            _run(path)
        got = f"{info.value.line}:{info.value.col}: {info.value.message}"
        assert got == expected_err.read_text().strip()
        return
    expected = [
        json.loads(ln) for ln in path.with_suffix(".expected.jsonl").read_text().splitlines()
    ]
    got = _run(path)
    assert len(got) == len(expected)
    for g, e in zip(got, expected):
        assert _same(g, e), (g, e)


def test_corpus_is_complete() -> None:
    assert len(FILES) >= 25
    for p in FILES:
        assert p.with_suffix(".error").exists() or p.with_suffix(".expected.jsonl").exists(), p


def record() -> None:
    """Write the expected files from the current interpreter (review the diff before commit)."""
    for path in FILES:
        try:
            items = _run(path)
        except GcodeError as exc:
            path.with_suffix(".error").write_text(f"{exc.line}:{exc.col}: {exc.message}\n")
            print(path.name, "error", exc)
            continue
        text = "".join(json.dumps(it) + "\n" for it in items)
        path.with_suffix(".expected.jsonl").write_text(text)
        print(path.name, len(items), "items")


if __name__ == "__main__":
    record()
    sys.exit(0)
