"""Print specs: a pixel size or a physical length at a DPI, a format and its options."""

from __future__ import annotations

import pytest

from backend.services.errors import InvalidInput
from backend.services.prints import PrintSpec, make_spec, physical_size


@pytest.mark.parametrize(("length", "unit", "dpi", "pixels"), [
    (2.54, "cm", 300, 300), (1, "in", 150, 150), (50, "cm", 300, 5906), (20, "in", 300, 6000)])
def test_a_physical_size_is_its_length_in_inches_times_the_dpi(length, unit, dpi, pixels):
    assert physical_size(length, unit, dpi) == pixels


@pytest.mark.parametrize(("length", "unit", "dpi"), [(10, "mm", 300), (10, "cm", 72),
                                                    (0, "cm", 300), (-1, "in", 150)])
def test_a_physical_size_needs_cm_or_inches_at_150_or_300_dpi(length, unit, dpi):
    with pytest.raises(InvalidInput) as caught:
        physical_size(length, unit, dpi)
    assert caught.value.details == {"parameter": "length"}


def test_a_spec_keeps_the_dpi_and_a_jpeg_its_quality():
    assert make_spec(size=8000) == PrintSpec(8000, "png", 0, 0)
    assert make_spec(size=8000, format="jpeg") == PrintSpec(8000, "jpeg", 0, 90)
    assert make_spec(size=4000, format="tiff", dpi=150) == PrintSpec(4000, "tiff", 150, 0)
    spec = make_spec(length=10, unit="in", dpi=300, format="jpeg", quality=75)
    assert spec == PrintSpec(3000, "jpeg", 300, 75, physical=True)


@pytest.mark.parametrize(("kwargs", "parameter"), [
    ({}, "size"),
    ({"size": 8000, "length": 10, "dpi": 300}, "size"),
    ({"size": 8000, "quality": 80}, "quality"),
    ({"size": 8000, "dpi": 96}, "dpi"),
    ({"size": 8000, "format": "gif"}, "format"),
    ({"size": 8000, "format": "dzi", "dpi": 300}, "format"),
    ({"length": 10, "unit": "cm"}, "length"),  # a length needs its dpi
])
def test_a_wrong_combination_is_refused_naming_the_parameter(kwargs, parameter):
    with pytest.raises(InvalidInput) as caught:
        make_spec(**kwargs)
    assert caught.value.details["parameter"] == parameter
