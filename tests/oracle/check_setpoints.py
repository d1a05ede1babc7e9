#!/usr/bin/env python
"""Independent setpoint checker: reads a setpoint CSV and the program's curves, reports the metrics.

It imports nothing from cnc_emu: the curves come from the G-code itself (a small regex parser for
absolute G0/G1, G2/G3 in the G17/G18/G19 planes with I/J/K, P turns and helical moves, Fanuc
G6.2 and LinuxCNC G5.2 NURBS) or from the JSON lines of `cnc-emu parse` (``--parse-json``);
NURBS are evaluated with a textbook de Boor on homogeneous points written here. Each setpoint is
projected onto the path (dense search near its commanded arc length, then golden-section
refinement), then:

- deviation: distance from each setpoint to the path;
- chord error: largest distance from the path between consecutive setpoints to their chord;
- feed fluctuation: |arc length between consecutive setpoints − commanded Δs| / commanded Δs over
  the periods with Δs ≥ MIN_DS (see below; arc length by Richardson-extrapolated chord sums), and
  the largest absolute displacement error over every moving period;
- axis velocity, acceleration, jerk: 1st–3rd finite differences of the setpoints;
- continuity at joins: the displacement error of the periods that cross from one curve to the
  next (a jump at a join shows there).

Usage: check_setpoints.py SETPOINTS.csv PROGRAM.ngc [--parse-json FILE] [--json]
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys

import numpy as np

MOVING_DS = 1e-6  # [mm] periods moving less are at rest
# The CSV holds positions and s to 9 decimals: the realized arc length of a period is known to
# about ROUNDING_MM (two rounded points, two rounded s values). The fluctuation is therefore
# reported over the periods with Δs ≥ MIN_DS, where rounding adds at most ROUNDING_MM / MIN_DS.
ROUNDING_MM = 3e-9
MIN_DS = 0.01  # [mm]
GOLD = (math.sqrt(5.0) - 1.0) / 2.0


# -- curves, each on u in [0, 1] -------------------------------------------------------------------
class LineC:
    def __init__(self, a, b):
        self.a, self.b = np.asarray(a, float), np.asarray(b, float)

    def __call__(self, u):
        u = np.asarray(u, float)[:, None]
        return self.a + u * (self.b - self.a)


class ArcC:
    """Arc about `normal` through `center`; turns > 0 counter-clockwise (LinuxCNC convention)."""

    def __init__(self, start, end, center, normal=(0, 0, 1), turns=1):
        p0, p1, c = (np.asarray(x, float) for x in (start, end, center))
        n = np.asarray(normal, float)
        n = n / np.linalg.norm(n)
        r0 = (p0 - c) - n * np.dot(p0 - c, n)
        r1 = (p1 - c) - n * np.dot(p1 - c, n)
        self.r = np.linalg.norm(r0)
        self.e1 = r0 / self.r
        self.e2 = np.cross(n, self.e1)
        self.n, self.c = n, c + 0.0
        ang = math.atan2(np.dot(r1, self.e2), np.dot(r1, self.e1)) % (2 * math.pi)
        if ang < 1e-12:
            ang = 2 * math.pi
        if turns > 0:
            self.sweep = ang + 2 * math.pi * (turns - 1)
        else:
            cw = 2 * math.pi - ang if ang < 2 * math.pi else 2 * math.pi
            self.sweep = -((cw if cw > 1e-12 else 2 * math.pi) + 2 * math.pi * (-turns - 1))
        self.h = float(np.dot(p1 - p0, n))

    def __call__(self, u):
        th = np.asarray(u, float) * self.sweep
        return (
            self.c
            + self.r * (np.cos(th)[:, None] * self.e1 + np.sin(th)[:, None] * self.e2)
            + (np.asarray(u, float) * self.h)[:, None] * self.n
        )


class NurbsC:
    """NURBS by de Boor's algorithm on homogeneous control points (vectorized over u)."""

    def __init__(self, degree, knots, points, weights):
        self.p = int(degree)
        k = np.asarray(knots, float)
        self.k = (k - k[0]) / (k[-1] - k[0])
        w = np.asarray(weights, float)
        self.h = np.hstack([np.asarray(points, float) * w[:, None], w[:, None]])

    def __call__(self, u):
        u = np.clip(np.asarray(u, float), 0.0, 1.0)
        p, kv, n = self.p, self.k, len(self.h) - 1
        span = np.clip(np.searchsorted(kv, u, side="right") - 1, p, n)
        d = np.stack([self.h[span - p + j] for j in range(p + 1)])  # (p+1, m, 4)
        for r in range(1, p + 1):
            for j in range(p, r - 1, -1):
                lo = kv[span + j - p]
                den = kv[span + j + 1 - r] - lo
                alpha = np.where(den > 0, (u - lo) / np.where(den > 0, den, 1.0), 0.0)
                d[j] = (1.0 - alpha)[:, None] * d[j - 1] + alpha[:, None] * d[j]
        return d[p][:, :3] / d[p][:, 3:4]


