"""First use: the fresh service's sample target is preselected, so a first collage is one
click. Runs before test_security.py and test_ui.py (file order), which add targets."""

from __future__ import annotations

from playwright.sync_api import expect


def test_the_sample_target_is_preselected_on_first_use(page, screenshot) -> None:
    targets = page.request.get("/targets").json()["items"]
    assert targets and all(t["name"].startswith("Sample: ") for t in targets)
    page.goto("/#/new")
    chosen = page.locator(".target-choice input:checked")
    expect(chosen).to_have_count(1)
    assert chosen.get_attribute("value") == targets[0]["id"]
    assert page.locator(".target-choice:has(input:checked)").get_attribute("title") == \
        "Sample: flower"
    expect(page.locator(".target-preview")).to_be_visible()
    # which library the picker offers first is not this test's business (newest first; earlier
    # browser tests may have made one), only that one is there
    expect(page.locator("#library-select option", has_text="Sample photos")).to_have_count(1)
    expect(page.get_by_role("button", name="Make the collage")).to_be_enabled()
    screenshot("first-use")
    assert page.console_errors == []
