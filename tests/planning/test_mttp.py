"""MTTP: reachability solver against the HiGHS LP (both transcriptions) and toppra."""

from __future__ import annotations

import numpy as np
import pytest

from cnc_emu.bench.planning import mttp_vs_toppra, pentagram_problem
from cnc_emu.planning.mttp import MttpProblem, solve_lp, solve_reach, traversal_time


def _constraint_violation(prob: MttpProblem, alpha: np.ndarray) -> float:
    """Worst violation of the discretized constraints (independent re-evaluation)."""
    beta = np.diff(alpha) / (2.0 * np.diff(prob.p))
    acc = prob.d2[:-1] * alpha[:-1, None] + prob.d1[:-1] * beta[:, None]
    over_hi = np.max(acc - prob.a_hi) / np.max(prob.a_hi)
    over_lo = np.max(prob.a_lo - acc) / np.max(prob.a_hi)
    over_bound = np.max((alpha - prob.alpha_max) / np.maximum(prob.alpha_max, 1e-9))
    return float(max(over_hi, over_lo, over_bound, -np.min(alpha)))


@pytest.mark.parametrize("grid_points", [252, 1000])
def test_reach_equals_lp_on_the_same_grid(grid_points: int) -> None:
    prob = pentagram_problem(grid_points)
    reach = solve_reach(prob)
    fd = solve_lp(prob, "fd")
    rbf = solve_lp(prob, "rbf")
    assert _constraint_violation(prob, reach.alpha) < 1e-9
    # same discretization: the LP optimum is the reachability result
    assert fd.traversal_time_s == pytest.approx(reach.traversal_time_s, rel=1e-6)
    # the paper's RBF transcription (Eq. 19-25) is a different discretization: within 0.5 %
    assert rbf.traversal_time_s == pytest.approx(reach.traversal_time_s, rel=5e-3)


def test_reach_is_pointwise_maximal() -> None:
    """Theorem 1: every feasible α lies below the reachability result at every grid point."""
    prob = pentagram_problem(300)
    reach = solve_reach(prob)
    rng = np.random.default_rng(3)
    for _ in range(5):
        # a random lower pointwise bound gives another feasible solution, never higher
        shrink = rng.uniform(0.3, 1.0, prob.size)
        other = solve_reach(
            MttpProblem(prob.p, prob.d1, prob.d2, prob.a_lo, prob.a_hi, prob.alpha_max * shrink)
        )
        assert _constraint_violation(prob, other.alpha) < 1e-9
        assert np.all(other.alpha <= reach.alpha * (1 + 1e-12) + 1e-15)
    # and it is tight: raising any interior point breaks a constraint
    k = prob.size // 3
    bumped = reach.alpha.copy()
    bumped[k] *= 1.01
    assert _constraint_violation(prob, bumped) > 1e-6


def test_traversal_time_of_constant_feed_line() -> None:
    p = np.linspace(0.0, 10.0, 11)
    assert traversal_time(p, np.full(11, 4.0)) == pytest.approx(5.0)


@pytest.mark.parametrize("grid_points", [252, 1000])
def test_reach_matches_toppra(grid_points: int) -> None:
    pytest.importorskip("toppra")
    out = mttp_vs_toppra(grid_points, repeat=1)
    assert out["reach_traversal_s"] == pytest.approx(out["toppra_traversal_s"], rel=1e-5)
    assert out["lp_traversal_s"] == pytest.approx(out["toppra_traversal_s"], rel=5e-3)


def test_reach_equals_lp_on_lines_and_arcs() -> None:
    """The vectorized straight-line runs of the reachability passes against the LP."""
    import sys
    from pathlib import Path as FsPath

    sys.path.insert(0, str(FsPath(__file__).parents[1] / "plugins"))
    from cnc_emu_plugins.tfss import mttp_problem
    from planner_cases import zigzag

    from cnc_emu.config import load_machine
    from cnc_emu.planning.grid import build_grid

    m = load_machine("default")
    path = zigzag(60)
    grid = build_grid(path, m, 0, len(path.segments) - 1)
    prob = mttp_problem(grid, m, 0.0, grid.vmax)
    reach = solve_reach(prob)
    fd = solve_lp(prob, "fd")
    assert _constraint_violation(prob, reach.alpha) < 1e-9
    assert np.allclose(np.sqrt(reach.alpha), np.sqrt(np.maximum(fd.alpha, 0.0)), atol=1e-6)


