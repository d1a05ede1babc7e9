"""The axis check of the look-ahead windows: it converges, or it says so."""

from __future__ import annotations

from pathlib import Path as FsPath

import pytest

from cnc_emu.config import load_machine
from cnc_emu.controller import load_path
from cnc_emu.errors import PlanningWarning
from cnc_emu.planning import get_planner, pipeline

STAR = FsPath(__file__).resolve().parents[2] / "gcode_samples" / "star.ngc"


def test_the_star_converges_without_a_warning(recwarn):
    machine = load_machine("paper-star")
    prof = get_planner("tfss").plan(load_path(STAR, machine), machine)
    assert prof.stats["axis_check_unconverged"] == 0
    assert 1 < prof.stats["check_rounds"] <= pipeline.CHECK_ROUNDS
    assert not [w for w in recwarn if issubclass(w.category, PlanningWarning)]


def test_an_unconverged_check_says_so(monkeypatch):
    """With one round only the star's first plan exceeds the target: warned, counted, and the
    chunk carries the ratio the controller reports."""
    monkeypatch.setattr(pipeline, "CHECK_ROUNDS", 1)
    machine = load_machine("paper-star")
    path = load_path(STAR, machine)
    with pytest.warns(PlanningWarning, match="did not converge in 1 rounds"):
        prof = get_planner("tfss").plan(path, machine)
    assert prof.stats["axis_check_unconverged"] >= 1
    with pytest.warns(PlanningWarning):
        chunks = list(get_planner("tfss").plan_iter(path, machine))
    ratios = [c.stats["axis_check_ratio"] for c in chunks if "axis_check_ratio" in c.stats]
    assert ratios and all(r > pipeline.CHECK_TARGET for r in ratios)


def _star_window():
    import numpy as np

    from cnc_emu.gcode import parse_file
    from cnc_emu.geometry import Path
    from cnc_emu.planning.grid import build_grid
    from cnc_emu.planning.jmei import jmei

    machine = load_machine("paper-star")
    path = Path.from_program(parse_file(STAR, machine), machine)
    grid = build_grid(path, machine, 0, len(path.segments) - 1)
    planner = get_planner("tfss")
    so = planner.stage_one().bound(grid, machine, 0.0, grid.vmax)
    am, jm = pipeline.tangential_limits(machine, planner.shares)
    return machine, grid, so, planner.shares, jmei(grid.s, so.v, am, jm).profile, np


def test_compiled_axis_excess_equals_the_numpy_reference(monkeypatch):
    pytest.importorskip("numba")
    from cnc_emu.planning import jit

    machine, grid, _, _, prof, np = _star_window()
    monkeypatch.setattr(jit, "HAVE_NUMBA", True)
    s, ratio = pipeline.axis_excess(prof, grid, machine)
    s_ref, ratio_ref = pipeline.axis_excess_reference(prof, grid, machine)
    assert np.array_equal(s, s_ref) and np.array_equal(ratio, ratio_ref)
    assert np.max(ratio) > pipeline.CHECK_TARGET  # the first plan of the star exceeds a limit
    # the kernel finds each sample's grid interval by a walk along the samples: in any order,
    # each sample gets its own ratio
    s4, v4, a4, j4 = pipeline.probe_profile(prof, grid.s, per_interval=4)
    perm = np.random.default_rng(1).permutation(len(s4))
    geo = np.ascontiguousarray(np.hstack((grid.t1, grid.t2, grid.t3)))
    al = np.asarray(machine.axis_array("max_accel"), dtype=float)
    jl = np.asarray(machine.axis_array("max_jerk"), dtype=float)
    args = (np.ascontiguousarray(grid.s), geo, al, jl, True)
    shuffled = pipeline._EXCESS(s4[perm], v4[perm], a4[perm], j4[perm], *args)
    assert np.array_equal(shuffled, pipeline._EXCESS(s4, v4, a4, j4, *args)[perm])


def test_axis_room_asked_again_answers_as_a_fresh_one():
    """The span limits remember the spans they were asked for; asked again (as stage two adds
    corners), they give what a fresh axis_room gives."""
    machine, grid, so, shares, _, np = _star_window()
    limits = pipeline.axis_room(grid, so.v, machine, shares)
    rng = np.random.default_rng(11)
    n = grid.size
    ci = np.array([0, n - 1])
    for trial in range(30):
        # corners added as stage two adds them (most spans asked for again), now and then a
        # fresh set (other ends from the same starts)
        inner = rng.choice(np.arange(1, n - 1), size=int(rng.integers(1, 8)), replace=False)
        ci = np.unique(np.concatenate((ci if trial % 10 else [0, n - 1], inner)))
        am, jm = limits(ci)
        am_f, jm_f = pipeline.axis_room(grid, so.v, machine, shares)(ci)
        assert np.array_equal(am, am_f) and np.array_equal(jm, jm_f)


def test_lowered_caps_that_leave_the_start_no_room_fall_back_to_the_committed_feed():
    """Stage one of a later check round starts from the committed feed when the previous
    window's stage-one value is no longer controllable, and gives up (None) when neither is."""
    import numpy as np

    from cnc_emu.errors import InfeasibleError

    calls = []

    def stage_one(grid, machine, alpha_start, vmax):
        calls.append(alpha_start)
        if alpha_start > limit[0]:
            raise InfeasibleError("not controllable")
        return pipeline.StageOne(np.sqrt(np.full(3, alpha_start)), 1.0, 0.0)

    limit = [50.0**2]
    so = pipeline._stage_one_lowered(stage_one, None, None, 80.0**2, 40.0, np.zeros(3))
    assert so is not None and calls == [80.0**2, 40.0**2]
    assert so.v[0] == pytest.approx(40.0)
    limit[0] = 30.0**2
    calls.clear()
    assert pipeline._stage_one_lowered(stage_one, None, None, 80.0**2, 40.0, np.zeros(3)) is None
    assert calls == [80.0**2, 40.0**2]


@pytest.mark.parametrize("program", ["raster", "pocket"])
def test_other_shares_plan_without_a_crash_or_a_feed_step(program):
    """With the tangential jerk at 0.95 of the axis limit the axis check lowers the bound right
    after a window's committed start: stage one used to raise InfeasibleError there ("start
    state not controllable", the raster); now the window starts from the committed feed. On the
    pocket the next window could not start at the committed feed and the re-plan of the last
    one lost its corner at the commit point to the grid refinement (a feed step, PlanningError
    "arc length jumps"); the re-plan now keeps that point a corner. The chunks join without a
    step."""
    import numpy as np
    from cnc_emu_plugins.tfss import TfssPlanner

    from cnc_emu.gcode import parse_string
    from cnc_emu.geometry import Path
    from cnc_emu.samples.programs import pocket_program, raster_program

    machine = load_machine("hsc")
    text = raster_program(size=40.0) if program == "raster" else pocket_program(radius=20.0)
    path = Path.from_program(parse_string(text, program, machine), machine)
    planner = TfssPlanner(
        shares=pipeline.Shares(accel=0.9, tan_jerk=0.95, geo_jerk=0.75, exact=True)
    )
    with pytest.warns(PlanningWarning):
        chunks = list(planner.plan_iter(path, machine))
    for a, b in zip(chunks, chunks[1:]):
        assert abs(a.v[-1] - b.v[0]) < 1e-6 and abs(a.s[-1] - b.s[0]) < 1e-9
    assert np.isclose(chunks[-1].s[-1], path.length)
