"""Parameter validation, presets and the JSON schema."""

from __future__ import annotations

import dataclasses
import json

import pytest

from worker.engine.params import PRESETS, Params, UnknownPresetError, json_schema, make_params


def test_a_preset_overrides_the_defaults_it_names_and_no_others() -> None:
    defaults = Params()
    for name, overrides in PRESETS.items():
        params = make_params(preset=name)
        for f in dataclasses.fields(Params):
            expected = overrides.get(f.name, getattr(defaults, f.name))
            assert getattr(params, f.name) == expected, (name, f.name)
        # the caller's values win over the preset's, the preset's others stay
        changed = make_params({"s_roi": 2.5, "levels": 1}, preset=name)
        assert (changed.s_roi, changed.levels) == (2.5, 1)
        assert changed.refine_fraction == params.refine_fraction


def test_presets_are_held_to_the_ranges(monkeypatch: pytest.MonkeyPatch) -> None:
    for f in dataclasses.fields(Params):
        lo, hi = f.metadata["min"], f.metadata["max"]
        for name, overrides in PRESETS.items():
            assert lo <= overrides.get(f.name, getattr(Params(), f.name)) <= hi, (name, f.name)
    monkeypatch.setitem(PRESETS, "too_wide", {"s_roi": 9.0})
    with pytest.raises(ValueError, match=r"'s_roi' = 9.0 is out of range \[1.0, 3.0\]"):
        make_params(preset="too_wide")
    monkeypatch.setitem(PRESETS, "inverted", {"reduction_coarse": 0.05, "reduction_fine": 0.06})
    with pytest.raises(ValueError, match="'reduction_fine' = 0.06 must not exceed"):
        make_params(preset="inverted")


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


def test_a_params_is_checked_when_it_is_made_so_the_engine_never_holds_an_invalid_one():
    with pytest.raises(ValueError, match=r"'s_roi' = 9.0 is out of range \[1.0, 3.0\]"):
        Params(s_roi=9.0)
    with pytest.raises(ValueError, match=r"'levels' = 0 is out of range"):
        dataclasses.replace(Params(), levels=0)
    with pytest.raises(ValueError, match="'reduction_fine' = 0.06 must not exceed"):
        Params(reduction_coarse=0.05, reduction_fine=0.06)


def test_unknown_parameter_and_preset_are_refused() -> None:
    with pytest.raises(ValueError, match="unknown parameter 'tiles_per_level'") as info:
        make_params({"tiles_per_level": 3})
    assert "initial_tiles" in str(info.value)  # the known names are listed
    with pytest.raises(UnknownPresetError, match="unknown preset 'fast'") as preset:
        make_params(preset="fast")
    assert isinstance(preset.value, ValueError)
    assert str(preset.value).endswith("choose one of " + ", ".join(PRESETS))


def test_strings_from_the_command_line_are_parsed() -> None:
    params = make_params({"s_roi": "2", "levels": "2", "refine_fraction": "0.1",
                          "w_texture": "1e-1"})
    assert params.s_roi == 2.0 and isinstance(params.s_roi, float)
    assert params.levels == 2 and isinstance(params.levels, int)
    assert params.refine_fraction == 0.1 and params.w_texture == 0.1
    assert make_params({"levels": 3}).initial_tiles == 10.0  # ints become floats
    assert isinstance(make_params({"initial_tiles": 12}).initial_tiles, float)
    for value, fragment in [("2.5", "'levels' must be a whole number"),
                            ("true", "'levels' must be a number"),
                            ("two", "'levels' must be a number, got 'two'"),
                            ("9", "'levels' = 9 is out of range [1, 5]")]:
        with pytest.raises(ValueError, match="parameter") as info:
            make_params({"levels": value})
        assert fragment in str(info.value), value


def test_presets_span_the_accuracy_discernibility_axis() -> None:
    discernible = make_params(preset="discernible")
    accurate = make_params(preset="accurate")
    assert discernible.s_roi < Params().s_roi < accurate.s_roi
    assert discernible.initial_tiles < Params().initial_tiles < accurate.initial_tiles


