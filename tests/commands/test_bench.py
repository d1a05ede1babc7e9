"""`cnc-emu bench`: table and JSON plumbing, guarded pieces, and the quick pieces for real."""

from __future__ import annotations

import json

from cnc_emu.commands import bench, bench_pieces
from cnc_emu.commands.bench import Piece, figures_table, format_value, run_pieces
from cnc_emu.commands.bench_pieces import Figure


def test_ratio() -> None:
    assert Figure("g", "n", 2.0, peer=4.0).ratio == 0.5
    assert Figure("g", "n", 2.0).ratio is None
    assert Figure("g", "n", None, peer=1.0).ratio is None
    assert Figure("g", "n", 1.0, peer=0.0).ratio is None


def test_missing_pieces_report_na() -> None:
    def missing(quick: bool) -> list[Figure]:
        bench_pieces._helper("cnc_emu.no_such_room.bench", "fn")
        return []

    def no_fn(quick: bool) -> list[Figure]:
        bench_pieces._helper("cnc_emu.gcode.bench", "no_such_function")
        return []

    def broken(quick: bool) -> list[Figure]:
        raise RuntimeError("boom")

    def fine(quick: bool) -> list[Figure]:
        return [Figure("fine", "x", 1.5 if quick else 2.5, "s")]

    figs = run_pieces(
        [Piece("a", missing), Piece("b", no_fn), Piece("c", broken), Piece("fine", fine)], True
    )
    assert [f.name for f in figs] == ["n/a", "n/a", "n/a", "x"]
    assert "cnc_emu.no_such_room" in figs[0].note
    assert "no_such_function" in figs[1].note
    assert figs[2].note == "failed: RuntimeError: boom"
    assert figs[3].ours == 1.5


def test_table_and_format() -> None:
    from rich.console import Console

    info = bench.machine_info()
    assert info["cpu_count"] >= 1 and info["python"].count(".") == 2
    figs = [
        Figure("MTTP", "solve time", 0.002, "s", 0.004, "toppra"),
        Figure("MTTP", "traversal time", 1.0, "s", 1.0, "toppra"),
        Figure("other", "n/a", None, note="not available"),
    ]
    console = Console(width=200, record=True)
    console.print(figures_table(figs, info))
    text = console.export_text()
    assert "0.002 s" in text and "0.004 s (toppra)" in text and "0.5" in text
    assert text.count("MTTP") == 1  # the group is printed once
    assert format_value(None, "s") == "n/a"
    assert format_value(3.0, "count") == "3"


def test_generic_figures() -> None:
    figs = bench_pieces.generic_figures("g", {"a_s": 1.0, "n": 3, "name": "x", "ok": True})
    assert [(f.name, f.unit) for f in figs] == [("a_s", "s"), ("n", "")]


def test_rs274_program_drops_g62() -> None:
    text = bench_pieces.rs274_program(600)
    assert "G6.2" not in text and text.rstrip().endswith("%")
    assert "G2" in text or "G3" in text


def test_every_piece_names_an_existing_helper() -> None:
    """Every room provides the bench helper its piece asks for (no "n/a" from a missing one);
    the figures themselves are measured by `cnc-emu bench`, not by the tests."""
    import importlib
    import inspect
    import re

    src = inspect.getsource(bench_pieces)
    wanted = set(re.findall(r'_helper\("([\w.]+)", "(\w+)"\)', src))
    assert len(wanted) >= 7, wanted
    for module, name in sorted(wanted):
        assert callable(getattr(importlib.import_module(module), name)), (module, name)
    assert len(bench.default_pieces()) == len(bench_pieces.PIECES) >= 7


def test_bench_json_plumbing(monkeypatch, capsys) -> None:
    """`cnc-emu bench --json` prints every figure of every piece, with its ratio."""
    import argparse

    def piece(quick: bool) -> list[Figure]:
        return [Figure("g", "x", 2.0 if quick else 3.0, "s", 4.0, "peer")]

    monkeypatch.setattr(bench, "default_pieces", lambda: [Piece("g", piece)] * 2)
    assert bench.main(argparse.Namespace(json=True, quick=True, markdown=False)) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["quick"] is True and out["machine"]["cpu_count"] >= 1
    assert [(f["name"], f["ours"], f["ratio"]) for f in out["figures"]] == [("x", 2.0, 0.5)] * 2


def test_markdown_table() -> None:
    info = bench.machine_info()
    figs = [
        Figure("MTTP", "solve time", 0.002, "s", 0.004, "toppra"),
        Figure("MTTP", "max |a − b|", 1.0, "s"),
    ]
    md = bench.figures_markdown(figs, info).splitlines()
    assert md[0].startswith("| benchmark |") and md[1].startswith("|---")
    assert md[2] == "| MTTP | solve time | 0.002 s | 0.004 s (toppra) | 0.5 |  |"
    assert md[3].startswith("|  | max \\|a − b\\| | 1 s |")
    assert md[-1].startswith("Measured on ") and f"{info['cpu_count']} CPUs" in md[-1]
