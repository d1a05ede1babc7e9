"""The backplot (sampling through the curve protocol, rasterising, views) and the streamed plan
(motion from the first planned chunk while the planner runs ahead)."""

from __future__ import annotations

import asyncio
import threading
from pathlib import Path

import numpy as np
import pytest
from textual.app import App, ComposeResult
from tui_helpers import SAMPLES, wait_until, zigzag
from tui_helpers import planned as _planned

from cnc_emu.config import load_machine
from cnc_emu.controller import load_path
from cnc_emu.gcode import parse_string
from cnc_emu.geometry.curves import Curve
from cnc_emu.geometry.path import Path as GPath
from cnc_emu.geometry.path import PathSegment, SegmentKind
from cnc_emu.planning import get_planner
from cnc_emu.tui.app import CncEmuApp
from cnc_emu.tui.backplot import _TOOL, Backplot, Canvas, feed_level, project, sample_path
from cnc_emu.tui.session import Session
from cnc_emu.tui.telemetry_ring import History, RunState, TelemetryRing

STAR = load_machine("paper-star")


class Parabola(Curve):
    """A curve the backplot knows nothing about: only the protocol (derivatives)."""

    @property
    def interval(self) -> tuple[float, float]:
        return (0.0, 1.0)

    def derivatives(self, u, n: int = 3) -> list[np.ndarray]:  # noqa: ANN001
        u = np.atleast_1d(np.asarray(u, dtype=float))
        z = np.zeros_like(u)
        out = [np.column_stack([20 * u, 10 * u**2, z])]
        out.append(np.column_stack([np.full_like(u, 20.0), 20 * u, z]))
        out.append(np.column_stack([z, np.full_like(u, 20.0), z]))
        out.append(np.column_stack([z, z, z]))
        return out[: n + 1]


def test_sample_path_follows_any_curve_within_the_display_chord() -> None:
    seg = PathSegment(Parabola(), SegmentKind.FEED, feed=10.0, line=1)
    tp = sample_path(GPath.from_segments([seg]), tol_mm=0.01)
    assert len(tp.xyz) > 10  # curved: more than its two ends
    # oracle: the exact curve at the parameter of each chord's midpoint (x = 20 u)
    mid = (tp.xyz[1:] + tp.xyz[:-1]) / 2
    exact_y = 10 * (mid[:, 0] / 20) ** 2
    assert np.max(np.abs(mid[:, 1] - exact_y)) <= 0.01 * 1.01
    assert tp.xyz[0] == pytest.approx([0, 0, 0]) and tp.xyz[-1] == pytest.approx([20, 10, 0])


def test_sample_path_of_a_program_keeps_every_segment_end() -> None:
    prog = parse_string(zigzag(40, pitch=1.0, width=20), machine=STAR)
    path = load_path(prog, STAR)
    tp = sample_path(path)
    ends = np.array([s.curve.end for s in path.segments])
    assert np.allclose(tp.xyz[tp.seg_start[1:] - 1], ends)
    assert len(tp.seg_start) == len(path.segments) + 1
    assert np.all(np.diff(tp.s) >= -1e-12) and tp.s[-1] == pytest.approx(path.length)


def test_canvas_draws_a_line_dot_by_dot() -> None:
    c = Canvas(4, 2)  # 8 × 8 dots
    c.polyline(np.array([0.0, 7.0]), np.array([1.0, 1.0]), 5)
    # dot row 1 of every cell of the top row: braille bit 0x02 in both columns = 0x12
    assert c.bits[0].tolist() == [0x12] * 4 and c.bits[1].tolist() == [0] * 4
    assert set(c.color[0].tolist()) == {5}
    text = "".join(seg.text for seg in c.strips(__import__("rich.style").style.Style())[0])
    assert text == chr(0x2812) * 4


def test_projection_views() -> None:
    p = np.array([[1.0, 2.0, 3.0]])
    assert project(p, "XY").tolist() == [[1, 2]]
    assert project(p, "XZ").tolist() == [[1, 3]]
    assert project(p, "YZ").tolist() == [[2, 3]]
    iso = project(p, "ISO")[0]
    assert iso[0] == pytest.approx((1 - 2) * np.cos(np.pi / 6)) and iso[1] == pytest.approx(4.5)


class _PlotApp(App):
    def compose(self) -> ComposeResult:
        yield Backplot(id="bp")


