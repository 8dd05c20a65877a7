"""Parameter validation, presets and the JSON schema."""

from __future__ import annotations

import dataclasses
import json

import pytest

from worker.engine.params import PRESETS, Params, json_schema, make_params


def test_defaults_are_the_thesis_values_and_valid() -> None:
    params = Params().validate()
    assert params.levels == 3
    assert params.initial_tiles == 10
    assert params.lloyd_iterations == 7
    assert params.s_roi == 1.5
    assert (params.w_luminance, params.w_chroma, params.w_texture) == (1.0, 0.5, 0.0)
    assert (params.reduction_coarse, params.reduction_fine) == (0.33, 0.06)
    assert params.refine_fraction == 0.25


@pytest.mark.parametrize(
    ("name", "value", "fragment"),
    [
        ("s_roi", 0.5, "'s_roi' = 0.5 is out of range [1.0, 3.0]"),
        ("levels", 9, "'levels' = 9 is out of range [1, 5]"),
        ("levels", 2.5, "'levels' must be a whole number"),
        ("refine_fraction", -0.1, "'refine_fraction'"),
        ("size", "big", "'size' must be a number"),
    ],
)
def test_invalid_values_name_the_parameter_and_range(name, value, fragment) -> None:
    with pytest.raises(ValueError, match="parameter") as info:
        make_params({name: value})
    assert fragment in str(info.value)


def test_unknown_parameter_and_preset_are_refused() -> None:
    with pytest.raises(ValueError, match="unknown parameter 'tiles_per_level'"):
        make_params({"tiles_per_level": 3})
    with pytest.raises(ValueError, match="unknown preset 'fast'"):
        make_params(preset="fast")


def test_strings_from_the_command_line_are_parsed() -> None:
    params = make_params({"s_roi": "2", "levels": "2"})
    assert params.s_roi == 2.0 and isinstance(params.s_roi, float)
    assert params.levels == 2


def test_presets_span_the_accuracy_discernibility_axis() -> None:
    discernible = make_params(preset="discernible")
    accurate = make_params(preset="accurate")
    assert discernible.s_roi < Params().s_roi < accurate.s_roi
    assert discernible.initial_tiles < Params().initial_tiles < accurate.initial_tiles


def test_params_are_frozen() -> None:
    with pytest.raises(dataclasses.FrozenInstanceError):
        Params().s_roi = 2.0  # type: ignore[misc]


def test_json_schema_describes_every_field() -> None:
    schema = json_schema()
    json.dumps(schema)
    names = {f.name for f in dataclasses.fields(Params)}
    assert set(schema["properties"]) == names
    for prop in schema["properties"].values():
        assert prop["minimum"] <= prop["default"] <= prop["maximum"]
        assert prop["description"]
    assert set(schema["x-presets"]) == set(PRESETS)
