"""Records the session hands the UI: the plan preview and the telemetry conversion."""

from __future__ import annotations

import argparse

import numpy as np
import pytest

from cnc_emu.commands import tui as tui_command
from cnc_emu.planning.profile import FeedProfile
from cnc_emu.tui.telemetry_ring import PlanGrowth, plan_view, samples_from_arrays


def _profile() -> FeedProfile:
    # 0–1 s: a = 1 mm/s² from rest (s = t²/2); 1–2 s: cruise at 1 mm/s
    return FeedProfile(
        t=np.array([0.0, 1.0, 2.0]),
        s=np.array([0.0, 0.5, 1.5]),
        v=np.array([0.0, 1.0, 1.0]),
        a=np.array([1.0, 0.0]),
        j=np.array([0.0, 0.0]),
        bound_s=np.array([0.0, 0.5, 1.5]),
        bound_v=np.array([3.0, 2.0, 1.0]),
    )


def test_plan_view_samples_profile_and_maps_bound_to_time() -> None:
    view = plan_view(_profile(), "p", "m", 0.25)
    assert view.duration_s == 2.0 and view.length_mm == 1.5
    t = np.array(view.planned_t)
    v = np.array(view.planned_v)
    assert np.allclose(v, np.minimum(t, 1.0), atol=1e-12)  # v = t, then 1
    # the bound is given over arc length; on the time axis it sits where the plan passes s
    assert view.bound_t == pytest.approx([0.0, 1.0, 2.0], abs=2e-3)
    assert view.bound_v == [3.0, 2.0, 1.0]
    assert view.remaining_s(0.0) == pytest.approx(2.0)
    assert view.remaining_s(0.5) == pytest.approx(1.0, abs=1e-2)
    assert view.remaining_s(1.5) == 0.0


def test_samples_from_arrays_with_and_without_feedback() -> None:
    n = 3
    cols = {
        "t": np.arange(n) * 1e-3,
        "s": np.arange(n) * 0.1,
        "xyz": np.arange(3 * n, dtype=float).reshape(n, 3),
        "feed": np.full(n, 100.0),
        "chord": np.array([0.0, 1e-5, 2e-5]),
        "line": np.array([7, 7, 8]),
        "override": np.full(n, 1.2),
    }
    bare = samples_from_arrays(cols)
    assert [x.line for x in bare] == [7, 7, 8]
    assert bare[2].cmd == (6.0, 7.0, 8.0) and bare[2].act is None
    assert bare[1].following == (0.0, 0.0, 0.0)
    cols["act"] = cols["xyz"] - 0.5
    cols["follow"] = np.full((n, 3), 0.5)
    fed = samples_from_arrays(cols)
    assert fed[0].act == (-0.5, 0.5, 1.5) and fed[0].following == (0.5, 0.5, 0.5)
    assert fed[2].override == 1.2 and fed[2].chord_error == 2e-5


def build_parser() -> argparse.ArgumentParser:
    """Only the tui subcommand (independent of the other command modules)."""
    parser = argparse.ArgumentParser(prog="cnc-emu")
    tui_command.register(parser.add_subparsers(dest="command"))
    return parser


def test_tui_command_arguments() -> None:
    args = build_parser().parse_args(
        ["tui", "prog.ngc", "--machine", "paper-star", "--planner", "scd", "--lockstep"]
    )
    assert args.command == "tui" and str(args.program) == "prog.ngc"
    assert (args.planner, args.mapper, args.link, args.lockstep) == (
        "scd",
        "exact",
        "virtual",
        True,
    )
    defaults = build_parser().parse_args(["tui"])
    assert defaults.program is None and defaults.lockstep is False


def test_plan_growth_of_chunks_matches_the_whole_profile() -> None:
    """The same profile as two chunks in global time (as plan_iter yields them)."""
    c1 = FeedProfile(
        t=np.array([0.0, 1.0]),
        s=np.array([0.0, 0.5]),
        v=np.array([0.0, 1.0]),
        a=np.array([1.0]),
        j=np.array([0.0]),
        bound_s=np.array([0.0, 0.5]),
        bound_v=np.array([3.0, 2.0]),
    )
    c2 = FeedProfile(
        t=np.array([1.0, 2.0]),
        s=np.array([0.5, 1.5]),
        v=np.array([1.0, 1.0]),
        a=np.array([0.0]),
        j=np.array([0.0]),
        bound_s=np.array([0.5, 1.5]),
        bound_v=np.array([2.0, 1.0]),
    )
    g = PlanGrowth("p", "m", 1.5)
    g.add(c1)
    half = g.view()
    assert not half.complete and half.fraction == pytest.approx(1 / 3)
    assert half.duration_s == 1.0 and half.length_mm == 1.5
    g.add(c2)
    g.finish(0.25)
    view = g.view()
    assert view.complete and view.fraction == 1.0 and view.planning_time_s == 0.25
    t, v = np.array(view.planned_t), np.array(view.planned_v)
    assert np.allclose(v, np.minimum(t, 1.0), atol=1e-12)  # v = t, then 1
    assert view.bound_t == pytest.approx([0.0, 1.0, 1.0, 2.0], abs=2e-3)
    assert view.bound_v == [3.0, 2.0, 2.0, 1.0]
    whole = plan_view(_profile(), "p", "m", 0.25)
    for s_done in (0.0, 0.25, 0.5, 1.0, 1.5):
        assert view.remaining_s(s_done) == pytest.approx(whole.remaining_s(s_done), abs=1e-2)