def test_backplot_zoom_pan_and_a_5000_segment_program_cost_the_screen_not_the_data() -> None:
    lines = ["G21 G90 G0 X0 Y0", "G1 F3000"]
    rng = np.random.default_rng(14)
    pts = np.cumsum(rng.normal(0, 0.5, (5000, 2)), axis=0)
    pts -= pts.min(axis=0)
    pts *= 200 / pts.max()
    lines += [f"X{x:.4f} Y{y:.4f}" for x, y in pts]
    prog = parse_string("\n".join(lines), machine=STAR)
    path = load_path(prog, STAR)
    assert len(path.segments) >= 4990
    tp = sample_path(path)

    async def go() -> None:
        app = _PlotApp()
        async with app.run_test(size=(80, 30)) as pilot:
            bp = app.query_one(Backplot)
            bp.set_path(tp, 50.0)
            await pilot.pause()
            fit = bp.compose_canvas()
            rows, cols = fit.bits.shape
            assert (rows, cols) == (bp.content_size.height - 1, bp.content_size.width)
            # the frame is one strip per row with at most one segment per cell, however many
            # segments the program has (rasterising is the decimation)
            strips = fit.strips(bp.rich_style)
            assert len(strips) == rows and all(len(list(s)) <= cols for s in strips)
            lit_fit = int(np.count_nonzero(fit.bits))
            # fit: the whole path is on the canvas (its ends are dots inside it)
            x, y = bp.to_dots(tp.xyz[[0, -1]], fit)
            assert np.all((x >= 0) & (x < 2 * cols) & (y >= 0) & (y < 4 * rows))
            bp.action_zoom(2)
            zoomed = bp.compose_canvas()
            x, y = bp.to_dots(tp.xyz, zoomed)
            inside = (x >= 0) & (x < 2 * cols) & (y >= 0) & (y < 4 * rows)
            assert 0 < inside.mean() < 0.9  # zoomed in: part of the path leaves the view
            bp.action_pan(1, 0)
            c_before = bp.transform(zoomed)[0]
            bp.action_pan(1, 0)
            assert bp.transform(zoomed)[0][0] > c_before[0]  # pans right
            bp.action_fit()
            assert int(np.count_nonzero(bp.compose_canvas().bits)) == lit_fit
            bp.action_next_view()
            assert bp.view == "XZ"

    asyncio.run(go())


def test_plan_streams_in_chunks_and_matches_the_whole_plan(
    session: Session, tmp_path: Path
) -> None:
    f = tmp_path / "zig.ngc"
    f.write_text(zigzag(40, pitch=1.0, width=20))
    assert session.load(f).error is None
    fractions: list[float] = []
    growth = session.plan_stream(lambda g: fractions.append(g.view().fraction))
    from cnc_emu.tui.panels import FeedPlot

    class _Feed(App):
        def compose(self) -> ComposeResult:
            yield FeedPlot()

    async def title() -> tuple[str, str]:  # the feed plot's progress while the plan grows
        app = _Feed()
        async with app.run_test(size=(80, 20)) as pilot:
            plot = app.query_one(FeedPlot)
            view = growth.view()
            plot.draw_feed(History(), (view.planned_t, view.planned_v), None, fractions[0])
            await pilot.pause()
            growing = plot.shown_title
            plot.draw_feed(History(), (view.planned_t, view.planned_v), None, 1.0)
            return growing, plot.shown_title

    growing, done = asyncio.run(title())
    assert f"planned {fractions[0] * 100:.0f} % of the path" in growing
    assert done == "feed [mm/s] vs t [s]"
    path = load_path(session.program, session.machine)
    direct = list(get_planner("tfss").plan_iter(path, session.machine))
    assert len(fractions) == len(direct) >= 3
    assert fractions == sorted(fractions) and fractions[0] < 1.0
    view = growth.view()
    assert view.complete and view.duration_s == pytest.approx(direct[-1].t[-1], rel=1e-12)
    assert view.planned_mm == pytest.approx(path.length, rel=1e-9)


