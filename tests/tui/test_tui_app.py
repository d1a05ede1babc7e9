"""Pilot tests of the TUI driving the real controller (lockstep, virtual CAN link, 3 drives)."""

from __future__ import annotations

import asyncio
from pathlib import Path

import numpy as np
import pytest
from textual.widgets._footer import FooterKey
from tui_helpers import SAMPLES, wait_until
from tui_helpers import planned as _planned

from cnc_emu.tui.app import CncEmuApp
from cnc_emu.tui.panels import Dro
from cnc_emu.tui.program_view import ProgramView
from cnc_emu.tui.screens import CompareScreen, FilePicker, GcodeTree, SummaryScreen, TableScreen
from cnc_emu.tui.session import Session
from cnc_emu.tui.telemetry_ring import RunState

SIZE = (100, 30)


def _app(session: Session, program: Path | None = None, **kw: object) -> CncEmuApp:
    return CncEmuApp(session, program, close_session=False, **kw)  # type: ignore[arg-type]


def test_open_sample_run_and_summary(monkeypatch: pytest.MonkeyPatch, session: Session) -> None:
    """Open star.ngc through the file picker, start, see progress advance, end on the summary."""
    monkeypatch.chdir(SAMPLES.parent)

    async def go() -> None:
        sess = session
        app = _app(sess)
        async with app.run_test(size=SIZE) as pilot:
            await wait_until(
                pilot, lambda: bool(app.query(FooterKey)) and _footer_key(app, "open").region.area
            )
            await pilot.click(_footer_key(app, "open"))  # the mouse works as well as the keys
            await wait_until(pilot, lambda: isinstance(app.screen, FilePicker))
            tree = app.screen.query_one(GcodeTree)
            await wait_until(pilot, lambda: any(n.label.plain == "star.ngc" for n in _nodes(tree)))
            node = next(n for n in _nodes(tree) if n.label.plain == "star.ngc")
            tree.select_node(node)
            await wait_until(pilot, lambda: _planned(app))
            assert app.loaded is not None and app.loaded.path.name == "star.ngc"
            assert app.plan is not None and app.plan.length_mm > 300
            sess.pause_at = 0.5
            await pilot.press("s")
            marks = []
            for t_mark, t_next in ((0.5, 1.5), (1.5, None)):
                await wait_until(pilot, sess.paused.is_set)
                await wait_until(pilot, lambda m=t_mark: _t(app) >= m)
                marks.append(app.last_sample.s)
                assert app.state is RunState.RUNNING
                dro = app.query_one(Dro).plain()
                assert f"{app.last_sample.s:.2f}" in dro and f"{app.plan.length_mm:.2f}" in dro
                sess.release(t_next)
            await wait_until(pilot, lambda: app.state is RunState.DONE)
            assert 0 < marks[0] < marks[1] < app.plan.length_mm  # progress advanced
            assert app.last_sample.s == pytest.approx(app.plan.length_mm, rel=1e-6)
            assert app.outcome is not None and app.outcome.state is RunState.DONE
            assert app.outcome.summary["frames_lost"] == 0
            assert app.outcome.summary["max_chord_error_mm"] <= 1e-4
            # the live plot data: every setpoint, and the same chord errors as the run metrics
            assert len(app.history) == app.outcome.summary["setpoints"]
            live_max = float(np.max(app.history.chord))
            assert live_max == pytest.approx(app.outcome.summary["max_chord_error_mm"], rel=1e-9)
            await wait_until(pilot, lambda: isinstance(app.screen, SummaryScreen))
            assert app.link.drives and {d.state for d in app.link.drives} == {"OPERATION_ENABLED"}
            assert app.redraws >= 3

    asyncio.run(go())


def _footer_key(app: CncEmuApp, action: str) -> FooterKey:
    return next(k for k in app.query(FooterKey) if k.action == action)


def _nodes(tree: GcodeTree) -> list:
    out, todo = [], [tree.root]
    while todo:
        n = todo.pop()
        out.append(n)
        todo.extend(n.children)
    return out


def test_error_program_is_shown_and_refused(bad_program: Path, session: Session) -> None:
    async def go() -> None:
        app = _app(session, bad_program)
        async with app.run_test(size=SIZE) as pilot:
            await pilot.pause(0.1)
            assert app.state is RunState.ERROR
            view = app.query_one(ProgramView)
            assert view.error is not None and view.error.line == 3
            assert "Unknown g code" in view.error.message
            assert "bad.ngc:3:" in app.message and "refused" in app.message
            await pilot.press("s")
            await pilot.pause(0.3)
            assert app.state is RunState.ERROR
            assert app.ring.pushed == 0 and app.last_sample is None
            assert not [w for w in app.workers if w.group == "run"]

    asyncio.run(go())


