"""`cnc-emu bench`: table and JSON plumbing, guarded pieces, and the quick pieces for real."""

from __future__ import annotations

import importlib.util
import json
import shutil
import subprocess
import sys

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


def test_bench_quick_json_end_to_end() -> None:
    """`cnc-emu bench --quick --json` in a fresh process (~40 s on the 2-core dev machine)."""
    proc = subprocess.run(
        [sys.executable, "-m", "cnc_emu", "bench", "--quick", "--json"],
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = json.loads(proc.stdout)
    assert out["quick"] is True and out["machine"]["cpu_count"] >= 1
    figs = out["figures"]
    missing = [f for f in figs if f["name"] == "n/a"]
    assert not missing, missing  # every room provides its bench helper
    by = {(f["group"], f["name"]): f for f in figs}

    def one(group_prefix: str, name: str) -> dict:
        (f,) = [f for (g, n), f in by.items() if g.startswith(group_prefix) and n == name]
        return f

    ttfs = one("time to first setpoint", "2000-block program")
    assert 0 < ttfs["peer"] and ttfs["ratio"] == pytest.approx(ttfs["ours"] / ttfs["peer"])
    assert one("7-phase", "max |duration − ruckig duration|")["ours"] < 1e-6
    assert one("7-phase", "segments/s")["peer_name"] == "ruckig"
    assert one("offline interpolation", "setpoints/s (exact mapper)")["ours"] > 1e4
    assert one("lockstep", "real-time factor, full pipeline (star, tfss)")["ours"] > 0
    for name in ("jitter p50", "jitter p99", "jitter max", "deadline misses", "frames lost"):
        assert one("real time 1 kHz", name)["ours"] >= 0
    mem = one("peak memory", "peak RSS (full run, tfss, link none)")
    assert 10 < mem["ours"] < 8192
    parser = one("G-code interpreter", "lines/s, CAM program 5000 lines (G0–G3 + G6.2)")
    assert parser["ours"] > 100
    if shutil.which(bench_pieces.RS274):
        rs = [f for (g, _), f in by.items() if g == "G-code interpreter" and f["peer"]]
        assert rs and rs[0]["peer_name"] == "rs274"
    plan = one("TFSS planning vs toppra", "star: planning time")
    assert plan["ours"] > 0 and (plan["peer"] is None or plan["peer_name"] == "toppra")
    rate = one("TFSS planning time vs machining time", "CAM program 2000 blocks: planning time")
    assert rate["peer_name"] == "machining time" and rate["peer"] > 10
    assert one("offline interpolation", "setpoints/s (exact mapper, NURBS path)")["ours"] > 1e4
    trav = [f for (g, n), f in by.items() if g.startswith("MTTP") and n.endswith("traversal time")]
    assert len(trav) == 6
    if importlib.util.find_spec("toppra") is not None:
        # the same problem: every solver's traversal time is toppra's within a few percent
        assert all(abs(f["ratio"] - 1.0) < 0.05 for f in trav), trav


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