def test_run_starts_from_the_first_chunk_and_takes_the_rest_as_planned(
    session: Session, tmp_path: Path
) -> None:
    """Start the run while the planner is still on its first chunks: the setpoints are the same
    as those of a run planned whole (the controller plans itself: the oracle)."""
    f = tmp_path / "zig.ngc"
    f.write_text(zigzag(40, pitch=1.0, width=20))
    session.load(f)
    first = threading.Event()
    go_on = threading.Event()
    seen_at_start: list[int] = []

    def on_chunk(g) -> None:  # noqa: ANN001
        if g.chunks == 1:
            first.set()
            go_on.wait(30)  # hold the planner back until the run has started

    out: dict = {}
    planner = threading.Thread(target=lambda: out.setdefault("g", session.plan_stream(on_chunk)))
    planner.start()
    assert first.wait(60)
    ring = TelemetryRing(maxlen=10**6)

    def run() -> None:
        out["run"] = session.run(ring)

    runner = threading.Thread(target=run)
    runner.start()
    seen_at_start.append(len(session._plan_chunks))
    go_on.set()
    runner.join(120)
    planner.join(60)
    assert seen_at_start == [1]  # the run began with one chunk planned
    streamed = out["run"].summary
    assert out["run"].state is RunState.DONE
    samples, _ = ring.drain()
    # the oracle: the same program, the controller planning by itself
    session._plan_key = None
    ring2 = TelemetryRing(maxlen=10**6)
    whole = session.run(ring2).summary
    samples2, _ = ring2.drain()
    assert streamed["setpoints"] == whole["setpoints"] == len(samples) == len(samples2)
    a = np.array([s.cmd for s in samples])
    b = np.array([s.cmd for s in samples2])
    assert np.max(np.abs(a - b)) == 0.0
    assert streamed["machining_time_s"] == whole["machining_time_s"]


def test_app_backplot_shows_path_tool_and_executed_run(session: Session) -> None:
    async def go() -> None:
        app = CncEmuApp(session, SAMPLES / "star.ngc", show_summary=False, close_session=False)
        async with app.run_test(size=(120, 40)) as pilot:
            await wait_until(pilot, lambda: _planned(app) and app.toolpath is not None)
            bp = app.query_one(Backplot)
            lit = int(np.count_nonzero(bp.compose_canvas().bits))
            assert lit > 100  # the programmed star is drawn before any run
            await pilot.press("s")
            await wait_until(pilot, lambda: app.state is RunState.DONE)
            await pilot.pause(0.2)
            canvas = bp.compose_canvas()
            tx, ty = bp.to_dots(np.array(app.last_sample.cmd), canvas)
            assert canvas.color[int(ty[0]) // 4, int(tx[0]) // 2] == _TOOL  # the tool marker
            assert len(bp._exec) == len(app.history)  # the whole executed path is drawn
            feed_colors = set(bp._executed_layer(*canvas.bits.shape[::-1]).color.ravel())
            await pilot.press("e")  # colour the run by chord error (0 to the tolerance)
            assert bp.color_by == "chord" and "chord 0–" in bp.key_line().text
            layer = bp._executed_layer(*canvas.bits.shape[::-1])
            levels = feed_level(app.history.chord, session.chord_tolerance_mm)
            assert set(layer.color.ravel()) - {0} <= set(levels.tolist())
            assert set(layer.color.ravel()) != feed_colors
            await pilot.press("e")
            await pilot.press("v")
            await pilot.pause(0.1)
            assert bp.view == "XZ"
            await pilot.press("z", "z")
            assert bp.zoom == pytest.approx(Backplot.ZOOM_STEP**2)
            await pilot.press("0")
            assert bp.zoom == 1.0

    asyncio.run(go())


@pytest.mark.parametrize("size", [(79, 23), (40, 12), (20, 6)])
def test_tiny_terminals_render_without_a_traceback(session: Session, size: tuple[int, int]) -> None:
    async def go() -> None:
        app = CncEmuApp(session, SAMPLES / "star.ngc", show_summary=False, close_session=False)
        async with app.run_test(size=size) as pilot:
            await wait_until(pilot, lambda: _planned(app) and app.toolpath is not None)
            assert app.screen.has_class("small")
            await pilot.press("z", "v", "s")
            await wait_until(pilot, lambda: app.state is RunState.DONE)
            await pilot.pause(0.2)
            bp = app.query_one(Backplot)
            if bp.content_size.height > 1:
                assert np.count_nonzero(bp.compose_canvas().bits) > 0

    asyncio.run(go())


def test_feed_key_is_saturated_and_runs_blue_to_red() -> None:
    """The feed key comes from a perceptual colormap: no band is near white (the current
    segment's colour) or near grey, and it runs from blue (slow) to red (fast)."""
    import colorsys

    from matplotlib.colors import to_rgb

    from cnc_emu.tui.backplot import FEED_COLORS

    hls = [colorsys.rgb_to_hls(*to_rgb(c)) for c in FEED_COLORS]
    assert len(set(FEED_COLORS)) == len(FEED_COLORS) >= 8
    assert all(s >= 0.4 and 0.2 <= light <= 0.75 for _, light, s in hls)
    first, last = to_rgb(FEED_COLORS[0]), to_rgb(FEED_COLORS[-1])
    assert first[2] > first[0] and last[0] > last[2]
