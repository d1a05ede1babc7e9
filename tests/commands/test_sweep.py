"""`cnc-emu sweep`: case fan-out, executors (process pool, dask LocalCluster) and the CSV table."""

from __future__ import annotations

import concurrent.futures as cf
import csv
from pathlib import Path

import pytest

from cnc_emu.commands.sweep import (
    SweepCase,
    build_cases,
    columns,
    flatten_summary,
    parse_vary,
    run_sweep,
    write_results,
)
from cnc_emu.errors import ConfigError


def fake_fn(case: SweepCase) -> dict:
    """Deterministic stand-in for run_case: machining time from the overrides."""
    ov = dict(case.overrides)
    if case.planner == "boom":
        raise RuntimeError("worker blew up")
    return {
        "program": case.program,
        "planner": case.planner,
        "mapper": case.mapper,
        "machine": case.machine,
        "link": case.link,
        **ov,
        "status": "ok",
        "error": "",
        "machining_time_s": 1000.0 / ov.get("machine.max_feed", 1.0),
        "max_axis_jerk": [1.0, 2.0, 3.0],
    }


def test_parse_vary() -> None:
    assert parse_vary("axes.*.max_jerk=1e4,5e4") == ("axes.*.max_jerk", (1e4, 5e4))
    for bad in ("machine.max_feed", "=1,2", "machine.max_feed=", "k=1,x", "k=1,inf"):
        with pytest.raises(ConfigError):
            parse_vary(bad)


def test_build_cases_is_a_cartesian_product() -> None:
    cases = build_cases(
        ["a.ngc", "b.ngc"],
        ["tfss", "scd"],
        "default",
        [("machine.max_feed", (100.0, 200.0)), ("axes.*.max_jerk", (1e4, 2e4, 3e4))],
    )
    assert len(cases) == 2 * 2 * 2 * 3
    assert [c.index for c in cases] == list(range(24))
    assert len({(c.program, c.planner, c.overrides) for c in cases}) == 24
    assert cases[0].overrides == (("machine.max_feed", 100.0), ("axes.*.max_jerk", 1e4))
    assert build_cases(["a"], ["tfss"], "default")[0].overrides == ()
    with pytest.raises(ConfigError, match="twice"):
        build_cases(["a"], ["tfss"], "default", [("k", (1.0,)), ("k", (2.0,))])


def test_flatten_summary() -> None:
    flat = flatten_summary(
        {"planner": "tfss", "max_axis_jerk": [1.0, 5.0, 2.0], "frames_lost": 0, "v": {"x": 3}}
    )
    assert flat == {
        "max_axis_jerk": 5.0,
        "max_axis_jerk_x": 1.0,
        "max_axis_jerk_y": 5.0,
        "max_axis_jerk_z": 2.0,
        "frames_lost": 0,
        "v": 3.0,
        "v_x": 3,
    }


def _check_rows(rows: list[dict], cases: list[SweepCase]) -> None:
    assert [r["planner"] for r in rows] == [c.planner for c in cases]  # case order kept
    for r, c in zip(rows, cases):
        assert r["machining_time_s"] == 1000.0 / dict(c.overrides)["machine.max_feed"]


def test_process_pool_sweep() -> None:
    cases = build_cases(["a.ngc"], ["tfss", "scd"], "default", [("machine.max_feed", (50, 100))])
    seen = []
    with cf.ProcessPoolExecutor(2) as ex:
        rows = run_sweep(cases, ex, fn=fake_fn, on_done=seen.append)
    _check_rows(rows, cases)
    assert len(seen) == 4


def test_worker_exception_becomes_error_row() -> None:
    cases = build_cases(["a.ngc"], ["tfss", "boom"], "default", [("machine.max_feed", (50,))])
    with cf.ThreadPoolExecutor(2) as ex:
        rows = run_sweep(cases, ex, fn=fake_fn)
    assert rows[0]["status"] == "ok"
    assert rows[1]["status"] == "error" and "worker blew up" in rows[1]["error"]


