"""Benchmarks of the stages: they sit above every layer they measure (docs/architecture.md).

One module per stage (`gcode`, `planning`, `interpolation`, `link`, `pipeline`, `optimum`,
the jerk-bounded optimum by IPOPT, and `floor`, the jerk floor at G64 corners); each benchmark
is a function ``(quick) -> list[Figure]`` that measures its figure beside its peer (toppra,
ruckig, IPOPT, LinuxCNC rs274) on the same input in the same process. `cnc-emu bench` runs
`default_benchmarks()` in this order.
"""

from __future__ import annotations

from cnc_emu.bench.figures import Benchmark, BenchRun, Figure, run_benchmarks

__all__ = ["BenchRun", "Benchmark", "Figure", "default_benchmarks", "run_benchmarks"]


def default_benchmarks() -> list[Benchmark]:
    """The benchmarks of the `cnc-emu bench` table, in table order (each module's, in order)."""
    from cnc_emu.bench import floor, gcode, interpolation, link, optimum, pipeline, planning

    modules = (planning, optimum, floor, gcode, interpolation, link, pipeline)
    return [b for m in modules for b in m.BENCHMARKS]
