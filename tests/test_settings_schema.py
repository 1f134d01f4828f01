"""The engine's settings table (snowbuild.settings_schema(), SettingsSchema.h) is the one declaration of
every setting; everything else that lists settings is made from it or held equal to it here."""

import importlib.util
import math
import pathlib
import re

import pytest

import snowbuild
from snowbuild import scene

ROOT = pathlib.Path(__file__).resolve().parents[1]


def _addon_table():
    """addon/snow_buildup/settings_table.py (no bpy in it), loaded by path."""
    spec = importlib.util.spec_from_file_location("settings_table", ROOT / "addon/snow_buildup/settings_table.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_bindings_expose_exactly_the_schema():
    names = [row["name"] for row in snowbuild.settings_schema()]
    assert list(snowbuild.BuildupSettings().to_dict()) == names
    for row in snowbuild.settings_schema():
        assert getattr(snowbuild.BuildupSettings(), row["name"]) == row["default"]
        assert row["kind"] in ("float", "int", "choice") and row["doc"]
        if row["kind"] != "choice":
            assert row["min"] <= row["default"] <= row["max"]


def test_scene_format_table_is_the_schema():
    text = (ROOT / "native/snowbuild/SCENE_FORMAT.md").read_text()
    assert scene.settings_table_markdown() in text, "regenerate SCENE_FORMAT.md's table from scene.settings_table_markdown()"


def test_stub_lists_every_setting():
    text = (ROOT / "native/snowbuild/_core.pyi").read_text()
    body = text[text.index("class BuildupSettings:"):]
    body = body[:body.index("    def ")]
    assert tuple(re.findall(r"^    (\w+):", body, re.M)) == scene.buildup_setting_names()


def test_panel_rows_follow_the_schema():
    table = _addon_table()
    rows = {row["name"]: row for row in scene.settings_schema()}
    kinds = {"float": "float", "int": "int", "enum": "choice"}
    for setting in table.SETTINGS:
        row = rows[setting.name]
        assert kinds[setting.kind] == row["kind"], setting.name
        if setting.kind == "enum":
            assert [item[0] for item in setting.items] == list(row["choices"])
            assert setting.default == row["default"]
            continue
        low, high = setting.min, setting.max
        if setting.to_engine:  # the wind direction: radians in Blender, degrees in the engine
            low, high = math.degrees(low), math.degrees(high)
        assert low == pytest.approx(row["min"]), setting.name
        if setting.name == "seed":
            assert high == 2**31 - 1  # a Blender IntProperty's largest value
        else:
            assert high == pytest.approx(row["max"]), setting.name
        if setting.name != "voxel_size":  # the panel's documented first-try default
            assert table.engine_value(setting, setting.from_engine(setting.default) if setting.from_engine
                                      else setting.default) == pytest.approx(row["default"]), setting.name


@pytest.mark.parametrize("key, value", [("terminal_speed", 0.02), ("max_steps", 1), ("wind_tolerance", 0.0),
                                        ("radius", 200.0), ("snowfall", 200.0), ("alpha", 1e-300),
                                        ("seed", 2**63), ("wind_max_iterations", 100000)])
def test_out_of_range_settings_are_refused_before_any_work(key, value):
    """Each was accepted by the scene checks and refused (or, for wind_tolerance, never checked) only
    inside Simulation(), after the scan conversion."""
    row = {r["name"]: r for r in scene.settings_schema()}[key]
    with pytest.raises(ValueError, match=rf"setting '{key}' is .* but must be on {re.escape(row['range'])}"):
        scene.validate_settings({key: value}, "test")
    s = snowbuild.BuildupSettings()
    with pytest.raises(ValueError, match=key):
        setattr(s, key, value)
        s.validate()


def test_engine_refuses_what_the_schema_refuses():
    s = snowbuild.BuildupSettings()
    s.terminal_speed = 0.02
    with pytest.raises(ValueError, match=r"setting 'terminal_speed' is 0\.02 but must be on \[0\.05, 10\] m/s"):
        s.validate()
    with pytest.raises(TypeError, match="setting 'max_steps' must be a whole number"):
        s.max_steps = 1.5