def test_compiled_passes_equal_the_python_loops(monkeypatch) -> None:
    """The numba kernels of the backward and forward passes do the same float operations as the
    Python loops: the same α to the bit (on the star, whose curvature makes most steps non-unit)."""
    pytest.importorskip("numba")
    from cnc_emu.planning import jit

    prob = pentagram_problem(1000)
    monkeypatch.setattr(jit, "HAVE_NUMBA", True)
    fast = solve_reach(prob).alpha
    monkeypatch.setattr(jit, "HAVE_NUMBA", False)
    ref = solve_reach(prob).alpha
    assert np.array_equal(fast, ref)
    assert np.all(ref[1:-1] > 0.0)
    # lines and corners: unit-slope runs (straight steps) between the curved ones
    import sys
    from pathlib import Path as FsPath

    sys.path.insert(0, str(FsPath(__file__).parents[1] / "plugins"))
    from cnc_emu_plugins.tfss import mttp_problem
    from planner_cases import zigzag

    from cnc_emu.config import load_machine
    from cnc_emu.planning.grid import build_grid
    from cnc_emu.planning.mttp import prepare_reach

    m = load_machine("default")
    path = zigzag(60)
    grid = build_grid(path, m, 0, len(path.segments) - 1)
    prob = mttp_problem(grid, m, 0.0, grid.vmax)
    monkeypatch.setattr(jit, "HAVE_NUMBA", True)
    fast = solve_reach(prob).alpha
    assert np.any(prepare_reach(prob).back[0][:, 2] == 1)
    monkeypatch.setattr(jit, "HAVE_NUMBA", False)
    assert np.array_equal(fast, solve_reach(prob).alpha)


def test_a_kept_preparation_solves_as_a_fresh_one() -> None:
    """prepare_reach holds what does not depend on the caps: solving with lowered caps on the
    same grid gives what a fresh solve gives, to the bit."""
    from dataclasses import replace

    from cnc_emu.planning.mttp import prepare_reach

    prob = pentagram_problem(1000)
    prep = prepare_reach(prob)
    rng = np.random.default_rng(2)
    for _ in range(5):
        cap = prob.alpha_max * rng.uniform(0.3, 1.0, prob.size)
        low = replace(prob, alpha_max=np.minimum(prob.alpha_max, cap))
        fresh = solve_reach(low).alpha
        assert np.array_equal(solve_reach(low, prep).alpha, fresh)
        assert not np.array_equal(fresh, solve_reach(prob).alpha)  # the caps changed the result


def test_compiled_preparation_equals_the_numpy_one() -> None:
    """prepare_reach's kernel does the float operations of prepare_reach_reference: the same
    maps and caps to the bit, on the star and on random problems with axes that do not move
    (C'_k = 0) and unbounded axes."""
    pytest.importorskip("numba")
    from dataclasses import replace

    from cnc_emu.planning.mttp import (
        _unit_runs,
        _unit_runs_reference,
        prepare_reach,
        prepare_reach_reference,
    )

    probs = [pentagram_problem(500)]
    rng = np.random.default_rng(5)
    for _ in range(4):
        n = 300
        d1 = rng.normal(size=(n, 3))
        d1[rng.random((n, 3)) < 0.2] = 0.0
        d2 = rng.normal(size=(n, 3)) * 0.3
        a_hi = rng.uniform(500.0, 3000.0, 3)
        a_hi[rng.integers(0, 3)] = np.inf
        p = np.cumsum(rng.uniform(1e-3, 0.5, n))
        probs.append(replace(probs[0], p=p, d1=d1, d2=d2, a_lo=-a_hi, a_hi=a_hi,
                             alpha_max=np.full(n, 1e4)))  # fmt: skip
    for prob in probs:
        fast, ref = prepare_reach(prob), prepare_reach_reference(prob)
        for name in ("static", "a_b", "b_b", "gf", "hf"):
            assert np.array_equal(getattr(fast, name), getattr(ref, name)), name
        assert np.array_equal(fast.back[0], ref.back[0]) and np.array_equal(fast.fwd[0], ref.fwd[0])
        assert np.array_equal(solve_reach(prob, fast).alpha, solve_reach(prob, ref).alpha)
        for g, h in ((ref.a_b, ref.b_b), (ref.gf, ref.hf)):
            runs, c = _unit_runs(g, h)
            runs_ref, c_ref = _unit_runs_reference(g, h)
            assert np.array_equal(runs, runs_ref) and np.array_equal(c, c_ref)
