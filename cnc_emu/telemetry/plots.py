"""The paper's Fig. 5 for several planners: path, feed, axis velocity/accel/jerk, chord error,
and, when the drives ran, the contour error (distance of the actual position to the exact
programmed path) over time and along the path.

matplotlib with the Agg backend (no display needed).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

COLORS = ("tab:blue", "tab:red", "tab:green", "tab:orange", "tab:purple", "tab:brown")
AXIS_STYLES = {"x": "-", "y": "--", "z": ":"}


def compare_figure(results: Mapping[str, Any], machine: Any, out: str | Path, title: str = ""):
    """Write a 4×2 PNG: (a) path, (b) feed, (c) axis velocity, (d) axis acceleration,
    (e) axis jerk, (f) chord error with the tolerance line, (g) contour error over time and
    (h) contour error along the path (when the drives ran); one color per planner.

    ``results`` maps a planner name to its RunResult (setpoints and metrics).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(4, 2, figsize=(13, 14.5), constrained_layout=True)
    ax_path, ax_feed, ax_vel, ax_acc, ax_jerk, ax_chord, ax_ct, ax_cs = axs.ravel()
    axes = [(i, a) for i, a in enumerate("xyz") if a in machine.axes]
    moving_axes = []
    for res in results.values():
        sp = res.setpoints
        if len(sp) < 4:
            continue
        span = np.ptp(sp.xyz, axis=0)
        moving_axes = [(i, a) for i, a in axes if span[i] > 1e-9] or axes[:1]
        break
    for n, (name, res) in enumerate(results.items()):
        c = COLORS[n % len(COLORS)]
        sp, met = res.setpoints, res.metrics
        if len(sp) < 4 or met is None:
            continue
        t = sp.t
        if n == 0:
            ax_path.plot(sp.xyz[:, 0], sp.xyz[:, 1], color="0.3", lw=1.0)
        ax_feed.plot(t, sp.feed, color=c, lw=1.2, label=name)
        tv, ta, tj = t[:-1] + 0.5 * (t[1] - t[0]), t[1:-1], t[1:-2] + 0.5 * (t[1] - t[0])
        tc = tv
        for i, a in moving_axes:
            st = AXIS_STYLES[a]
            lab = f"{name} {a}"
            ax_vel.plot(tv, met.axis_velocity[:, i], st, color=c, lw=1.0, label=lab)
            ax_acc.plot(ta, met.axis_accel[:, i], st, color=c, lw=1.0, label=lab)
            ax_jerk.plot(tj, met.axis_jerk[:, i], st, color=c, lw=0.9, label=lab)
        ax_chord.plot(tc, met.chord_error * 1e3, color=c, lw=1.0, label=name)
        ce = getattr(res, "extra", {}).get("contour_error")
        if ce is not None and len(ce):
            m = min(len(ce), len(t))
            peak = float(np.max(ce)) * 1e3
            lab = f"{name} (max {peak:.3g} µm)"
            ax_ct.plot(t[:m], ce[:m] * 1e3, color=c, lw=0.9, label=lab)
            ax_cs.plot(sp.s[:m], ce[:m] * 1e3, color=c, lw=0.9, label=lab)
    lim_v = min(machine.axis_array("max_velocity"))
    lim_a = min(machine.axis_array("max_accel"))
    lim_j = min(machine.axis_array("max_jerk"))
    for ax, lim in ((ax_acc, lim_a), (ax_jerk, lim_j), (ax_vel, lim_v)):
        ax.axhline(lim, color="k", lw=0.8, ls="-.")
        ax.axhline(-lim, color="k", lw=0.8, ls="-.")
    ax_feed.axhline(machine.max_feed, color="k", lw=0.8, ls="-.", label="max feed")
    ax_chord.axhline(machine.chord_tolerance * 1e3, color="k", lw=1.0, ls="-.", label="tolerance")
    ax_path.set(title="(a) path (setpoints)", xlabel="x (mm)", ylabel="y (mm)")
    ax_path.set_aspect("equal", adjustable="datalim")
    ax_feed.set(title="(b) feed", xlabel="time (s)", ylabel="feed (mm/s)")
    ax_vel.set(title="(c) axis velocity", xlabel="time (s)", ylabel="mm/s")
    ax_acc.set(title="(d) axis acceleration", xlabel="time (s)", ylabel="mm/s²")
    ax_jerk.set(title="(e) axis jerk", xlabel="time (s)", ylabel="mm/s³")
    ax_chord.set(title="(f) chord error", xlabel="time (s)", ylabel="µm")
    ax_ct.set(title="(g) contour error (actual to exact path)", xlabel="time (s)", ylabel="µm")
    ax_cs.set(title="(h) contour error along the path", xlabel="arc length (mm)", ylabel="µm")
    if not any(getattr(r, "extra", {}).get("contour_error") is not None for r in results.values()):
        for ax in (ax_ct, ax_cs):
            ax.text(0.5, 0.5, "no drives (link none)", ha="center", transform=ax.transAxes)
    jmax = max(
        (float(np.max(np.abs(r.metrics.axis_jerk))) for r in results.values() if r.metrics),
        default=lim_j,
    )
    if jmax > 4 * lim_j:  # keep the limit readable when a planner ignores it
        ax_jerk.set_ylim(-4 * lim_j, 4 * lim_j)
        ax_jerk.text(0.01, 0.02, f"clipped: peak {jmax:.3g} mm/s³", transform=ax_jerk.transAxes)
    cmax = max(
        (float(np.max(r.metrics.chord_error)) for r in results.values() if r.metrics), default=0
    )
    if cmax > 5 * machine.chord_tolerance:
        ax_chord.set_ylim(0, 5 * machine.chord_tolerance * 1e3)
        ax_chord.text(0.01, 0.9, f"clipped: peak {cmax * 1e3:.3g} µm", transform=ax_chord.transAxes)
    for ax in (ax_feed, ax_chord, ax_ct, ax_cs):
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8, loc="upper right")
    for ax in (ax_vel, ax_acc, ax_jerk):
        ax.legend(fontsize=7, loc="upper right", ncol=len(results))
    for ax in axs.ravel()[1:]:
        ax.grid(alpha=0.3)
    if title:
        fig.suptitle(title)
    out = Path(out)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
