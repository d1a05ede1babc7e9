#!/usr/bin/env python
"""Independent G64 tolerance check: how far do the setpoints leave the programmed path?

Imports nothing from cnc_emu. The programmed path is LinuxCNC's own reading of the program
(``rs274`` canonical STRAIGHT_TRAVERSE / STRAIGHT_FEED / ARC_FEED moves) when rs274 is installed,
else the regex parser of ``check_setpoints`` (G0/G1/G2/G3). Arcs are sampled into chords of
sagitta ≤ 0.1 µm. For each setpoint the distance to the nearest segment is exact: a KD-tree on
points spaced along the polyline proposes candidate segments, and any setpoint whose candidates
all lie farther than the tolerance is checked against every segment.

Usage: check_tolerance.py SETPOINTS.csv PROGRAM.ngc [--json]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import shutil
import subprocess
import sys
import tempfile

import numpy as np
from scipy.spatial import cKDTree

SAGITTA = 1e-4  # [mm] arc sampling


def _arc_points(p0, p1, center, normal, turns, sagitta=SAGITTA) -> np.ndarray:
    p0, p1, c, n = (np.asarray(x, float) for x in (p0, p1, center, normal))
    n = n / np.linalg.norm(n)
    r0 = (p0 - c) - n * np.dot(p0 - c, n)
    r1 = (p1 - c) - n * np.dot(p1 - c, n)
    R = float(np.linalg.norm(r0))
    e1 = r0 / R
    e2 = np.cross(n, e1)
    ang = math.atan2(float(np.dot(r1, e2)), float(np.dot(r1, e1))) % (2 * math.pi)
    if ang <= 1e-12:
        ang = 2 * math.pi
    if turns > 0:
        sweep = ang + 2 * math.pi * (turns - 1)
    else:
        sweep = -(
            (2 * math.pi - ang if ang < 2 * math.pi else 2 * math.pi) + 2 * math.pi * (-turns - 1)
        )
    R1 = float(np.linalg.norm(r1))
    step = 2.0 * math.acos(max(-1.0, 1.0 - sagitta / max(R, 1e-9)))
    m = max(2, int(math.ceil(abs(sweep) / max(step, 1e-6))) + 1)
    th = np.linspace(0.0, sweep, m)
    rr = R + (R1 - R) * th / sweep
    h = float(np.dot(p1 - p0, n))
    base = c + n * np.dot(p0 - c, n)
    pts = base + rr[:, None] * (np.cos(th)[:, None] * e1 + np.sin(th)[:, None] * e2)
    pts += (th / sweep)[:, None] * h * n
    pts[0], pts[-1] = p0, p1
    return pts


_CANON = re.compile(r"(STRAIGHT_TRAVERSE|STRAIGHT_FEED|ARC_FEED)\((.*)\)")


def rs274_polyline(program: str) -> list[np.ndarray]:
    """Polylines (one per move) of rs274's canonical moves, in mm and absolute coordinates."""
    exe = shutil.which("rs274")
    with tempfile.TemporaryDirectory() as tmp:
        tbl = os.path.join(tmp, "tool.tbl")
        with open(tbl, "w") as f:
            f.write("T1 P1 D0 Z0 ;\n")
        out = os.path.join(tmp, "out.txt")
        subprocess.run(
            [exe, "-g", "-n", "2", "-t", tbl, program, out],
            input=b"",
            capture_output=True,
            timeout=300,
            check=False,
        )
        text = open(out).read()
    units = 1.0
    if re.search(r"USE_LENGTH_UNITS\(CANON_UNITS_INCHES\)", text):
        units = 25.4
    pos = np.zeros(3)
    plane = "XY"
    moves: list[np.ndarray] = []
    for line in text.splitlines():
        if "SELECT_PLANE" in line:
            plane = line.split("CANON_PLANE_")[1][:2]
        if "USE_LENGTH_UNITS" in line:
            units = 25.4 if "INCHES" in line else 1.0
        m = _CANON.search(line)
        if not m:
            continue
        vals = [float(v) for v in m.group(2).split(",")]
        if m.group(1) != "ARC_FEED":
            end = np.array(vals[:3]) * units
            moves.append(np.vstack([pos, end]))
            pos = end
            continue
        # ARC_FEED(first_end, second_end, first_axis, second_axis, rotation, axis_end_point, ...)
        fe, se, fa, sa, rot, ae = vals[:6]
        idx = {"XY": (0, 1, 2), "YZ": (1, 2, 0), "XZ": (2, 0, 1)}[plane]
        end = np.zeros(3)
        cen = np.zeros(3)
        end[idx[0]], end[idx[1]], end[idx[2]] = fe * units, se * units, ae * units
        cen[idx[0]], cen[idx[1]], cen[idx[2]] = fa * units, sa * units, pos[idx[2]]
        normal = np.zeros(3)
        normal[idx[2]] = 1.0
        moves.append(_arc_points(pos, end, cen, normal, int(rot)))
        pos = end
    return moves


