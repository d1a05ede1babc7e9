"""`cnc-emu check SCENARIO.toml... [--junit report.xml]`: run acceptance scenarios.

Each scenario (TOML; schema in scenarios/README.md and the cnc_emu.scenario docstring) runs its
program with every planner × mapper it lists, in lockstep, and checks its expectations. Prints a
table of expected against measured; exit 0 when every expectation of every scenario holds, 1
otherwise, 2 for an invalid scenario file. --junit writes a JUnit XML report (one testsuite per
scenario, one testcase per expectation and case) for CI systems.
"""

from __future__ import annotations

import argparse
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from pathlib import Path

from rich.console import Console
from rich.table import Table

from cnc_emu.commands.common import add_tool_table_args
from cnc_emu.testing import ScenarioResult, run_scenario


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``check`` subcommand."""
    p = subparsers.add_parser(
        "check",
        help="run acceptance scenarios (TOML) and check their expectations",
        description=__doc__.split("\n\n", 1)[1],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("scenarios", nargs="+", metavar="SCENARIO.toml", help="scenario files")
    add_tool_table_args(p)
    p.add_argument("--junit", metavar="FILE.xml", help="write a JUnit XML report")
    p.add_argument("--quiet", action="store_true", help="print only failing rows and the verdict")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    """Run the scenarios named in `args`; 0 if all pass, 1 otherwise."""
    console = Console(highlight=False)
    if not console.is_terminal:
        console.width = 140  # logs and pipes get readable rows, not 80 columns
    results = []
    for path in args.scenarios:
        res = run_scenario(
            Path(path), tool_table=args.tool_table, tool_table_units=args.tool_table_units
        )
        results.append(res)
        if args.quiet and res.passed:
            n = sum(len(c.outcomes) for c in res.cases)
            console.print(f"[green]PASS[/] {res.scenario.name}: {n} checks")
        else:
            console.print(result_table(res, failures_only=args.quiet))
    if args.junit:
        write_junit(results, Path(args.junit))
    passed = sum(r.passed for r in results)
    verdict = "[green]PASS[/]" if passed == len(results) else "[red]FAIL[/]"
    console.print(f"{verdict}: {passed}/{len(results)} scenarios passed")
    return 0 if passed == len(results) else 1


def result_table(res: ScenarioResult, *, failures_only: bool = False) -> Table:
    """A rich table of one scenario: case, check, expected, measured, verdict."""
    sc = res.scenario
    title = f"{sc.name}: {sc.program.name} on {res.machine.name}, link {sc.link}"
    if sc.inject:
        title += f", inject {sc.inject}"
    table = Table(title=title, title_justify="left")
    for col in ("case", "check", "expected", "measured", ""):
        table.add_column(col)
    for c in res.cases:
        case = f"{c.planner}/{c.mapper}"
        if c.error:
            table.add_row(case, "run", "a result", c.error, "[red]ERROR[/]")
        for o in c.outcomes:
            if failures_only and o.passed:
                continue
            mark = "[green]ok[/]" if o.passed else "[red]FAIL[/]"
            check = o.label + (f" [dim]({o.note})[/]" if o.note else "")
            table.add_row(case, check, o.expected, o.measured, mark)
    return table


def junit_tree(results: Sequence[ScenarioResult]) -> ET.ElementTree:
    """JUnit XML: ``<testsuites>``, a ``<testsuite>`` per scenario, a ``<testcase>`` per check."""
    root = ET.Element("testsuites", name="cnc-emu check")
    totals = {"tests": 0, "failures": 0, "errors": 0, "time": 0.0}
    for res in results:
        suite = ET.SubElement(root, "testsuite", name=res.scenario.name)
        counts = {"tests": 0, "failures": 0, "errors": 0}
        suite_time = 0.0
        for c in res.cases:
            classname = f"{res.scenario.name}.{c.planner}.{c.mapper}"
            suite_time += c.wall_time_s
            share = c.wall_time_s / max(1, len(c.outcomes))
            if c.error:
                tc = ET.SubElement(
                    suite, "testcase", classname=classname, name="run", time=f"{c.wall_time_s:.3f}"
                )
                ET.SubElement(tc, "error", message=c.error, type="RunError").text = c.error
                counts["tests"] += 1
                counts["errors"] += 1
            for o in c.outcomes:
                tc = ET.SubElement(
                    suite,
                    "testcase",
                    classname=classname,
                    name=f"{o.label} {o.expected}",
                    time=f"{share:.3f}",
                )
                counts["tests"] += 1
                if not o.passed:
                    msg = f"expected {o.label} {o.expected}, measured {o.measured}"
                    ET.SubElement(tc, "failure", message=msg, type="ExpectationFailed").text = msg
                    counts["failures"] += 1
        for k, v in counts.items():
            suite.set(k, str(v))
            totals[k] += v
        suite.set("time", f"{suite_time:.3f}")
        suite.set("file", res.scenario.source)
        totals["time"] += suite_time
    for k, v in totals.items():
        root.set(k, f"{v:.3f}" if k == "time" else str(v))
    ET.indent(root)
    return ET.ElementTree(root)


def write_junit(results: Sequence[ScenarioResult], path: Path) -> None:
    """Write the JUnit XML report of `results` to `path`."""
    junit_tree(results).write(path, encoding="utf-8", xml_declaration=True)
