"""Monotonicity of TFSS in its limits (issue 11): raising a limit must not slow the plan by more
than 0.5 %. Seeded sweeps over random NURBS the planner was not tuned on.

Held on these inputs since stage two follows a slowly varying bound with one gentle bell
instead of a staircase once the axis check passes (``jmei.relax_staircases`` from
``pipeline._polished``). Measured 2026-12-22 (×0.7, ×1.0, ×1.4, ×2.0): seed 0 max_feed
2.5816 / 2.5830 / 2.5830 / 2.5830 s (+0.05 %), max_accel 2.5846 / 2.5830 / 2.5766 / 2.5766 s,
max_jerk falling; seed 2 rises by 0.16 % at most (max_accel ×1.0 → ×1.4). Before the gentle
bells, seed 0's max_accel ×0.7 → ×1.0 rose 2.6540 s → 2.6811 s (+1.0 %: the higher bound
decelerated into a plateau earlier, the bell crossed it earlier, and the limiting point added
there shortened the first span and lowered its peak); with the gentle bells tried inside the
axis check's rounds only (staircases of 8 spans or more), seed 0's max_jerk ×1.4 → ×2.0 rose
2.4023 s → 2.4242 s (+0.91 %). The wider sweep (27 of them) is in the README.
"""

from __future__ import annotations

import dataclasses

from planner_cases import random_nurbs

from cnc_emu.config import load_machine
from cnc_emu.geometry import Path, PathSegment, SegmentKind
from cnc_emu.planning import get_planner

FACTORS = (0.7, 1.0, 1.4, 2.0)
RISE = 0.005


def _scaled(base, kind: str, f: float):
    if kind == "max_feed":
        return dataclasses.replace(base, max_feed=base.max_feed * f)
    axes = {k: dataclasses.replace(a, **{kind: getattr(a, kind) * f}) for k, a in base.axes.items()}
    return dataclasses.replace(base, axes=axes)


def _rises(seed: int) -> list[str]:
    base = load_machine("paper-star")
    curve = random_nurbs(seed, 3, 8, True)
    out = []
    for kind in ("max_feed", "max_accel", "max_jerk"):
        times = []
        for f in FACTORS:
            m = _scaled(base, kind, f)
            path = Path.from_segments([PathSegment(curve, SegmentKind.FEED, m.max_feed, 1)])
            times.append(get_planner("tfss").plan(path, m).duration)
        for (f0, t0), (f1, t1) in zip(zip(FACTORS, times), zip(FACTORS[1:], times[1:])):
            if t1 > t0 * (1 + RISE):
                out.append(f"seed {seed}: {kind} ×{f0} → ×{f1}: {t0:.4f} s → {t1:.4f} s")
    return out


def test_raising_a_limit_never_slows_the_plan():
    rises = [r for seed in (0, 2) for r in _rises(seed)]
    print("\n".join(rises))  # the failing inputs
    assert not rises, rises
