"""Offline interpolation throughput (measured, not estimated); the benchmark `interpolation`.

The profile is planned first (not timed); then the interpolator samples it window by window
exactly as the controller does (profile sampling, segment lookup, mapper, curve evaluation).
Times are CPU times (``time.process_time``: the machine is shared).
"""

from __future__ import annotations

import time
from pathlib import Path as FsPath
from typing import Any

from cnc_emu.bench.figures import Benchmark, Figure, benchmark
from cnc_emu.config import MachineConfig, load_machine
from cnc_emu.geometry.path import Path
from cnc_emu.interpolation.interpolator import Interpolator, window_ticks
from cnc_emu.interpolation.mappers import get_mapper
from cnc_emu.samples.cam import generate_cam_program

BENCHMARKS: list[Benchmark] = []  # this module's, in table order


def _cam_path(n_blocks: int, machine: MachineConfig) -> Path:
    from cnc_emu.gcode import parse_string

    program = parse_string(generate_cam_program(n_blocks), machine=machine)
    return Path.from_program(program, machine)


def throughput(
    path: Path,
    machine: MachineConfig,
    mapper: str = "exact",
    planner: str = "constant",
    repeats: int = 3,
) -> dict[str, Any]:
    """Best-of-``repeats`` setpoints per CPU-second of interpolating ``path``'s plan."""
    from cnc_emu.planning import get_planner

    chunks = list(get_planner(planner).plan_iter(path, machine))
    mapper_cls = type(get_mapper(mapper))  # the plugin lookup (entry points) is not timed
    best = float("inf")
    n = 0
    for _ in range(repeats):
        # a fresh mapper (empty caches): its per-curve preparation is timed
        it = Interpolator(path, machine, mapper_cls())
        t_off = 0.0
        n = 0
        t0 = time.process_time()
        for i, ch in enumerate(chunks):
            prof = ch.shift(-ch.t[0])
            k0, k1 = window_ticks(t_off, prof.duration, it.period, i == len(chunks) - 1)
            n += len(it.sample(prof, k0, k1, t_off))
            t_off += prof.duration
        best = min(best, time.process_time() - t0)
    return {
        "setpoints": n,
        "seconds": best,
        "setpoints_per_second": n / best if best > 0 else float("inf"),
        "mapper": mapper,
        "planner": planner,
        "segments": len(path),
    }


def setpoints_per_second(
    quick: bool = False, mapper: str = "exact", machine: str | MachineConfig = "default"
) -> dict[str, Any]:
    """Throughput on the CAM-style benchmark program (G0/G1/G2/G3 roughing + G6.2 finishing).

    Returns ``setpoints_per_second`` (the headline figure), the setpoint count, the best time,
    and the number of path segments; the program mixes lines, arcs and NURBS as a part does.
    """
    m = load_machine(machine) if isinstance(machine, str) else machine
    path = _cam_path(2_000 if quick else 20_000, m)
    return throughput(path, m, mapper=mapper, repeats=1 if quick else 3)


@benchmark(BENCHMARKS, "offline interpolation")
def interpolation(quick: bool) -> list[Figure]:
    """Offline interpolation throughput (plan precomputed, mapper preparation timed)."""
    group = "offline interpolation"
    figs = []
    for mapper in ("exact", "fcp"):
        d = setpoints_per_second(quick=quick, mapper=mapper)
        note = f"{int(d['setpoints'])} setpoints"
        figs.append(
            Figure(group, f"setpoints/s ({mapper} mapper)", d["setpoints_per_second"], note=note)
        )
    fan = FsPath(__file__).resolve().parents[2] / "gcode_samples" / "fan.ngc"
    if fan.is_file():
        from cnc_emu.controller import load_path

        m = load_machine("paper-fan")
        d = throughput(
            load_path(str(fan), m), m, mapper="exact", planner="tfss", repeats=1 if quick else 3
        )
        note = f"{int(d['setpoints'])} setpoints, NURBS only (fan sample)"
        figs.append(Figure(group, "setpoints/s (exact mapper, NURBS path)",
                           d["setpoints_per_second"], note=note))  # fmt: skip
    return figs