def test_dask_local_cluster_sweep() -> None:
    distributed = pytest.importorskip("dask.distributed")
    cases = build_cases(["a.ngc"], ["tfss", "scd"], "default", [("machine.max_feed", (50, 100))])
    with (
        distributed.LocalCluster(
            n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        rows = run_sweep(cases, client.get_executor(), fn=fake_fn)
    _check_rows(rows, cases)


def test_write_results_csv(tmp_path: Path) -> None:
    cases = build_cases(["a.ngc"], ["tfss"], "default", [("machine.max_feed", (50, 100))])
    rows = [fake_fn(c) for c in cases]
    rows[1]["extra_key"] = 7
    out = tmp_path / "sub" / "r.csv"
    paths = write_results(rows, out, ["machine.max_feed"])
    assert paths[0] == out
    with out.open(newline="") as fh:
        got = list(csv.DictReader(fh))
    assert list(got[0])[:9] == [
        "program",
        "planner",
        "mapper",
        "machine",
        "link",
        "machine.max_feed",
        "status",
        "error",
        "wall_time_s",
    ]
    assert float(got[0]["machining_time_s"]) == 20.0
    assert got[0]["extra_key"] == "" and got[1]["extra_key"] == "7"
    assert columns(rows).index("machining_time_s") < columns(rows).index("max_axis_jerk")


PROGRAM = "G21 G90 G17\nG0 X0 Y0 Z5\nG1 Z-1 F300\nG1 X10 Y0 F1200\nG2 X20 Y0 I5 J0\nG1 X0 Y0\nM2\n"


@pytest.fixture
def program(tmp_path: Path) -> Path:
    p = tmp_path / "part.ngc"
    p.write_text(PROGRAM, encoding="utf-8")
    return p


def _check_real(rows: list[dict]) -> None:
    assert all(r["status"] == "ok" for r in rows), [r["error"] for r in rows]
    by = {(r["planner"], r["machine.max_feed"]): r for r in rows}
    for planner in ("tfss", "scd"):
        slow, fast = by[(planner, 5.0)], by[(planner, 15.0)]
        # a lower feed cap must lengthen the run: the override reached the worker
        assert slow["machining_time_s"] > fast["machining_time_s"] * 1.5
        assert slow["max_feed_fluctuation"] < 1e-3


def test_real_runs_on_process_pool(program: Path) -> None:
    cases = build_cases(
        [str(program)], ["tfss", "scd"], "default", [("machine.max_feed", (5.0, 15.0))]
    )
    with cf.ProcessPoolExecutor(2) as ex:
        rows = run_sweep(cases, ex)
    _check_real(rows)


def test_real_runs_on_dask_local_cluster(program: Path) -> None:
    distributed = pytest.importorskip("dask.distributed")
    cases = build_cases(
        [str(program)], ["tfss", "scd"], "default", [("machine.max_feed", (5.0, 15.0))]
    )
    with (
        distributed.LocalCluster(
            n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        rows = run_sweep(cases, client.get_executor())
    _check_real(rows)


def test_cli_sweep(program: Path, tmp_path: Path) -> None:
    from cnc_emu.cli import main

    out = tmp_path / "res.csv"
    argv = ["sweep", str(program), "--planners", "tfss,nope", "--link", "none"]
    argv += ["--vary", "machine.max_feed=5,15", "--workers", "2", "--out", str(out)]
    assert main(argv) == 1  # the unknown planner fails its runs, the others still run
    with out.open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [(r["planner"], r["status"]) for r in rows] == [
        ("tfss", "ok"),
        ("tfss", "ok"),
        ("nope", "error"),
        ("nope", "error"),
    ]
    assert "nope" in rows[2]["error"]
    assert float(rows[0]["machining_time_s"]) > float(rows[1]["machining_time_s"])
    argv[3] = "tfss"
    assert main(argv) == 0


def test_write_results_parquet(tmp_path: Path) -> None:
    pq = pytest.importorskip("pyarrow.parquet")
    cases = build_cases(["a.ngc"], ["tfss", "boom"], "default", [("machine.max_feed", (50, 100))])
    with cf.ThreadPoolExecutor(2) as ex:
        rows = run_sweep(cases, ex, fn=fake_fn)
    for r in rows:  # as run_case does: per-axis lists become KEY + KEY_x/y/z cells
        r.update(flatten_summary({"max_axis_jerk": r.pop("max_axis_jerk", [])}))
    paths = write_results(rows, tmp_path / "r.csv", ["machine.max_feed"])
    assert paths[1] == tmp_path / "r.parquet"
    table = pq.read_table(paths[1]).to_pylist()
    assert [r["status"] for r in table] == ["ok", "ok", "error", "error"]
    assert table[0]["machining_time_s"] == 20.0 and table[2]["machining_time_s"] is None
    assert table[0]["max_axis_jerk_z"] == 3.0


def test_unreachable_scheduler_is_a_clear_error(program: Path, tmp_path: Path, capsys) -> None:
    pytest.importorskip("dask.distributed")
    from cnc_emu.cli import main

    argv = ["sweep", str(program), "--scheduler", "tcp://127.0.0.1:9", "--connect-timeout", "1"]
    assert main([*argv, "--out", str(tmp_path / "r.csv")]) == 2
    assert "cannot reach the dask scheduler" in capsys.readouterr().err