def test_feed_hold_stops_and_resume_finishes(session: Session) -> None:
    async def go() -> None:
        sess = session
        app = _app(sess, SAMPLES / "star.ngc", show_summary=False)
        async with app.run_test(size=SIZE) as pilot:
            await wait_until(pilot, lambda: _planned(app))
            sess.pause_at = 0.6
            await pilot.press("s")
            await wait_until(pilot, sess.paused.is_set)
            await pilot.press("space")  # feed hold, queued for the next window
            assert app.state is RunState.HOLDING
            sess.release()
            await wait_until(pilot, lambda: app.state is RunState.HELD)
            held_s = app.last_sample.s
            view = app.query_one(ProgramView)
            assert view.current_line == app.last_sample.line == 6  # the star's G6.2 block
            assert app.last_sample.feed == pytest.approx(0.0, abs=1e-9)
            await pilot.pause(0.3)  # held: time passes, the tool does not move
            assert app.last_sample.s == pytest.approx(held_s, abs=1e-9)
            hist_t = np.array(app.history.t)
            hist_v = np.array(app.history.feed)
            i0 = int(np.searchsorted(hist_t, 0.6))
            decel = np.diff(hist_v[i0:]) / sess.machine.period
            assert decel.min() >= -sess.machine.max_accel * 1.02  # a ramp, not a jump
            await pilot.press("space")  # resume
            assert app.state in (RunState.RUNNING, RunState.DONE)
            await wait_until(pilot, lambda: app.state is RunState.DONE)
            assert app.last_sample.s == pytest.approx(app.plan.length_mm, rel=1e-6)
            assert app.last_sample.t > app.plan.duration_s + 0.3  # the hold took time
            assert app.outcome.summary["frames_lost"] == 0

    asyncio.run(go())


def test_planner_switch_replans(session: Session) -> None:
    async def go() -> None:
        app = _app(session, SAMPLES / "star.ngc")
        async with app.run_test(size=SIZE) as pilot:
            await wait_until(pilot, lambda: _planned(app))
            tfss = app.plan
            assert tfss is not None and tfss.planner == "tfss"
            await pilot.press("p")
            await pilot.pause(0.1)
            names = [name for name, _ in app.screen.choices]
            assert {"tfss", "scd", "cte"} <= set(names)
            delta = names.index("scd") - names.index("tfss")
            for _ in range(abs(delta)):
                await pilot.press("down" if delta > 0 else "up")
            await pilot.press("enter")
            await wait_until(pilot, lambda: _planned(app) and app.plan.planner == "scd")
            assert app.session.planner == "scd" and app.plan.planner == "scd"
            assert app.plan.length_mm == pytest.approx(tfss.length_mm, rel=1e-9)
            assert app.plan.planned_v != tfss.planned_v
            # the preview is the SCD plan itself (planned here directly, as an oracle)
            from cnc_emu.controller import load_path
            from cnc_emu.planning import get_planner

            machine = app.session.machine
            direct = get_planner("scd").plan(load_path(app.session.program, machine), machine)
            assert app.plan.duration_s == pytest.approx(direct.duration, rel=1e-12)
            app.select("mapper", "fcp")  # a mapper switch re-plans too, and is shown
            await wait_until(pilot, lambda: _planned(app) and app.plan.mapper == "fcp")
            assert app.session.mapper == "fcp" and "scd / fcp" in app.query_one(Dro).plain()

    asyncio.run(go())