# -- programs -------------------------------------------------------------------------------------
_WORD = re.compile(r"([A-Z])\s*([-+]?(?:\d+\.?\d*|\.\d+))")


# G17 / G18 / G19: (first axis, second axis, normal axis, center words); G3 turns counter-
# clockwise about the normal first × second (LinuxCNC: XY about +Z, ZX about +Y, YZ about +X)
_PLANES = {17: (0, 1, 2, "IJ"), 18: (2, 0, 1, "KI"), 19: (1, 2, 0, "JK")}


def linuxcnc_g52_knots(n_points: int, order: int) -> np.ndarray:
    """LinuxCNC's documented G5.2 knot vector: for n + 1 control points and order k, k zeros,
    then 1 .. n − k + 1, then k copies of n − k + 2 (clamped uniform)."""
    n, k = n_points - 1, order
    return np.concatenate([np.zeros(k), np.arange(1, n - k + 2), np.full(k, n - k + 2.0)])


def parse_gcode(text: str) -> list:
    """Curves of a simple absolute-mm program.

    G0/G1; G2/G3 in the G17/G18/G19 plane with I/J/K centers, P turns and a helical move along
    the plane's normal; Fanuc G6.2 NURBS (explicit knots); LinuxCNC G5.2 … G5.3 NURBS (the
    current position is the first control point, weight 1 or the P of a G5.2 without X/Y; each
    X Y [P] adds one; order L, 3 by default; the knots of :func:`linuxcnc_g52_knots`).
    """
    curves: list = []
    pos = np.zeros(3)
    motion = None
    plane = 17
    nurbs = None  # [order, knots, points, weights]
    g52 = None  # [order, points, weights]
    for raw in text.splitlines():
        line = re.sub(r"\(.*?\)|;.*", "", raw).upper().strip()
        if not line or line.startswith("%"):
            continue
        words = [(m.group(1), float(m.group(2))) for m in _WORD.finditer(line)]
        g = [v for k, v in words if k == "G"]
        vals = {k: v for k, v in words if k != "G"}
        if nurbs is not None:
            if "K" in vals and not any(a in vals for a in "XYZ"):
                nurbs[1].append(vals["K"])
                if len(nurbs[1]) == len(nurbs[2]) + nurbs[0]:
                    order, kn, pts, ws = nurbs
                    curves.append(NurbsC(order - 1, kn, pts, ws))
                    pos = np.array(pts[-1])
                    nurbs = None
                continue
            if "K" in vals:
                p = [vals.get(a, nurbs[2][-1][i]) for i, a in enumerate("XYZ")]
                nurbs[1].append(vals["K"])
                nurbs[2].append(p)
                nurbs[3].append(vals.get("R", 1.0))
                continue
        if g52 is not None:
            if any(abs(x - 5.3) < 1e-9 for x in g):
                order, pts, ws = g52
                curves.append(NurbsC(order - 1, linuxcnc_g52_knots(len(pts), order), pts, ws))
                pos = np.array(pts[-1])
                g52 = None
                continue
            if "X" in vals or "Y" in vals:
                last = g52[1][-1]
                g52[1].append([vals.get("X", last[0]), vals.get("Y", last[1]), pos[2]])
                g52[2].append(vals.get("P", 1.0))
            continue
        if 91 in g:
            raise SystemExit("check_setpoints: G91 is not supported (use --parse-json)")
        for x in g:
            if x in (17, 18, 19):
                plane = int(x)
        if any(abs(x - 5.2) < 1e-9 for x in g):
            order = int(vals.get("L", 3))
            xy = "X" in vals or "Y" in vals
            g52 = [order, [list(pos)], [1.0 if xy else vals.get("P", 1.0)]]
            if xy:
                g52[1].append([vals.get("X", pos[0]), vals.get("Y", pos[1]), pos[2]])
                g52[2].append(vals.get("P", 1.0))
            continue
        if any(abs(x - 6.2) < 1e-9 for x in g):
            p = [vals.get(a, pos[i]) for i, a in enumerate("XYZ")]
            nurbs = [int(vals.get("P", 4)), [vals["K"]], [p], [vals.get("R", 1.0)]]
            continue
        for x in g:
            if x in (0, 1, 2, 3):
                motion = int(x)
        if motion is None or not any(a in vals for a in "XYZ"):
            continue
        end = np.array([vals.get(a, pos[i]) for i, a in enumerate("XYZ")])
        if motion in (0, 1):
            if np.linalg.norm(end - pos) > 1e-9:
                curves.append(LineC(pos, end))
        else:
            first, second, axis, (w1, w2) = _PLANES[plane]
            c = pos.copy()
            c[first] += vals.get(w1, 0.0)
            c[second] += vals.get(w2, 0.0)
            normal = np.zeros(3)
            normal[axis] = 1.0
            turns = 1 if motion == 3 else -1
            if "P" in vals:
                turns *= int(vals["P"])
            curves.append(ArcC(pos, end, c, normal, turns))
        pos = end
    return curves


