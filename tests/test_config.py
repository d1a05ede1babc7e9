"""Machine configuration: presets, validation errors that name file and key, overrides."""

import dataclasses

import pytest

from cnc_emu.config import load_machine, machine_from_dict, preset_names, with_overrides
from cnc_emu.errors import ConfigError


def _doc(**machine):
    m = {
        "period": 0.001,
        "chord_tolerance": 0.001,
        "max_feed": 100.0,
        "max_accel": 1000.0,
        "max_jerk": 10000.0,
        "corner_tolerance": 0.01,
        "tracking_error": 0.05,
    }
    m.update(machine)
    ax = {"max_velocity": 100.0, "max_accel": 1000.0, "max_jerk": 1e4, "min": -10.0, "max": 10.0}
    return {"machine": m, "axes": {"x": dict(ax), "y": dict(ax)}}


def test_presets_exist_with_paper_limits():
    assert {"default", "paper-star", "paper-fan"} <= set(preset_names())
    star = load_machine("paper-star")
    assert (star.max_feed, star.chord_tolerance, star.max_accel, star.max_jerk, star.period) == (
        500.0,
        0.0001,
        2500.0,
        50000.0,
        0.001,
    )
    assert star.axes["x"].max_accel == 2500.0
    fan = load_machine("paper-fan")
    assert (fan.max_accel, fan.max_jerk, fan.chord_tolerance) == (800.0, 1000.0, 0.001)
    assert load_machine("default").axis_names == ("x", "y", "z")


def test_file_path(tmp_path):
    p = tmp_path / "m.toml"
    p.write_text(
        "[machine]\nperiod=0.002\nchord_tolerance=0.001\nmax_feed=50\nmax_accel=500\n"
        "max_jerk=5000\ncorner_tolerance=0.02\ntracking_error=0.05\n"
        "[axes.x]\nmax_velocity=50\nmax_accel=500\nmax_jerk=5000\nmin=0\nmax=100\n"
    )
    m = load_machine(p)
    assert m.period == 0.002 and m.axis_names == ("x",)
    assert m.axis_array("max_velocity")[1] == float("inf")


@pytest.mark.parametrize(
    "mutate, key",
    [
        (lambda d: d["machine"].update(bogus=1), "machine.bogus"),
        (lambda d: d["machine"].pop("max_jerk"), "machine.max_jerk"),
        (lambda d: d["machine"].update(max_feed=0), "machine.max_feed"),
        (lambda d: d["machine"].update(max_accel=-5), "machine.max_accel"),
        (lambda d: d["machine"].update(period=0.5), "machine.period"),
        (lambda d: d["axes"]["x"].update(min=20), "axes.x.min"),
        (lambda d: d["axes"]["y"].pop("max"), "axes.y.max"),
        (lambda d: d["axes"].update(q={}), "axes.q"),
        (lambda d: d.update(drives={"kp": -1}), "drives.kp"),
        (lambda d: d.update(drives={"nope": 1}), "drives.nope"),
        (lambda d: d["machine"].update(max_feed="fast"), "machine.max_feed"),
    ],
)
def test_validation_names_key_and_file(mutate, key):
    d = _doc()
    mutate(d)
    with pytest.raises(ConfigError) as err:
        machine_from_dict(d, file="my.toml")
    assert err.value.key == key
    assert str(err.value).startswith("my.toml: ")


def test_unknown_preset_or_missing_file():
    with pytest.raises(ConfigError, match="no such machine file or preset"):
        load_machine("no-such-machine")


def test_overrides():
    m = load_machine("paper-star")
    m2 = with_overrides(m, {"machine.max_feed": 100, "axes.*.max_jerk": 1234.0})
    assert m2.max_feed == 100 and all(a.max_jerk == 1234.0 for a in m2.axes.values())
    assert m.max_feed == 500  # frozen original untouched
    with pytest.raises(ConfigError):
        with_overrides(m, {"machine.nope": 1})
    with pytest.raises(ConfigError):
        with_overrides(m, {"machine.max_feed": -1})


def test_planning_jerk_mode_table():
    from cnc_emu.config import load_machine, machine_from_dict, machine_to_dict, with_overrides

    m = load_machine("paper-fan")
    assert m.planning.jerk == "axis"  # the default
    data = machine_to_dict(m)
    data["planning"] = {"jerk": "tangential"}
    assert machine_from_dict(data).planning.jerk == "tangential"
    assert with_overrides(m, {"planning.jerk": "tangential"}).planning.jerk == "tangential"
    data["planning"] = {"jerk": "both"}
    with pytest.raises(ConfigError, match="planning.jerk"):
        machine_from_dict(data, file="m.toml")
    data["planning"] = {"jerks": "axis"}
    with pytest.raises(ConfigError, match="planning.jerks"):
        machine_from_dict(data, file="m.toml")


def test_axis_drive_tables_parse_validate_and_round_trip():
    from cnc_emu.config import AxisDriveConfig, machine_to_dict

    d = _doc()
    d["axes"]["x"]["drive"] = {"table_mass": 120.0, "resonance_hz": 80.0}
    m = machine_from_dict(d, file="my.toml")
    assert m.axes["x"].drive.table_mass == 120.0 and m.axes["x"].drive.resonance_hz == 80.0
    assert m.axes["y"].drive == AxisDriveConfig()
    assert machine_from_dict(machine_to_dict(m)) == dataclasses.replace(m, source="<memory>")
    for table, key in (
        ({"bogus": 1}, "axes.x.drive.bogus"),
        ({"table_mass": 0}, "axes.x.drive.table_mass"),
        ({"coulomb_friction": -1}, "axes.x.drive.coulomb_friction"),
        ({"current_bandwidth_hz": 5000}, "axes.x.drive.current_bandwidth_hz"),
        ("fast", "axes.x.drive"),
    ):
        d["axes"]["x"]["drive"] = table
        with pytest.raises(ConfigError) as err:
            machine_from_dict(d, file="my.toml")
        assert err.value.key == key
    d["axes"]["x"].pop("drive")
    d["drives"] = {"mass": 50}
    with pytest.raises(ConfigError, match=r"per axis now") as err:
        machine_from_dict(d, file="my.toml")
    assert err.value.key == "drives.mass"


def test_drive_overrides_per_axis_and_for_all():
    from cnc_emu.config import with_overrides

    m = with_overrides(load_machine("default"), {"axes.*.drive.position_gain": 30.0})
    assert {a.drive.position_gain for a in m.axes.values()} == {30.0}
    m = with_overrides(m, {"axes.y.drive.table_mass": 90.0})
    assert m.axes["y"].drive.table_mass == 90.0 and m.axes["x"].drive.table_mass == 60.0