def test_replace_validates_the_copy_and_leaves_the_original() -> None:
    params = make_params(preset="accurate")
    wider = params.replace(s_roi=2.5)
    assert wider.s_roi == 2.5 and params.s_roi == 2.0
    assert wider.replace(s_roi=params.s_roi) == params
    with pytest.raises(ValueError, match=r"'s_roi' = 9.0 is out of range \[1.0, 3.0\]"):
        params.replace(s_roi=9)
    with pytest.raises(ValueError, match="unknown parameter 'colour'"):
        params.replace(colour=1)


def test_json_schema_describes_every_field() -> None:
    schema = json_schema()
    json.dumps(schema)
    names = {f.name for f in dataclasses.fields(Params)}
    assert set(schema["properties"]) == names
    for prop in schema["properties"].values():
        assert prop["minimum"] <= prop["default"] <= prop["maximum"]
        assert prop["description"]
    assert set(schema["x-presets"]) == set(PRESETS)


def test_every_field_has_a_label_and_a_sentence_in_plain_words() -> None:
    """The page shows ``title`` and ``x-help``; the API name (and the thesis's symbols
    in ``description``) stays out of them."""
    properties = json_schema()["properties"]
    labels = [prop["title"] for prop in properties.values()]
    assert len(set(labels)) == len(labels)  # no two alike
    for name, prop in properties.items():
        label, sentence = prop["title"], prop["x-help"]
        assert label[0].isupper() and "_" not in label and len(label) <= 40, (name, label)
        assert name.replace("_", " ").lower() != label.lower(), (name, label)
        assert sentence.endswith(".") and "_" not in sentence, (name, sentence)
        assert sentence.count(". ") == 0, (name, sentence)  # one sentence


def test_planned_tiles_use_the_tilings_counts() -> None:
    from worker.engine.params import planned_tiles, working_shape
    from worker.engine.tiling import tile_counts

    params = make_params({"size": 1024, "refine_fraction": 0.25})
    assert working_shape((480, 640, 3), 1024) == (768, 1024)
    counts = tile_counts((768, 1024), initial_tiles=10.0, growth=5.0, levels=3)
    assert planned_tiles(params, (480, 640)) == counts[0] + counts[1] // 4 + counts[2] // 4
    assert planned_tiles(params.replace(levels=1), (480, 640)) == counts[0]
    with pytest.raises(ValueError, match="target shape"):
        planned_tiles(params, (0, 640))


def test_library_size_problem_names_the_numbers_and_the_ways_out() -> None:
    from worker.engine.params import library_size_problem, planned_tiles

    params = make_params({"size": 1024, "max_uses": 1, "refine_fraction": 0.25})
    tiles = planned_tiles(params, (480, 640))
    assert tiles == 26 + 32 + 162 == 220
    message = library_size_problem(params, (480, 640), 150)
    assert message is not None
    assert message.startswith("max_uses = 1 needs at least 220 photos for 220 tiles; this "
                              "library has 150. Add 70 photos, allow each photo 2 times "
                              "(max_uses = 2), or ask for fewer tiles (initial_tiles at most")
    fewer = float(message.rsplit("at most ", 1)[1].rstrip(").").rstrip())
    assert planned_tiles(params.replace(initial_tiles=fewer), (480, 640)) <= 150
    assert planned_tiles(params.replace(initial_tiles=fewer + 0.5), (480, 640)) > 150
    assert library_size_problem(params, (480, 640), 220) is None
    assert library_size_problem(params.replace(max_uses=2), (480, 640), 110) is None
    assert "needs at least 74 photos" in library_size_problem(params.replace(max_uses=3),
                                                              (480, 640), 70)
    assert library_size_problem(params.replace(max_uses=0), (480, 640), 2) is None


def test_spread_photos_allows_the_fewest_uses_that_cover_the_tiles() -> None:
    from worker.engine.params import use_limit

    spread = make_params({"spread_photos": 1})
    assert use_limit(spread, 20, 24) == 1
    assert use_limit(spread, 25, 24) == 2
    assert use_limit(spread, 100, 24) == 5
    assert use_limit(spread.replace(max_uses=3), 100, 24) == 3
    assert use_limit(make_params({}), 100, 24) == 0
    assert use_limit(make_params({"max_uses": 4}), 10, 24) == 4
    with pytest.raises(ValueError, match="'spread_photos' = 2 is out of range"):
        make_params({"spread_photos": 2})
