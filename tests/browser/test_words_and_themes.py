"""Plain words and the two themes in a real browser (issue 17, points 2 and 6).

Every parameter shows a human label and one sentence, its API name in a tooltip; the help
says the value in force and where it comes from (the default, the preset, changed by you);
the preset slider reads left to right as its heading says, with named stops; a collage with
changed settings says so on its page and in the history; the result's figures use one
vocabulary ("likeness from afar", after or before colour correction). The page follows the
browser's ``prefers-color-scheme`` and the header's switch overrides it (kept in
localStorage); the text is readable in both themes (WCAG contrast measured); screenshots of
the home, job and result pages in both themes go to tests/browser/artifacts/.
"""

from __future__ import annotations

import re

import pytest
from PIL import Image
from playwright.sync_api import expect

from tests.conftest import synthetic_photo

TIMEOUT = 120_000
THEME_KEY = "photocollage.theme"


@pytest.fixture(scope="module")
def state() -> dict:
    return {}


def page_id(state: dict) -> str:
    return state["collage_url"].rsplit("/", 1)[1]


def _open_advanced(page) -> None:
    page.locator("summary", has_text="Advanced parameters").click()
    page.locator("#param-initial_tiles").wait_for()


def test_a_library_to_work_with(page, tmp_path, state) -> None:
    page.goto("/#/libraries")
    page.get_by_label("New library").fill("Words and themes")
    page.get_by_role("button", name="Create").click()
    page.wait_for_url(re.compile(r"#/libraries/[\w-]+$"))
    state["library_id"] = page.url.rsplit("/", 1)[1]
    folder = tmp_path / "photos"
    folder.mkdir()
    files = []
    for i in range(12):
        path = folder / f"w{i:02d}.jpg"
        Image.fromarray(synthetic_photo(180, 240, seed=500 + i)).save(path, quality=90)
        files.append(str(path))
    page.locator("#photo-input").set_input_files(files)
    page.wait_for_function("() => document.querySelectorAll('.thumb.state-indexed img')"
                           ".length === 12", timeout=TIMEOUT)


def test_parameters_have_human_labels_and_the_api_name_in_a_tooltip(page) -> None:
    page.goto("/#/new")
    _open_advanced(page)
    schema = page.request.get("/params/schema").json()
    for name, spec in schema["properties"].items():
        label = page.locator(f'label[for="param-{name}"]')
        text = label.inner_text()
        assert text == spec["title"], (name, text)
        assert "_" not in text and text.lower() != name.replace("_", " "), (name, text)
        assert label.get_attribute("title") == f"{name}: {spec['description']}"
        assert spec["x-help"] in page.locator(f"#param-{name}-help").inner_text()
    shown = page.locator(".advanced").inner_text()
    for raw in ("S Roi", "W Luminance", "Edge Floor", "Minimum weight c of the edge map F"):
        assert raw.lower() not in shown.lower(), raw
    assert page.console_errors == []


def test_the_help_shows_the_value_in_force_and_where_it_comes_from(page) -> None:
    page.goto("/#/new")
    _open_advanced(page)
    tiles = page.locator("#param-initial_tiles")
    source = page.locator("#param-initial_tiles-source")
    field = page.locator('.field[data-param="initial_tiles"]')
    # balanced keeps the default number of tiles, accurate has its own
    expect(source).to_have_text("In force: 10, the default.")
    expect(source).to_have_attribute("data-source", "default")
    page.locator("#preset-slider").fill("2")
    expect(source).to_have_text("In force: 14, from the Accurate preset (default 10).")
    expect(source).to_have_attribute("data-source", "preset")
    assert tiles.get_attribute("placeholder") == "14"
    tiles.fill("12")
    expect(source).to_have_text("In force: 12, changed by you (the Accurate preset's is 14).")
    expect(field).to_have_class(re.compile(r"\bchanged\b"))
    expect(page.locator("summary", has_text="Advanced parameters")).to_contain_text("1 changed")
    # an invalid value leaves the preset's in force, and says what is wrong
    tiles.fill("900")
    expect(source).to_have_attribute("data-source", "preset")
    expect(page.locator("#param-initial_tiles-error")).to_contain_text(
        "Tiles in the first pass must be between 1 and 200")
    tiles.fill("12")
    field.get_by_role("button", name="Tiles in the first pass: back to the preset's value").click()
    expect(tiles).to_have_value("")
    expect(source).to_have_attribute("data-source", "preset")
    assert page.console_errors == []


