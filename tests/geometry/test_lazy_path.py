"""LazyPath: the same geometry as the eager Path, built window by window."""

from pathlib import Path as FsPath

import numpy as np
import pytest

from cnc_emu.config import load_machine
from cnc_emu.controller import run_program
from cnc_emu.errors import GcodeError
from cnc_emu.gcode import parse_file, parse_string
from cnc_emu.gcode.program import Dwell, LineMove, PathMode, Program, RapidMove
from cnc_emu.geometry import Path
from cnc_emu.geometry import lazy_path as lp
from cnc_emu.geometry.lazy_path import LazyPath
from cnc_emu.samples.cam import generate_cam_program
from cnc_emu.samples.programs import raster_program

SAMPLES = FsPath(__file__).resolve().parents[2] / "gcode_samples"


def assert_same(eager: Path, lazy: LazyPath) -> None:
    """Bit-identical segments (curves sampled), junctions, arc lengths, events and dwells."""
    assert len(lazy.segments) == len(eager.segments)
    for i, (a, b) in enumerate(zip(eager.segments, lazy.segments, strict=True)):
        assert type(a.curve) is type(b.curve), i
        assert (a.kind, a.feed, a.line, a.path_mode) == (b.kind, b.feed, b.line, b.path_mode), i
        u = np.linspace(*a.curve.interval, 9)
        assert np.array_equal(a.curve(u), b.curve(u)), i
        assert a.curve.length == b.curve.length, i
    assert list(lazy.junctions) == list(eager.junctions)
    assert np.array_equal(np.asarray(lazy.s_start), eager.s_start)
    assert list(lazy.events) == list(eager.events)
    assert (lazy.start_dwell_s, lazy.end_dwell_s) == (eager.start_dwell_s, eager.end_dwell_s)
    assert lazy.length == eager.length


def _cam(n: int, seed: int = 3):
    m = load_machine("default")
    return parse_string(generate_cam_program(n, seed), f"<cam {n}>", m), m


@pytest.mark.parametrize("mode", ["compress", "blend", "off"])
def test_cam_program_same_as_eager(mode, monkeypatch):
    # small windows: many window boundaries (and overlaps) inside the program
    monkeypatch.setattr(lp, "FIRST_WINDOW", 8)
    monkeypatch.setattr(lp, "WINDOW", 24)
    program, m = _cam(160)
    eager = Path.from_program(program, m, smoothing=mode)
    lazy = LazyPath.from_program(program, m, smoothing=mode)
    lazy.segments[0]
    assert not lazy.complete and lazy.built < len(eager.segments)  # built on demand
    assert_same(eager, lazy)


def test_dense_g64_program_same_as_eager(monkeypatch):
    monkeypatch.setattr(lp, "FIRST_WINDOW", 16)
    monkeypatch.setattr(lp, "WINDOW", 40)
    m = load_machine("hsc")
    program = parse_string(raster_program(size=6.0), "<raster>", m)
    for mode in ("compress", "blend"):
        assert_same(
            Path.from_program(program, m, smoothing=mode),
            LazyPath.from_program(program, m, smoothing=mode),
        )


@pytest.mark.parametrize("name", ["star.ngc", "fan.ngc", "cam_part.ngc"])
def test_samples_same_as_eager(name):
    m = load_machine("paper-star" if name == "star.ngc" else "default")
    program = parse_file(SAMPLES / name, m)
    assert_same(Path.from_program(program, m), LazyPath.from_program(program, m))


def test_stops_dwells_and_events_map_like_eager(monkeypatch):
    monkeypatch.setattr(lp, "FIRST_WINDOW", 2)
    monkeypatch.setattr(lp, "WINDOW", 3)
    m = load_machine("default")
    items = [Dwell(1, 0.25), RapidMove(2, (0, 0, 0), (5, 0, 0))]
    x = 5.0
    for k in range(40):
        mode = PathMode.EXACT_STOP if k % 13 == 7 else PathMode.BLEND
        y = 0.3 * (k % 2)
        items.append(LineMove(3 + k, (x, 0.3 * ((k + 1) % 2), 0), (x + 1, y, 0), 40.0, mode))
        x += 1
        if k % 11 == 5:
            items.append(Dwell(60 + k, 0.1))
        if k % 17 == 3:  # a zero-length move (dropped, before and after the deferral)
            items.append(LineMove(120 + k, (x, y, 0), (x, y, 0), 40.0))
    program = Program(tuple(items))
    for mode in ("compress", "blend", "off"):
        assert_same(
            Path.from_program(program, m, smoothing=mode),
            LazyPath.from_program(program, m, smoothing=mode),
        )


