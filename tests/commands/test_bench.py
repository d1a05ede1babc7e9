"""`cnc-emu bench`: table and JSON plumbing, guarded pieces, and the quick pieces for real."""

from __future__ import annotations

import argparse
import json
import shutil

import pytest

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


@pytest.mark.skipif(shutil.which(bench_pieces.RS274) is None, reason="rs274 not installed")
def test_rs274_timing_is_positive() -> None:
    t = bench_pieces.time_rs274(bench_pieces.rs274_program(2000), repeats=1)
    assert 0 < t < 30


def test_quick_pieces_json(monkeypatch, capsys) -> None:
    """The real parser and first-setpoint pieces through `main --json` (other pieces stubbed)."""
    keep = {"G-code interpreter", "time to first setpoint"}
    monkeypatch.setattr(
        bench_pieces, "PIECES", [(g, f) for g, f in bench_pieces.PIECES if g in keep]
    )
    assert bench.main(argparse.Namespace(json=True, quick=True)) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["quick"] is True and out["machine"]["cpu_count"] >= 1
    figs = {(f["group"], f["name"]): f for f in out["figures"]}
    ttfs = [f for (g, _), f in figs.items() if g.startswith("time to first")]
    assert len(ttfs) == 2 and all(0 < f["ours"] < 60 for f in ttfs)
    assert ttfs[1]["ratio"] == pytest.approx(ttfs[1]["ours"] / ttfs[0]["ours"])
    parser = [f for (g, _), f in figs.items() if g == "G-code interpreter"]
    assert parser and all(f["ours"] > 100 for f in parser)  # lines/s


def test_planning_pieces_have_their_peers() -> None:
    pytest.importorskip("ruckig")
    pytest.importorskip("toppra")
    pytest.importorskip("cnc_emu.planning.bench")
    sc = bench_pieces.piece_scurve(True)
    assert [f.name for f in sc] == ["max |duration − ruckig duration|", "segments/s"]
    assert sc[1].peer_name == "ruckig" and sc[1].ratio > 0
    assert sc[0].ours < 1e-6  # same durations as ruckig on the same cases
    mt = bench_pieces.piece_mttp(True)
    assert {f.group for f in mt} == {
        "MTTP vs toppra, star, 252 grid points",
        "MTTP vs toppra, star, 1000 grid points",
    }
    trav = [f for f in mt if f.name == "reachability traversal time"]
    assert len(trav) == 2 and all(f.peer_name == "toppra" for f in trav)
    assert all(abs(f.ratio - 1.0) < 0.05 for f in trav)  # same problem, same optimum


def test_peak_memory_in_a_fresh_process() -> None:
    d = bench_pieces.peak_memory(250)
    assert d["setpoints"] > 1000
    assert 10 < d["base_mib"] <= d["peak_mib"] < 4096
