"""`cnc-emu sweep PROGRAMS... --planners P,... --machine M [--vary KEY=V1,V2,...]... --out F.csv`.

Runs every program × planner × mapper × variant in lockstep (simulated time) and writes one row
per run: the inputs, the status, and every summary JSON key. A variant is one combination of the
``--vary`` values (the cartesian product over all ``--vary`` options); each KEY is a dotted
machine key as in ``config.with_overrides`` (``machine.max_feed``, ``axes.*.max_jerk``,
``axes.*.drive.velocity_bandwidth_hz``).

Runs execute in a ``concurrent.futures.ProcessPoolExecutor`` (``--workers N``) or, with
``--scheduler ADDRESS``, on a Dask distributed cluster through ``Client.get_executor()`` (same
code path: a Client is an executor). ``--scheduler local`` starts a LocalCluster of ``--workers``
processes. The workers need cnc-emu installed and the programs at the same paths. Results go to
the CSV file and, when pyarrow is installed, to a Parquet file beside it.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import csv
import itertools
import math
import os
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

from cnc_emu.commands.common import add_machine_arg, add_tool_table_args
from cnc_emu.errors import CncEmuError, ConfigError
from cnc_emu.telemetry.runinfo import LINK_KEYS, SUMMARY_KEYS

SUMMARY_ORDER = SUMMARY_KEYS + LINK_KEYS  # the summary keys of docs/contracts.md, in order
INPUT_COLUMNS = ("program", "planner", "mapper", "machine", "link")
STATUS_COLUMNS = ("status", "error", "wall_time_s")


@dataclass(frozen=True, slots=True)
class SweepCase:
    """One run of a sweep: plain data, so it pickles to any worker."""

    index: int
    program: str
    planner: str
    mapper: str
    machine: str
    overrides: tuple[tuple[str, float], ...] = ()
    link: str = "none"
    tool_table: str | None = None  # --tool-table: overrides the machine's
    tool_table_units: str | None = None


def parse_vary(spec: str) -> tuple[str, tuple[float, ...]]:
    """``"axes.*.max_jerk=1e4,5e4"`` -> ``("axes.*.max_jerk", (10000.0, 50000.0))``."""
    key, sep, values = spec.partition("=")
    key = key.strip()
    if not sep or not key or not values.strip():
        raise ConfigError(f"expected KEY=V1,V2,... got {spec!r}", key="--vary")
    out = []
    for v in values.split(","):
        try:
            num = float(v)
        except ValueError as exc:
            raise ConfigError(f"not a number: {v!r}", key=f"--vary {key}") from exc
        if not math.isfinite(num):
            raise ConfigError(f"not finite: {v!r}", key=f"--vary {key}")
        out.append(num)
    return key, tuple(out)


def build_cases(
    programs: Sequence[str],
    planners: Sequence[str],
    machine: str,
    varies: Sequence[tuple[str, Sequence[float]]] = (),
    *,
    mappers: Sequence[str] = ("exact",),
    link: str = "none",
    tool_table: str | None = None,
    tool_table_units: str | None = None,
) -> list[SweepCase]:
    """Every program × planner × mapper × variant, in that nesting order."""
    keys = [k for k, _ in varies]
    if len(set(keys)) != len(keys):
        raise ConfigError("the same key is varied twice", key="--vary")
    variants = list(itertools.product(*[vals for _, vals in varies])) if varies else [()]
    cases = []
    for prog, planner, mapper, variant in itertools.product(programs, planners, mappers, variants):
        cases.append(
            SweepCase(
                index=len(cases),
                program=str(prog),
                planner=planner,
                mapper=mapper,
                machine=machine,
                overrides=tuple(zip(keys, variant)),
                link=link,
                tool_table=tool_table,
                tool_table_units=tool_table_units,
            )
        )
    return cases


def run_case(case: SweepCase) -> dict[str, Any]:
    """Run one case with the real pipeline; never raises for a CncEmuError (status 'error')."""
    from cnc_emu.config import load_machine, with_overrides, with_tool_table
    from cnc_emu.controller import run_program

    row = _input_row(case)
    t0 = time.perf_counter()
    try:
        machine = load_machine(case.machine)
        if case.overrides:
            machine = with_overrides(machine, dict(case.overrides))
        machine = with_tool_table(machine, case.tool_table, case.tool_table_units)
        result = run_program(
            case.program, machine, planner=case.planner, mapper=case.mapper, link=case.link
        )
    except CncEmuError as exc:
        row.update(status="error", error=f"{type(exc).__name__}: {exc}")
    else:
        fault = getattr(result, "fault", None)
        row.update(status="fault" if fault else "ok", error=str(fault) if fault else "")
        row.update(flatten_summary(getattr(result, "summary", {}) or {}))
    row["wall_time_s"] = time.perf_counter() - t0
    return row


def _input_row(case: SweepCase) -> dict[str, Any]:
    row: dict[str, Any] = {
        "program": case.program,
        "planner": case.planner,
        "mapper": case.mapper,
        "machine": case.machine,
        "link": case.link,
    }
    row.update(dict(case.overrides))
    return row


def flatten_summary(summary: Mapping[str, Any]) -> dict[str, Any]:
    """Summary values as CSV cells: a per-axis list or mapping becomes its maximum under the key
    itself plus one ``KEY_x``/``KEY_y``/``KEY_z`` column per axis."""
    out: dict[str, Any] = {}
    for k, v in summary.items():
        if k in ("planner", "mapper", "link"):
            continue  # already input columns
        if isinstance(v, Mapping):
            items = list(v.items())
        elif isinstance(v, list | tuple):
            items = [("xyz"[i] if len(v) <= 3 else str(i), x) for i, x in enumerate(v)]
        else:
            out[k] = v
            continue
        nums = [float(x) for _, x in items if isinstance(x, int | float)]
        out[k] = max(nums) if nums else ""
        for name, x in items:
            out[f"{k}_{name}"] = x
    return out


def run_sweep(
    cases: Sequence[SweepCase],
    executor: cf.Executor,
    *,
    fn: Callable[[SweepCase], dict[str, Any]] = run_case,
    on_done: Callable[[dict[str, Any]], None] | None = None,
) -> list[dict[str, Any]]:
    """Submit every case to `executor` (a process pool or a dask ``Client.get_executor()``) and
    return the rows in case order. `on_done` is called as each row arrives (progress)."""
    futures = {executor.submit(fn, c): c for c in cases}
    rows: dict[int, dict[str, Any]] = {}
    for fut in cf.as_completed(futures):
        case = futures[fut]
        try:
            row = fut.result()
        except Exception as exc:  # a worker crashed or an unexpected error: keep the sweep going
            row = _input_row(case)
            row.update(status="error", error=f"{type(exc).__name__}: {exc}")
        rows[case.index] = row
        if on_done is not None:
            on_done(row)
    return [rows[c.index] for c in cases]


def columns(rows: Iterable[Mapping[str, Any]], vary_keys: Sequence[str] = ()) -> list[str]:
    """Column order: inputs, varied keys, status, summary keys (contract order, then others)."""
    seen: list[str] = []
    for r in rows:
        for k in r:
            if k not in seen:
                seen.append(k)
    head = [*INPUT_COLUMNS, *vary_keys, *STATUS_COLUMNS]
    rest = [k for k in seen if k not in head]

    def rank(k: str) -> tuple[int, str]:
        base = k.rsplit("_", 1)[0] if k not in SUMMARY_ORDER else k
        if k in SUMMARY_ORDER:
            return (SUMMARY_ORDER.index(k) * 2, k)
        if base in SUMMARY_ORDER:
            return (SUMMARY_ORDER.index(base) * 2 + 1, k)
        return (len(SUMMARY_ORDER) * 2, k)

    return head + sorted(rest, key=rank)


def write_results(
    rows: Sequence[Mapping[str, Any]], out: Path, vary_keys: Sequence[str] = ()
) -> list[Path]:
    """Write the rows as CSV to `out` (and Parquet beside it if pyarrow imports); the paths."""
    cols = columns(rows, vary_keys)
    out.parent.mkdir(parents=True, exist_ok=True)
    with out.open("w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=cols, restval="")
        w.writeheader()
        for r in rows:
            w.writerow({k: _cell(r.get(k, "")) for k in cols})
    written = [out]
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return written
    table = pa.table({k: [_parquet_cell(r.get(k)) for r in rows] for k in cols})
    pq_path = out.with_suffix(".parquet")
    pq.write_table(table, pq_path)
    written.append(pq_path)
    return written


def _cell(v: Any) -> Any:
    if isinstance(v, float):
        return repr(v)
    return v


def _parquet_cell(v: Any) -> Any:
    return None if v == "" else v


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``sweep`` subcommand."""
    p = subparsers.add_parser(
        "sweep",
        help="run program × planner × variant sweeps locally or on a Dask cluster",
        description=__doc__.split("\n\n", 1)[1],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("programs", nargs="+", metavar="PROGRAM", help="G-code files")
    p.add_argument("--planners", default="tfss", help="comma-separated planner names")
    p.add_argument("--mappers", default="exact", help="comma-separated mapper names")
    add_machine_arg(p)
    add_tool_table_args(p)
    p.add_argument(
        "--vary",
        action="append",
        default=[],
        metavar="KEY=V1,V2,...",
        help="vary a machine key over values (repeatable; the cartesian product is swept)",
    )
    p.add_argument(
        "--link",
        default="virtual",
        help="link for the drives in lockstep, or none (setpoints only)",
    )
    p.add_argument("--workers", type=int, default=None, help="local worker processes")
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="dask.distributed scheduler address (tcp://host:8786), or 'local' for a LocalCluster",
    )
    p.add_argument(
        "--connect-timeout",
        type=float,
        default=10.0,
        metavar="S",
        help="seconds to wait for the dask scheduler (default 10)",
    )
    p.add_argument("--out", required=True, metavar="FILE.csv", help="results table")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    """Run the sweep described by `args`; 0 if every run finished, 1 if any failed."""
    varies = [parse_vary(v) for v in args.vary]
    planners = [s.strip() for s in args.planners.split(",") if s.strip()]
    mappers = [s.strip() for s in args.mappers.split(",") if s.strip()]
    for prog in args.programs:
        if not Path(prog).is_file():
            raise ConfigError("no such program", file=prog)
    cases = build_cases(
        args.programs,
        planners,
        args.machine,
        varies,
        mappers=mappers,
        link=args.link,
        tool_table=args.tool_table,
        tool_table_units=args.tool_table_units,
    )
    console = Console(stderr=True)
    with ExitStack() as stack:
        executor, where = _executor(args, stack)
        progress = stack.enter_context(
            Progress(
                TextColumn("[bold]sweep[/]"),
                BarColumn(),
                MofNCompleteColumn(),
                TimeRemainingColumn(),
                TextColumn("{task.description}"),
                console=console,
                transient=False,
            )
        )
        task = progress.add_task(where, total=len(cases))

        def done(row: dict[str, Any]) -> None:
            progress.update(task, advance=1, description=f"{where}: {row['status']}")

        rows = run_sweep(cases, executor, on_done=done)
    paths = write_results(rows, Path(args.out), [k for k, _ in varies])
    bad = [r for r in rows if r["status"] != "ok"]
    console.print(
        f"{len(rows)} runs, {len(rows) - len(bad)} ok, {len(bad)} failed -> "
        + ", ".join(str(p) for p in paths)
    )
    for r in bad[:10]:
        console.print(f"  {r['program']} {r['planner']} {r['status']}: {r['error']}")
    return 1 if bad else 0


def _executor(args: argparse.Namespace, stack: ExitStack) -> tuple[cf.Executor, str]:
    if not args.scheduler:
        ex = stack.enter_context(cf.ProcessPoolExecutor(max_workers=args.workers))
        return ex, f"{args.workers or os.cpu_count()} local processes"
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError as exc:
        raise ConfigError(
            "--scheduler needs dask distributed: pip install -e '.[cluster]'", key="--scheduler"
        ) from exc
    if args.scheduler == "local":
        cluster = stack.enter_context(
            LocalCluster(n_workers=args.workers or 2, threads_per_worker=1, processes=True)
        )
        client = stack.enter_context(Client(cluster))
    else:
        try:
            client = stack.enter_context(Client(args.scheduler, timeout=args.connect_timeout))
        except (OSError, TimeoutError) as exc:
            raise ConfigError(
                f"cannot reach the dask scheduler at {args.scheduler}: {exc}", key="--scheduler"
            ) from exc
    return client.get_executor(), f"dask {client.scheduler.address}"
