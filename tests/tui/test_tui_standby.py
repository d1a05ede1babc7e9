"""The standby servo: drives brought up before a real-time run, handed to the run that starts
where they stand (virtual link, real time: the only configuration that uses it)."""

from __future__ import annotations

import numpy as np
import pytest

from cnc_emu.tui.manual import MdiState
from cnc_emu.tui.session import Session
from cnc_emu.tui.standby import Standby, standby_params, supported
from cnc_emu.tui.telemetry_ring import RunState, TelemetryRing


def test_only_the_virtual_link_waits_with_the_master() -> None:
    assert supported("virtual")
    assert not supported("none")
    assert not supported("serial-pty")


def test_a_standby_fits_only_a_run_from_where_its_drives_stand() -> None:
    here = standby_params("paper-star", "virtual", (1.0, 2.0, 3.0))
    sb = Standby(here)
    try:
        assert sb.matches(standby_params("paper-star", "virtual", (1.0, 2.0, 3.0)))
        assert not sb.matches(standby_params("paper-star", "virtual", (1.0, 2.0, 3.1)))
        assert not sb.matches(standby_params("default", "virtual", (1.0, 2.0, 3.0)))
        assert not sb.matches({**here, "log_path": "run.csv"})
        assert not sb.matches({**here, "inject": "drop=0.1"})
    finally:
        sb.close()
        sb.process.join(30.0)
    assert not sb.process.is_alive()  # quit: the drives disabled, the process gone
    assert not sb.matches(here)


def _move(sess: Session, pos: tuple[float, float, float], x: float) -> tuple:
    res = MdiState(sess.machine).execute(f"G1 X{x} F600", pos)
    assert res.program is not None
    ring = TelemetryRing()
    out = sess.run(ring, program=res.program)
    samples, _ = ring.drain()
    return out, samples


def test_a_real_time_run_takes_the_standby_drives_and_starts_where_they_stand() -> None:
    sess = Session(machine="paper-star", link="virtual", lockstep=False)
    try:
        start = (2.0, 1.0, 0.0)
        sess.prewarm(start)
        out, samples = _move(sess, start, 6.0)
        assert out.state is RunState.DONE, out.message
        assert sess.last_run_warm
        first = np.array(samples[0].cmd)
        assert np.linalg.norm(first - start) < 0.01  # the first setpoint next to the drives
        assert samples[-1].cmd == pytest.approx((6.0, 1.0, 0.0), abs=1e-6)
        # no standby where this run starts (it was taken): a servo process of its own
        out, samples = _move(sess, samples[-1].cmd, 3.0)
        assert out.state is RunState.DONE, out.message
        assert not sess.last_run_warm
    finally:
        sess.close()


def test_the_controller_process_plans_once_per_machine_and_planner_before_any_run(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """`Warm`: a tiny program run without a link, once per (machine, planner)."""
    import cnc_emu.controller
    from cnc_emu.tui.session import _Engine

    class _Idle:  # the engine's pipe: nothing arrives
        def recv(self) -> None:
            import time

            time.sleep(3600)

    ran: list[tuple[str, str, str]] = []
    real = cnc_emu.controller.run_program

    def counted(prog, machine, planner="tfss", mapper="exact", link="none", **kw):
        res = real(prog, machine, planner=planner, mapper=mapper, link=link, **kw)
        ran.append((machine, planner, res.summary.state.value))
        return res

    monkeypatch.setattr(cnc_emu.controller, "run_program", counted)
    engine = _Engine(_Idle())
    engine.warm_planning("paper-star", "constant")
    engine.warm_planning("paper-star", "constant")
    engine.warm_planning("paper-star", "tfss")
    assert [r[:2] for r in ran] == [("paper-star", "constant"), ("paper-star", "tfss")]
    assert {r[2] for r in ran} == {RunState.DONE.value}