def test_compare_modal_lists_planners(session: Session) -> None:
    async def go() -> None:
        app = _app(session, SAMPLES / "star.ngc")
        async with app.run_test(size=SIZE) as pilot:
            await wait_until(pilot, lambda: _planned(app))
            await pilot.press("c")
            await wait_until(pilot, lambda: isinstance(app.screen, TableScreen), timeout=60)
            assert app.screen.columns[:4] == ["figure", "tfss", "scd", "cte"]
            rows = {r[0]: r[1:] for r in app.screen.rows}
            t = [float(x) for x in rows["machining time (s)"]]
            assert all(x > 0 for x in t)
            assert t[0] == pytest.approx(app.plan.duration_s, rel=1e-3)  # tfss: its own plan
            # the picture: each planner's feed over time, its machining time and worst ratio
            scr = app.screen
            assert isinstance(scr, CompareScreen) and list(scr.curves) == ["tfss", "scd", "cte"]
            await wait_until(pilot, lambda: bool(scr.query("#table")))
            await pilot.pause(0.1)
            assert len(scr.query_one("#table").rows) == len(scr.rows)  # rows added once
            for i, name in enumerate(scr.curves):
                ct, cv = scr.curves[name]
                t_run, worst, which = scr.figures[name]
                assert t_run == pytest.approx(t[i], rel=1e-3)  # the table's figure
                assert t_run * (1 - 2 / 800) <= ct[-1] <= t_run + 1e-9  # to the end (decimated)
                assert max(cv) <= session.machine.max_feed + 1e-9 and len(ct) <= 800
                assert which in ("velocity", "accel", "jerk") and worst > 0
                # oracle: the table's own figures (paper-star: the same limits on every axis)
                ax = session.machine.axes["x"]
                acc = float(rows["max axis accel (mm/s²)"][i]) / ax.max_accel
                jerk = float(rows["axis jerk / limit"][i])
                assert worst >= max(acc, jerk) - 1e-3
                if which == "jerk":
                    assert worst == pytest.approx(jerk, abs=1e-3)
                assert f"{t_run:.3f} s" in scr.legend(name)

    asyncio.run(go())


def test_override_slows_down_and_stop_aborts(session: Session) -> None:
    async def go() -> None:
        sess = session
        app = _app(sess, SAMPLES / "star.ngc", show_summary=False)
        async with app.run_test(size=SIZE) as pilot:
            await wait_until(pilot, lambda: _planned(app))
            for _ in range(20):
                await app.run_action("override(-1)")
            assert app.override == pytest.approx(0.1)  # clamped at 10 %
            for _ in range(20):
                await app.run_action("override(1)")
            assert app.override == pytest.approx(1.5)  # clamped at 150 %
            await pilot.press("minus", "minus", "minus", "minus", "minus")
            assert app.override == pytest.approx(1.0)
            sess.pause_at = 0.3
            await pilot.press("s")
            await wait_until(pilot, sess.paused.is_set)
            await pilot.press("minus", "minus", "minus")
            assert app.override == pytest.approx(0.7)
            sess.release(1.2)
            await wait_until(pilot, sess.paused.is_set)
            await wait_until(pilot, lambda: app.last_sample.t >= 1.2)
            assert app.last_sample.override == pytest.approx(0.7)  # ramped, then held at 70 %
            ovr = [smp for smp in np.diff(app.history.t)]
            assert max(ovr) == pytest.approx(sess.machine.period)  # no gap in the stream
            s_before_stop = app.last_sample.s
            await app.run_action("stop")
            assert app.state is RunState.STOPPING
            await wait_until(pilot, lambda: app.state is RunState.ABORTED)
            assert s_before_stop < app.last_sample.s < app.plan.length_mm
            assert app.last_sample.feed == pytest.approx(0.0, abs=1e-9)
            # 70 % from 0.3 s: the path point reached at 1.2 s is behind the 100 % plan (above
            # 100 % the star's plan has no headroom: the controller caps the rate there)
            assert s_before_stop < float(np.interp(1.2, app.plan.grid_t, app.plan.grid_s))

    asyncio.run(go())


def test_drive_fault_is_shown_with_its_message(session: Session) -> None:
    """The constant planner drives the star's corners at full feed: the X drive faults on its
    following-error window, and the UI shows the fault, the 402 state and the summary."""

    async def go() -> None:
        session.planner = "constant"
        app = _app(session, SAMPLES / "star.ngc")
        async with app.run_test(size=SIZE) as pilot:
            await wait_until(pilot, lambda: _planned(app))
            await app.run_action("start")
            await wait_until(pilot, lambda: not app.state.active)
            assert app.state is RunState.FAULT
            assert app.outcome.summary["fault"] == "following_error"
            assert any("FOLLOWING_ERROR" in f for f in app.link.faults)
            assert "FAULT" in {d.state for d in app.link.drives}
            assert app.last_sample.feed == pytest.approx(0.0, abs=1e-9)  # stopped on the path
            assert app.last_sample.s < app.plan.length_mm
            await wait_until(pilot, lambda: isinstance(app.screen, SummaryScreen))

    asyncio.run(go())


def _t(app: CncEmuApp) -> float:
    """Simulated time of the newest sample drained (-1 before the first)."""
    return app.last_sample.t if app.last_sample is not None else -1.0