def test_the_preset_slider_reads_left_to_right_with_named_stops(page) -> None:
    page.goto("/#/new")
    slider = page.get_by_label("Recognisable photos ↔ likeness to the target")
    row = page.locator(".slider-row")
    row.wait_for()
    ends = row.locator(":scope > span").all_inner_texts()
    assert ends == ["Photos", "Likeness"]
    stops = page.locator(".slider-stop")
    assert stops.all_inner_texts() == ["Discernible", "Balanced", "Accurate"]
    # the stops sit left to right under the slider, at its ends and middle
    xs = [stops.nth(i).bounding_box()["x"] for i in range(3)]
    assert xs == sorted(xs)
    expect(page.locator(".slider-stop.current")).to_have_text("Balanced")
    assert slider.get_attribute("aria-valuetext") == "Balanced"
    stops.nth(0).click()
    expect(slider).to_have_attribute("aria-valuetext", "Discernible")
    assert slider.input_value() == "0"
    expect(page.locator(".slider-stop.current")).to_have_text("Discernible")
    expect(page.locator("#preset-text")).to_contain_text("recognise")
    assert page.console_errors == []


def test_changed_settings_are_marked_on_the_job_the_result_and_the_history(
        page, screenshot, tmp_path, state) -> None:
    page.goto(f"/#/new?library={state['library_id']}")
    target = tmp_path / "target.png"
    Image.fromarray(synthetic_photo(300, 400, seed=11)).save(target)
    page.locator("#target-input").set_input_files(str(target))
    page.locator(".target-preview").wait_for(state="visible", timeout=10_000)
    _open_advanced(page)
    page.locator("#param-size").fill("512")
    page.locator("#seed-input").fill("3")
    page.get_by_role("button", name="Make the collage").click()
    page.wait_for_url(re.compile(r"#/collages/[\w-]+$"))
    state["collage_url"] = page.url
    settings = page.locator(".settings-line")
    expect(settings).to_contain_text("Balanced, 1 setting changed")
    expect(settings).to_contain_text("Collage size 512 (preset 1024)")
    # the job page, while it runs (or as far as it got), in both themes
    page.wait_for_function("() => document.querySelectorAll('.pass').length >= 1",
                           timeout=TIMEOUT)
    for scheme in ("light", "dark"):
        page.emulate_media(color_scheme=scheme)
        page.wait_for_function(f"() => document.documentElement.dataset.theme === '{scheme}'")
        screenshot(f"theme-job-{scheme}")
    page.locator(".result").wait_for(state="visible", timeout=TIMEOUT)
    # the figures in one vocabulary: likeness after colour correction, the passes before it
    likeness = page.locator(".metric", has_text="Likeness from afar")
    expect(likeness).to_contain_text(re.compile(r"after colour correction; [\d.]+ dB before it"))
    assert likeness.get_attribute("title").startswith("PSNR")
    expect(page.locator(".pass h3").first).to_contain_text(
        re.compile(r"likeness [\d.]+ dB before colour correction"))
    expect(page.locator(".metric", has_text="Photos used")).to_contain_text(
        re.compile(r"\d+ tiles (from \d+ photos|, each with a photo of its own)"))
    assert "repeat a photo" not in page.locator(".metrics").inner_text()
    page.goto("/#/history")
    card = page.locator(f'.history-card a[href="#/collages/{page_id(state)}"]')
    card.wait_for()
    meta = card.locator(".settings-line")
    expect(meta).to_contain_text("Balanced, 1 setting changed · 512 px")
    assert meta.get_attribute("title") == "Collage size 512 (preset 1024)"
    assert page.console_errors == []