def regex_polyline(program: str) -> list[np.ndarray]:
    """Fallback: the check_setpoints parser (no rs274)."""
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from check_setpoints import ArcC, LineC, parse_gcode  # noqa: PLC0415

    moves = []
    for c in parse_gcode(open(program).read()):
        if isinstance(c, LineC):
            moves.append(np.vstack([c.a, c.b]))
        elif isinstance(c, ArcC):
            u = np.linspace(0.0, 1.0, 2000)
            moves.append(c(u))
    return moves


def distances(xyz: np.ndarray, moves: list[np.ndarray], tol: float) -> np.ndarray:
    """Exact distance of each point to the nearest segment of the polylines."""
    a = np.vstack([m[:-1] for m in moves])
    b = np.vstack([m[1:] for m in moves])
    keep = np.linalg.norm(b - a, axis=1) > 0
    a, b = a[keep], b[keep]
    L = np.linalg.norm(b - a, axis=1)
    spacing = max(tol / 4.0, 1e-4)
    reps = np.maximum(1, np.ceil(L / spacing).astype(int))
    seg = np.repeat(np.arange(len(a)), reps)
    frac = (np.arange(len(seg)) - np.repeat(np.cumsum(reps) - reps, reps) + 0.5) / np.repeat(
        reps, reps
    )
    samples = a[seg] + frac[:, None] * (b - a)[seg]
    tree = cKDTree(samples)
    _, nn = tree.query(xyz, k=min(16, len(samples)))
    nn = np.atleast_2d(nn)
    cand = seg[nn]  # (n, k)
    d = _seg_dist(xyz[:, None, :], a[cand], b[cand]).min(axis=1)
    for i in np.flatnonzero(d > tol):  # exact search where the candidates did not suffice
        d[i] = _seg_dist(xyz[i][None, :], a, b).min()
    return d


def _seg_dist(p, a, b):
    ab = b - a
    den = np.maximum(np.sum(ab * ab, axis=-1), 1e-300)
    t = np.clip(np.sum((p - a) * ab, axis=-1) / den, 0.0, 1.0)
    r = p - a - t[..., None] * ab
    return np.sqrt(np.sum(r * r, axis=-1))


def read_xyz(path: str) -> np.ndarray:
    data = np.genfromtxt(path, delimiter=",", names=True)
    return np.column_stack([data["x"], data["y"], data["z"]])


def check(setpoints_csv: str, program: str, tol: float) -> dict:
    xyz = read_xyz(setpoints_csv)
    moves = rs274_polyline(program) if shutil.which("rs274") else regex_polyline(program)
    d = distances(xyz, moves, tol)
    end = moves[-1][-1]
    return {
        "reference": "rs274" if shutil.which("rs274") else "regex",
        "setpoints": int(len(xyz)),
        "max_deviation_mm": float(d.max()),
        "over_tolerance": int(np.sum(d > tol)),
        "end_error_mm": float(np.linalg.norm(xyz[-1] - end)),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("setpoints")
    ap.add_argument("program")
    ap.add_argument("--tolerance", type=float, default=0.1, help="[mm] reported over-count bound")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    res = check(args.setpoints, args.program, args.tolerance)
    print(json.dumps(res) if args.json else "\n".join(f"{k}: {v}" for k, v in res.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