def load_parse_json(path: str) -> list:
    """Curves from the JSON lines of `cnc-emu parse`."""
    curves: list = []
    with open(path, encoding="utf-8") as fh:
        for line in fh:
            d = json.loads(line)
            kind = d.get("kind")
            if kind in ("rapid", "line"):
                if np.linalg.norm(np.subtract(d["end"], d["start"])) > 1e-9:
                    curves.append(LineC(d["start"], d["end"]))
            elif kind == "arc":
                curves.append(ArcC(d["start"], d["end"], d["center"], d["normal"], d["turns"]))
            elif kind == "nurbs":
                curves.append(NurbsC(d["degree"], d["knots"], d["points"], d["weights"]))
    return curves


# -- the checks -----------------------------------------------------------------------------------
def _dist_chord(p, a, b):
    ab = b - a
    den = np.maximum(np.einsum("...i,...i->...", ab, ab), 1e-300)
    t = np.clip(np.einsum("...i,...i->...", p - a, ab) / den, 0.0, 1.0)
    return np.linalg.norm(p - a - t[..., None] * ab, axis=-1)


def _polylen(curve, lo, hi, m):
    u = lo[:, None] + (hi - lo)[:, None] * np.linspace(0, 1, m + 1)[None, :]
    p = curve(u.ravel()).reshape(len(lo), m + 1, 3)
    return np.linalg.norm(np.diff(p, axis=1), axis=2).sum(axis=1)


def arc_len(curve, lo, hi, m=16):
    """Richardson-extrapolated chord sums (error O(h⁴))."""
    return (4.0 * _polylen(curve, lo, hi, 2 * m) - _polylen(curve, lo, hi, m)) / 3.0


