"""The shipped sample (worker/sample): part of the product, so checked without ../shared."""

from __future__ import annotations

from PIL import Image

from worker import sample

BUDGET_BYTES = 25_000_000


def test_the_sample_has_a_library_worth_showing_and_two_or_three_targets() -> None:
    assert 100 <= len(sample.photos()) <= 200
    assert 2 <= len(sample.targets()) <= 3
    names = [entry.name for entry in sample.targets()]
    assert names[0].startswith("1-")  # the default is the first
    assert not {e.name for e in sample.photos()} & set(names)


def test_every_shipped_file_decodes_as_a_modest_rgb_jpeg() -> None:
    for entry in sample.photos() + sample.targets():
        with entry.open("rb") as handle, Image.open(handle) as image:
            assert image.format == "JPEG", entry.name
            assert image.mode == "RGB", entry.name
            assert 200 <= max(image.size) <= 800, (entry.name, image.size)
            image.load()  # the whole file decodes, not only its header


def test_every_file_has_a_credit_with_an_allowed_licence_and_no_credit_is_stray() -> None:
    credits = sample.credits()
    shipped = {f"photos/{e.name}" for e in sample.photos()}
    shipped |= {f"targets/{e.name}" for e in sample.targets()}
    assert set(credits) == shipped
    for file, row in credits.items():
        assert row["licence"] in sample.ALLOWED_LICENCES, (file, row["licence"])
        assert row["source"].strip() and row["author"].strip(), file


def test_the_sample_keeps_to_its_size_budget() -> None:
    total = 0
    for entry in sample.photos() + sample.targets():
        with entry.open("rb") as handle:
            total += len(handle.read())
    assert total < BUDGET_BYTES


def test_sample_targets_are_named_for_people() -> None:
    names = [sample.target_name(entry) for entry in sample.targets()]
    assert all(name.startswith(sample.TARGET_PREFIX) for name in names)
    assert names[0] == "Sample: flower"
