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