def project(curves, xyz, s_cmd, spacing=0.02):
    """(curve index, u, distance) of every setpoint, searching near its commanded arc length."""
    tab_c, tab_u, tab_p = [], [], []
    for i, c in enumerate(curves):
        approx = float(arc_len(c, np.array([0.0]), np.array([1.0]), 64)[0])
        n = int(min(200000, max(16, math.ceil(approx / spacing))))
        u = np.linspace(0, 1, n + 1)
        tab_c.append(np.full(n + 1, i))
        tab_u.append(u)
        tab_p.append(c(u))
    tc, tu, tp = np.concatenate(tab_c), np.concatenate(tab_u), np.concatenate(tab_p)
    ts = np.concatenate(([0.0], np.cumsum(np.linalg.norm(np.diff(tp, axis=0), axis=1))))
    reach = 2.0 + 1e-3 * ts[-1]  # [mm] search window around the commanded s
    lo = np.searchsorted(ts, s_cmd - reach)
    hi = np.searchsorted(ts, s_cmd + reach, side="right")
    best = np.empty(len(xyz), int)
    for k in range(len(xyz)):
        seg = slice(max(lo[k] - 1, 0), min(hi[k] + 1, len(ts)))
        d = np.einsum("ij,ij->i", tp[seg] - xyz[k], tp[seg] - xyz[k])
        best[k] = seg.start + int(np.argmin(d))
    ci0 = tc[best]
    u0 = tu[best]
    steps = np.array([1.0 / (np.count_nonzero(tc == i) - 1) for i in range(len(curves))])
    ci, u = ci0.copy(), u0.copy()
    dist = np.full(len(xyz), np.inf)
    # refine on the nearest sample's curve and, next to a junction, on the neighbouring curve
    for off in (0, -1, 1):
        cand = ci0 + off
        ok = (cand >= 0) & (cand < len(curves))
        if off == -1:
            ok &= u0 <= steps[ci0]
        elif off == 1:
            ok &= u0 >= 1 - steps[ci0]
        for i in np.unique(cand[ok]):
            m = np.flatnonzero(ok & (cand == i))
            st = steps[i]
            if off == 0:
                a, b = np.clip(u0[m] - st, 0, 1), np.clip(u0[m] + st, 0, 1)
            elif off == -1:
                a, b = np.full(len(m), 1 - st), np.ones(len(m))
            else:
                a, b = np.zeros(len(m)), np.full(len(m), st)
            uu, dd = _golden_nearest(curves[i], xyz[m], a, b)
            better = dd < dist[m]
            ci[m[better]], u[m[better]], dist[m[better]] = i, uu[better], dd[better]
    return ci, u, dist


def _golden_nearest(c, pts, a, b, iters=60):
    """Golden-section search of the nearest curve point on [a, b] (unimodal near a sample)."""
    for _ in range(iters):
        x1, x2 = b - GOLD * (b - a), a + GOLD * (b - a)
        f1 = np.linalg.norm(c(x1) - pts, axis=1)
        f2 = np.linalg.norm(c(x2) - pts, axis=1)
        left = f1 < f2
        b, a = np.where(left, x2, b), np.where(left, a, x1)
    cands = np.stack([a, (a + b) / 2, b], axis=1)
    d = np.stack([np.linalg.norm(c(cands[:, j]) - pts, axis=1) for j in range(3)], axis=1)
    j = np.argmin(d, axis=1)
    rows = np.arange(len(pts))
    return cands[rows, j], d[rows, j]


def _pieces(curves, ci, u):
    out = []  # (pair, curve, ua, ub)
    for k in range(len(ci) - 1):
        a, b = int(ci[k]), int(ci[k + 1])
        if a == b:
            out.append((k, a, u[k], u[k + 1]))
        else:
            out.append((k, a, u[k], 1.0))
            out += [(k, m, 0.0, 1.0) for m in range(a + 1, b)]
            out.append((k, b, 0.0, u[k + 1]))
    return out


