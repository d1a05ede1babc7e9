"""Whole-pipeline benchmarks: time to the first setpoint, peak memory of a long run."""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
import time
from typing import Any

from cnc_emu.bench.figures import SEED, Benchmark, Figure, benchmark
from cnc_emu.samples.cam import generate_cam_program

BENCHMARKS: list[Benchmark] = []  # this module's, in table order


def time_to_first_setpoint(program: Any, machine: Any, repeats: int = 5) -> float:
    """Median CPU time [s] (``time.process_time``: the machine is shared, so wall time says
    more about the other work on it) from a validated Program to the first setpoint (link none;
    one thread: the planner runs in the caller's)."""
    from cnc_emu.controller import Controller

    times = []
    for _ in range(repeats):
        t0 = time.process_time()
        ctl = Controller(machine, "tfss", "exact", "none")
        ctl.load(program)
        ctl.start()
        win = ctl.step_window(max_ticks=1)
        times.append(time.process_time() - t0)
        ctl.close()
        if win is None or len(win.setpoints) == 0:
            raise RuntimeError("no setpoint produced")
    return statistics.median(times)


@benchmark(BENCHMARKS, "time to first setpoint")
def first_setpoint(quick: bool) -> list[Figure]:
    """Time to first setpoint (CPU time) for a 200-block and a 20,000-block program (tfss,
    link none); the program is interpreted (and its soft limits checked) before the clock."""
    from cnc_emu.config import load_machine
    from cnc_emu.gcode import parse_string

    machine = load_machine("default")
    group = "time to first setpoint (tfss)"
    sizes = (200, 2_000) if quick else (200, 20_000)
    out = []
    base = None
    for n in sizes:
        program = parse_string(generate_cam_program(n, SEED), f"<cam {n}>", machine)
        t = time_to_first_setpoint(program, machine, 1 if quick and n > 200 else 5)
        out.append(
            Figure(group, f"{n}-block program", t, "s CPU", base, "200 blocks" if base else "")
        )
        base = base or t
    return out


_MEMORY_SCRIPT = r"""
import json, resource, sys
from cnc_emu.config import load_machine
from cnc_emu.controller import run_program
from cnc_emu.gcode import parse_string
from cnc_emu.samples.cam import generate_cam_program


def peak_kib():
    # VmHWM: this process' own peak RSS; ru_maxrss would keep the parent's peak across exec
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1])
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss


m = load_machine("default")
program = parse_string(generate_cam_program(int(sys.argv[1]), 0), "<cam>", m)
base = peak_kib()
r = run_program(program, m, planner="tfss", link="none")
peak = peak_kib()
print(json.dumps({"base_kib": base, "peak_kib": peak, "setpoints": r.summary.setpoints}))
"""


def peak_memory(n_blocks: int) -> dict[str, float]:
    """Peak RSS [MiB] (VmHWM) of a fresh process that runs an `n_blocks` program (tfss, link
    none), and its peak after imports and parsing."""
    proc = subprocess.run(
        [sys.executable, "-c", _MEMORY_SCRIPT, str(n_blocks)],
        capture_output=True,
        text=True,
        timeout=1800,
        check=False,
    )
    if proc.returncode != 0:
        raise RuntimeError(proc.stderr.strip().splitlines()[-1] if proc.stderr else "failed")
    d = json.loads(proc.stdout.strip().splitlines()[-1])
    return {
        "peak_mib": d["peak_kib"] / 1024,
        "base_mib": d["base_kib"] / 1024,
        "setpoints": float(d["setpoints"]),
    }


@benchmark(BENCHMARKS, "peak memory")
def memory(quick: bool) -> list[Figure]:
    """Peak memory of a full run of the long program, in a subprocess."""
    n = 1_000 if quick else 20_000
    d = peak_memory(n)
    group = f"peak memory, {n}-block program"
    note = f"{int(d['setpoints'])} setpoints; RSS after import+parse {d['base_mib']:.0f} MiB"
    return [Figure(group, "peak RSS (full run, tfss, link none)", d["peak_mib"], "MiB", note=note)]