def test_a_bad_move_fails_before_any_motion():
    m = load_machine("default")
    text = "G21 G90 G64 P0.01\nG1 X1 F600\n" + "G1 X2 Y1\nG1 X3 Y0\n" * 500 + "G0 A5\nM30\n"
    with pytest.raises(GcodeError) as exc:
        LazyPath.from_program(parse_string(text, "<bad>", m), m)
    assert ":1003:" in str(exc.value)  # the rapid on the unconfigured axis, at its line


def test_run_with_a_lazy_path_gives_the_eager_setpoints():
    program, m = _cam(120)
    lazy = run_program(program, m, metrics=False)
    eager = run_program(Path.from_program(program, m), m, metrics=False)
    assert np.array_equal(lazy.setpoints.xyz, eager.setpoints.xyz)
    assert np.array_equal(lazy.setpoints.t, eager.setpoints.t)
    assert [e.t for e in lazy.events] == [e.t for e in eager.events]
    assert lazy.summary["machining_time_s"] == eager.summary["machining_time_s"]


def _edge_moves() -> list:
    """Moves at the edges of the deferral screen: each is deferred or built now as the screen
    decides, and must come out as the eager path's (kept, dropped or a spiral)."""
    from cnc_emu.gcode.program import ArcMove, NurbsMove

    kv = (0.0, 0.0, 0.0, 0.0, 0.5, 1.0, 1.0, 1.0, 1.0)
    items: list = [RapidMove(1, (0.0, 0.0, 0.0), (1.0, 1.0, 0.5))]
    p = (1.0, 1.0, 0.5)
    for k, d in enumerate((3e-9, 1.5e-9, 1.0000001e-9, 1e-9, 0.5e-9, 0.0, 1.0)):
        q = (p[0] + d, p[1], p[2])
        items.append(LineMove(10 + k, p, q, 40.0))
        p = q
    # arcs: a normal one, a spiral (end radius differs), a full circle, a tiny one
    c = (p[0] - 2.0, p[1], p[2])
    items.append(ArcMove(30, p, (c[0], c[1] + 2.0, p[2]), c, (0, 0, 1), 1, 30.0))
    p = (c[0], c[1] + 2.0, p[2])
    items.append(ArcMove(31, p, (c[0] - 2.0001, c[1], p[2]), c, (0, 0, 1), 1, 30.0))
    p = (c[0] - 2.0001, c[1], p[2])
    items.append(ArcMove(32, p, p, (p[0] + 1.0, p[1], p[2]), (0, 0, 1), -1, 30.0))
    tiny = (p[0] + 1e-10, p[1] + 1e-10, p[2])
    items.append(ArcMove(33, p, tiny, (p[0] + 5e-11, p[1], p[2]), (0, 0, 1), 1, 30.0))
    p = tiny
    # NURBS: a normal one, a closed one, inner knots very close to an end
    for k, knots in enumerate(
        (kv, kv, (0, 0, 0, 0, 1e-12, 1, 1, 1, 1), (0, 0, 0, 0, 1 - 1e-12, 1, 1, 1, 1))
    ):
        closed = k == 1
        pts = (
            p,
            (p[0] + 1, p[1] + 1, p[2]),
            (p[0] + 2, p[1] - 1, p[2]),
            (p[0] + 1, p[1] - 2, p[2]),
        )
        end = p if closed else (p[0] + 3, p[1], p[2])
        pts = (*pts, end)
        items.append(NurbsMove(40 + k, p, end, 3, knots, pts, (1.0, 2.0, 1.0, 1.0, 1.0), 30.0))
        p = end
    items.append(RapidMove(50, p, (p[0], p[1], p[2] + 3.0)))
    return items


def test_edge_moves_deferred_or_built_as_eager():
    m = load_machine("default")
    program = Program(tuple(_edge_moves()))
    eager = Path.from_program(program, m, smoothing="off")
    lazy = LazyPath.from_program(program, m, smoothing="off")
    feeds = lazy.programmed_feeds()
    from cnc_emu.geometry.path import _program_segments

    segs = _program_segments(program, m)[0]
    assert np.array_equal(feeds, [s.feed for s in segs])  # rapids' too, bit for bit
    assert_same(eager, lazy)