def check(curves, data, samples=64, min_ds=MIN_DS):
    """The metrics dict of a setpoint table (columns t, x, y, z, s, ...)."""
    xyz = np.c_[data["x"], data["y"], data["z"]]
    s = data["s"]
    T = float(np.median(np.diff(data["t"])))
    ci, u, dev = project(curves, xyz, s)
    pieces = _pieces(curves, ci, u)
    n = len(xyz) - 1
    chord = np.zeros(n)
    arc = np.zeros(n)
    arr = np.array([(p[0], p[1], p[2], p[3]) for p in pieces], dtype=float).reshape(-1, 4)
    pair, cidx = arr[:, 0].astype(int), arr[:, 1].astype(int)
    for i in np.unique(cidx):
        m = np.flatnonzero(cidx == i)
        c = curves[i]
        lo, hi = arr[m, 2], arr[m, 3]
        x = lo[:, None] + (hi - lo)[:, None] * np.linspace(0, 1, samples + 1)[None, :]
        p = c(x.ravel()).reshape(len(m), samples + 1, 3)
        A, B = xyz[pair[m]], xyz[pair[m] + 1]
        d = _dist_chord(p, A[:, None], B[:, None])
        j = np.argmax(d, axis=1)
        rows = np.arange(len(m))
        a = x[rows, np.maximum(j - 1, 0)]
        b = x[rows, np.minimum(j + 1, samples)]
        best = d.max(axis=1)
        for _ in range(40):
            x1, x2 = b - GOLD * (b - a), a + GOLD * (b - a)
            f1, f2 = _dist_chord(c(x1), A, B), _dist_chord(c(x2), A, B)
            best = np.maximum(best, np.maximum(f1, f2))
            right = f1 < f2
            a, b = np.where(right, x1, a), np.where(right, b, x2)
        np.maximum.at(chord, pair[m], best)
        np.add.at(arc, pair[m], arc_len(c, lo, hi))
    ds = np.diff(s)
    moving = ds > MOVING_DS
    err = np.abs(arc - ds)
    resolved = ds >= min_ds
    fl = err[resolved] / ds[resolved]
    joins = (ci[1:] != ci[:-1]) & moving  # periods that cross from one curve to the next
    v = np.diff(xyz, 1, axis=0) / T
    acc = np.diff(xyz, 2, axis=0) / T**2
    jerk = np.diff(xyz, 3, axis=0) / T**3
    return {
        "setpoints": int(len(xyz)),
        "period_s": T,
        "max_path_deviation_mm": float(dev.max()),
        "max_chord_error_mm": float(chord.max()) if n > 0 else 0.0,
        "mean_chord_error_mm": float(chord[moving].mean()) if np.any(moving) else 0.0,
        "max_feed_fluctuation": float(fl.max()) if fl.size else 0.0,
        "fluctuation_rounding_bound": ROUNDING_MM / min_ds,
        "max_displacement_error_mm": float(err[moving].max()) if np.any(moving) else 0.0,
        "max_axis_velocity": np.abs(v).max(axis=0).tolist() if n > 0 else [0.0] * 3,
        "max_axis_accel": np.abs(acc).max(axis=0).tolist() if n > 1 else [0.0] * 3,
        "max_axis_jerk": np.abs(jerk).max(axis=0).tolist() if n > 2 else [0.0] * 3,
        "joins_crossed": int(np.count_nonzero(joins)),
        "max_join_displacement_error_mm": float(err[joins].max()) if np.any(joins) else 0.0,
        "start_xyz": xyz[0].tolist(),
        "end_xyz": xyz[-1].tolist(),
    }


def read_csv(path: str) -> dict[str, np.ndarray]:
    with open(path, encoding="utf-8") as fh:
        header = fh.readline().strip().split(",")
    table = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return {h: table[:, i] for i, h in enumerate(header)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("setpoints")
    ap.add_argument("program")
    ap.add_argument("--parse-json", default=None, help="curves from `cnc-emu parse` JSON lines")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    if args.parse_json:
        curves = load_parse_json(args.parse_json)
    else:
        with open(args.program, encoding="utf-8") as fh:
            curves = parse_gcode(fh.read())
    res = check(curves, read_csv(args.setpoints))
    if args.json:
        print(json.dumps(res))
    else:
        for k, v in res.items():
            print(f"{k:24s} {v}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