def _theme(page) -> str:
    return page.evaluate("() => document.documentElement.dataset.theme")


def test_the_theme_follows_the_browser_and_the_switch_is_kept(new_page, admin) -> None:
    page = new_page(admin.storage_state, color_scheme="light")
    page.goto("/#/new")
    page.locator("#preset-slider").wait_for()
    assert _theme(page) == "light"
    background = page.evaluate("() => getComputedStyle(document.body).backgroundColor")
    assert _luminance(background) > 0.8, background
    switch = page.get_by_role("switch", name="Light theme")
    expect(switch).to_have_attribute("aria-checked", "true")
    switch.click()
    page.wait_for_function("() => document.documentElement.dataset.theme === 'dark'")
    expect(switch).to_have_attribute("aria-checked", "false")
    assert page.evaluate(f"() => localStorage.getItem('{THEME_KEY}')") == "dark"
    assert _luminance(page.evaluate("() => getComputedStyle(document.body).backgroundColor")) < 0.1
    # kept over a reload, though the browser still asks for light
    page.reload()
    page.locator("#preset-slider").wait_for()
    assert _theme(page) == "dark"
    # back to the browser's own theme: the choice is forgotten, the page follows it again
    page.get_by_role("switch", name="Light theme").click()
    page.wait_for_function("() => document.documentElement.dataset.theme === 'light'")
    assert page.evaluate(f"() => localStorage.getItem('{THEME_KEY}')") is None
    page.emulate_media(color_scheme="dark")
    page.wait_for_function("() => document.documentElement.dataset.theme === 'dark'")
    assert page.console_errors == []


# -- contrast: WCAG 2 relative luminance of the text and of what is behind it --------------

def _channels(css: str) -> list[float]:
    values = [float(v) for v in re.findall(r"[\d.]+", css)]
    return values[:3] + [values[3] if len(values) > 3 else 1.0]


def _luminance(css: str) -> float:
    def linear(c: float) -> float:
        c /= 255
        return c / 12.92 if c <= 0.03928 else ((c + 0.055) / 1.055) ** 2.4
    r, g, b, _ = _channels(css)
    return 0.2126 * linear(r) + 0.7152 * linear(g) + 0.0722 * linear(b)


#: Every visible piece of text on the page: [text, colour, background, large]. The
#: background is the nearest one that is not transparent (a translucent one over an image
#: counts as it is); disabled controls are left out (WCAG exempts them).
_TEXTS = """() => [...document.querySelectorAll('body *')]
    .filter(el => [...el.childNodes].some(n => n.nodeType === 3 && n.textContent.trim()))
    .filter(el => el.getClientRects().length && !el.closest('[hidden], [aria-hidden="true"]')
                  && !el.closest(':disabled') && getComputedStyle(el).visibility !== 'hidden'
                  && !el.closest('.visually-hidden, .skip-link'))
    .map(el => {
        let bg = null;
        for (let node = el; node; node = node.parentElement) {
            const c = getComputedStyle(node).backgroundColor;
            if (!/rgba\\(.*, 0\\)$/.test(c) && c !== 'transparent') { bg = c; break; }
        }
        const style = getComputedStyle(el);
        const size = parseFloat(style.fontSize), bold = Number(style.fontWeight) >= 700;
        return [[...el.childNodes].filter(n => n.nodeType === 3).map(n => n.textContent).join('')
                    .trim().slice(0, 40), style.color,
                bg || getComputedStyle(document.documentElement).backgroundColor,
                size >= 24 || (bold && size >= 18.66)];
    })"""