def test_programmed_feeds_and_length_before_any_build():
    program, m = _cam(400)
    lazy = LazyPath.from_program(program, m)
    feeds = lazy.programmed_feeds()
    length = lazy.programmed_length()
    assert lazy.built == 0  # nothing built: every move of the program is deferred
    from cnc_emu.geometry.path import _program_segments

    segs = _program_segments(program, m)[0]
    assert np.array_equal(feeds, [s.feed for s in segs])
    eager = Path.from_program(program, m)
    # an estimate: the control polygons are a little longer than the curves, blends shorter
    assert 0.99 * eager.length < length < 1.05 * eager.length


@pytest.mark.parametrize(
    "bad",
    [
        "knots",  # not clamped
        "weight",  # a zero weight
        "nan",  # a control point not finite
        "radius",  # an arc about its own start
        "axis",  # a rapid along an axis the machine lacks
        "line",  # a line with an infinite end
    ],
)
@pytest.mark.parametrize("screened", [False, True])
def test_every_kind_of_bad_move_fails_at_load(bad, screened):
    from cnc_emu.gcode.program import ArcMove, NurbsMove
    from cnc_emu.gcode.screen import screen_items

    m = load_machine("default")
    if bad == "axis":
        m = m.replace(axes={k: v for k, v in m.axes.items() if k != "z"})
    good = [LineMove(1 + k, (float(k), 0.0, 0.0), (k + 1.0, 0.0, 0.0), 40.0) for k in range(300)]
    p = (300.0, 0.0, 0.0)
    kv = (0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 1.0)
    pts = (p, (301.0, 1.0, 0.0), (302.0, 1.0, 0.0), (303.0, 0.0, 0.0))
    w = (1.0, 1.0, 1.0, 1.0)
    if bad == "knots":
        move = NurbsMove(900, p, pts[-1], 3, (0.0, 0.0, 0.0, 0.1, 1.0, 1.0, 1.0, 1.0), pts, w, 30.0)
    elif bad == "weight":
        move = NurbsMove(900, p, pts[-1], 3, kv, pts, (1.0, 0.0, 1.0, 1.0), 30.0)
    elif bad == "nan":
        nan_pts = (p, (301.0, float("nan"), 0.0), pts[2], pts[3])
        move = NurbsMove(900, p, pts[-1], 3, kv, nan_pts, w, 30.0)
    elif bad == "radius":
        move = ArcMove(900, p, (301.0, 0.0, 0.0), p, (0.0, 0.0, 1.0), 1, 30.0)
    elif bad == "axis":
        move = RapidMove(900, p, (300.0, 0.0, 5.0))
    else:
        move = LineMove(900, p, (float("inf"), 0.0, 0.0), 40.0)
    items = (*good, move, *good[:5])
    # screened: with the screen's figures computed beforehand (as the interpreter does)
    program = Program(items, screen=screen_items(items) if screened else None)
    assert lp._screen(program) is program.screen or not screened
    with pytest.raises(GcodeError) as exc:
        LazyPath.from_program(program, m)
    assert ":900:" in str(exc.value)
    with pytest.raises(GcodeError):  # and the eager path says so too
        Path.from_program(program, m)


def test_a_degenerate_nurbs_far_ahead_fails_at_load_before_any_motion():
    # a degree-1 G6.2 whose two inner knots differ by one ulp: the interpreter takes it, but
    # normalized to [0, 1] they are equal (multiplicity 2 > degree 1), which Nurbs rejects;
    # the NURBS comes 3000 blocks after the start, far beyond the first window
    from cnc_emu.controller import Controller

    m = load_machine("default")
    body = "".join(f"G1 X{k % 50 + 1} Y{k % 2}\n" for k in range(3000))
    text = (
        "G21 G90 G17 G64 P0.01\nG1 X0 Y0 F600\n"
        + body
        + "G1 X0 Y0\nG6.2 P2 K0 X0 Y0 R1\nK0 X1 Y1\nK3.5 X2 Y0\nK3.5000000000000004 X3 Y1\n"
        + "K6\nK6\nG1 X5 Y5\nM2\n"
    )
    program = parse_string(text, "long.ngc", m)
    assert program.screen is not None and program.screen.items is program.items
    ctl = Controller(m, "tfss", "exact", "none")
    with pytest.raises(GcodeError) as exc:
        ctl.load(program)
    assert str(exc.value).startswith("long.ngc:3004:1: ")  # FILE:LINE:COL of its G6.2 block
    assert "multiplicity" in str(exc.value)
    assert ctl.path is None  # nothing to start: no motion
    with pytest.raises(RuntimeError):
        ctl.start()
    with pytest.raises(GcodeError, match="long.ngc:3004:1: "):  # the eager path agrees
        Path.from_program(program, m)