def _low_contrast(page, where: str) -> list[tuple]:
    """The text on ``page`` under 4.5:1 against its background (3:1 if large)."""
    low = []
    for text, colour, background, large in page.evaluate(_TEXTS):
        lighter, darker = sorted((_luminance(colour), _luminance(background)), reverse=True)
        ratio = (lighter + 0.05) / (darker + 0.05)
        if ratio < (3.0 if large else 4.5):
            low.append((where, text, colour, background, round(ratio, 2)))
    return low


@pytest.mark.parametrize("scheme", ["light", "dark"])
def test_the_text_is_readable_and_the_pages_are_shown_in_both_themes(
        new_page, admin, screenshot, state, scheme) -> None:
    page = new_page(admin.storage_state, color_scheme=scheme)
    page.goto("/#/new")
    page.locator("#preset-slider").wait_for()
    assert _theme(page) == scheme
    low = _low_contrast(page, "home")
    screenshot(f"theme-home-{scheme}", page)
    page.locator("pc-account .account-button").click()
    page.locator("#account-menu").wait_for()
    low += _low_contrast(page, "account menu")
    page.keyboard.press("Escape")
    page.locator("#account-menu").wait_for(state="hidden")
    page.locator("summary", has_text="Advanced parameters").click()
    page.locator("#param-tile_margin").fill("0.2")  # one changed: its marks are read too
    page.locator("#param-levels").fill("9")  # and one refused, with its error
    low += _low_contrast(page, "parameters")
    page.evaluate("() => window.scrollTo(0, 0)")  # the sticky header at the top
    screenshot(f"theme-parameters-{scheme}", page)
    page.goto(state["collage_url"])
    page.locator(".result").wait_for(state="visible", timeout=TIMEOUT)
    page.locator(".pass").first.wait_for()
    page.wait_for_function("() => /\\d+%/.test(document.querySelector("
                           "'[data-metric=\"discernibility\"]')?.textContent || '')",
                           timeout=TIMEOUT)
    low += _low_contrast(page, "result")
    page.evaluate("() => window.scrollTo(0, 0)")
    screenshot(f"theme-result-{scheme}", page)
    for route, ready in (("/#/history", ".history-card"), ("/#/libraries", ".card"),
                         (f"/#/libraries/{state['library_id']}", ".thumb img"),
                         ("/#/teams", "h1"), ("/#/tokens", "h1")):
        page.goto(route)
        page.locator(ready).first.wait_for()
        page.wait_for_load_state("networkidle")
        low += _low_contrast(page, route)
    signed_out = new_page(color_scheme=scheme)
    signed_out.goto("/#/login")
    signed_out.get_by_role("heading", level=1).wait_for()
    assert _theme(signed_out) == scheme
    low += _low_contrast(signed_out, "login")
    assert low == [], low
    assert page.console_errors == []


def test_the_named_stops_and_the_parameters_fit_a_phone(new_page, admin, screenshot) -> None:
    page = new_page(admin.storage_state, phone=True, color_scheme="light")
    page.goto("/#/new")
    page.locator(".slider-stop").first.wait_for()
    page.locator("summary", has_text="Advanced parameters").click()
    page.locator("#param-initial_tiles").fill("12")
    expect(page.locator("#param-initial_tiles-source")).to_have_attribute("data-source",
                                                                         "changed")
    # clientWidth: a mobile browser widens its layout viewport (innerWidth) to what overflows
    assert page.evaluate("() => document.documentElement.scrollWidth"
                         " - document.documentElement.clientWidth") <= 1
    boxes = [page.locator(".slider-stop").nth(i).bounding_box() for i in range(3)]
    for left, right in zip(boxes, boxes[1:], strict=False):
        assert left["x"] + left["width"] <= right["x"], boxes  # no two names overlap
    page.evaluate("() => window.scrollTo(0, 0)")
    screenshot("theme-home-phone-light", page)
    assert page.console_errors == []
