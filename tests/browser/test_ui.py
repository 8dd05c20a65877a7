"""The front-end in a real browser against a live ``photocollage serve``.

One user's path through the product: sign up (the ``admin`` fixture: the first visitor of
the fresh service creates the administrator account; ``page`` keeps that session), create a
library and upload photos through the file input, start a collage, watch at least two
passes appear and the result, open a tile's source photo, change a parameter and rerun, and
see an invalid value refused with its message. Screenshots go to tests/browser/artifacts/.
"""

from __future__ import annotations

import io
import re
import zipfile
from pathlib import Path

import pytest
from PIL import Image

from tests.conftest import synthetic_photo

TIMEOUT = 120_000


def photo_files(folder: Path, count: int) -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for i in range(count):
        path = folder / f"photo{i:02d}.jpg"
        Image.fromarray(synthetic_photo(180, 240, seed=100 + i)).save(path, quality=90)
        paths.append(path)
    broken = folder / "broken.jpg"
    broken.write_bytes(b"this is not a photo")
    archive = folder / "more.zip"
    with zipfile.ZipFile(archive, "w") as zf:
        for i in range(3):
            data = io.BytesIO()
            Image.fromarray(synthetic_photo(180, 240, seed=300 + i)).save(data, "JPEG")
            zf.writestr(f"inside/z{i}.jpg", data.getvalue())
        zf.writestr("../escape.jpg", b"x")
    return [*paths, broken, archive]


@pytest.fixture(scope="module")
def state() -> dict:
    return {}


def test_create_a_library_and_upload_photos(admin, page, screenshot, tmp_path, state) -> None:
    page.goto("/#/libraries")
    # signed in as the administrator who signed up on the fresh service
    assert admin.name in page.locator("pc-account .account-button").inner_text()
    assert page.get_by_label("Workspace").input_value() == "personal"
    page.get_by_label("New library").fill("Browser trip")
    page.get_by_role("button", name="Create").click()
    page.wait_for_url(re.compile(r"#/libraries/[\w-]+$"))
    state["library_url"] = page.url
    files = photo_files(tmp_path / "photos", 12)
    page.locator("#photo-input").set_input_files([str(f) for f in files])
    uploads = page.locator(".upload")
    # predicates are functions: an expression string is eval'd, which the page's CSP refuses
    page.wait_for_function("() => document.querySelectorAll('.upload .upload-status').length "
                           "=== 14 && "
                           "[...document.querySelectorAll('.upload-status')].every("
                           "s => !['waiting', 'uploading'].includes(s.textContent))",
                           timeout=TIMEOUT)
    assert uploads.count() == 14
    rejections = page.locator(".rejections")
    assert "broken.jpg" in rejections.inner_text()
    assert "unsafe path" in rejections.inner_text()
    # the grid fills in as indexing runs: 15 photos, all indexed, with thumbnails
    page.wait_for_function("() => document.querySelectorAll('.thumb.state-indexed img')"
                           ".length === 15",
                           timeout=TIMEOUT)
    assert "15 indexed" in page.locator("#library-summary").inner_text()
    screenshot("library")
    assert page.console_errors == []


def test_make_a_collage_and_watch_its_passes(page, screenshot, tmp_path, state) -> None:
    page.goto(state["library_url"])
    page.get_by_role("link", name="Make a collage").click()
    target = tmp_path / "target.png"
    Image.fromarray(synthetic_photo(300, 400, seed=7)).save(target)
    page.locator("#target-input").set_input_files(str(target))
    # the preview shows once the browser has decoded the file (asynchronous: wait, not check)
    page.locator(".target-preview").wait_for(state="visible", timeout=10_000)
    page.locator("summary", has_text="Advanced parameters").click()
    page.locator("#param-size").fill("384")
    page.locator("#seed-input").fill("5")
    screenshot("new-collage")
    page.get_by_role("button", name="Make the collage").click()
    page.wait_for_url(re.compile(r"#/collages/[\w-]+$"))
    state["collage_url"] = page.url
    progress = page.get_by_role("progressbar", name="Collage progress")
    progress.wait_for(timeout=10_000)
    page.wait_for_function("() => document.querySelectorAll('.pass').length >= 2",
                           timeout=TIMEOUT)
    page.locator(".result").wait_for(state="visible", timeout=TIMEOUT)
    assert progress.get_attribute("aria-valuenow") == "100"
    assert page.locator(".pass").count() >= 2
    # a pass's error map is one toggle away
    first = page.locator(".pass").first
    first.get_by_text("Error map").click()
    assert first.locator("img").get_attribute("src").endswith("/error.png")
    assert page.locator(".metric", has_text="Photos used").is_visible()
    # the discernibility measure arrives after the collage, in plain words
    page.wait_for_function(
        "() => /\\d+%/.test(document.querySelector('[data-metric=\"discernibility\"]')"
        "?.textContent || '')", timeout=TIMEOUT)
    recognisable = page.locator('[data-metric="discernibility"]').inner_text()
    assert "of the picture is in tiles whose photo can be recognised" in recognisable
    screenshot("collage")
    assert page.console_errors == []


def test_open_a_tiles_source_photo(page, screenshot, state) -> None:
    page.goto(state["collage_url"])
    viewer = page.locator("pc-zoom")
    viewer.wait_for(state="visible", timeout=TIMEOUT)
    page.wait_for_timeout(500)  # the label map loads
    box = viewer.bounding_box()
    page.mouse.click(box["x"] + box["width"] * 0.3, box["y"] + box["height"] * 0.4)
    info = page.locator(".tile-info")
    info.get_by_role("link", name="Open the photo").wait_for(timeout=10_000)
    name = info.locator(".tile-name").inner_text()
    assert re.fullmatch(r"(photo\d\d\.jpg|more\.zip/inside/z\d\.jpg)", name), name
    href = info.get_by_role("link", name="Open the photo").get_attribute("href")
    response = page.request.get(href)
    assert response.ok and response.headers["content-type"] == "image/jpeg"
    # keyboard: zoom in, and Enter picks the tile in the middle
    viewer.focus()
    page.keyboard.press("+")
    assert "scale(1.5)" in page.locator(".zoom-stage").get_attribute("style")
    page.keyboard.press("Enter")
    screenshot("tile")
    assert page.console_errors == []


def test_render_for_print_and_save_it(page, screenshot, state) -> None:
    page.goto(state["collage_url"])
    sizes = page.get_by_label("Print size (long side)")
    page.wait_for_function("() => document.querySelectorAll('#print-size option').length > 0")
    options = sizes.locator("option").all_inner_texts()
    assert options == ["384 px", "4000 px", "8000 px", "12000 px", "16000 px"]  # own + set
    assert sizes.input_value() == "8000"
    sizes.select_option("384")  # the plan's own size: quick
    page.get_by_role("button", name="Render for print").click()
    save = page.get_by_role("link", name="Save 384 px PNG")
    save.wait_for(timeout=TIMEOUT)
    assert "384 px print ready" in page.locator(".print [role=status]").inner_text()
    response = page.request.get(save.get_attribute("href"))
    assert response.ok and response.headers["content-type"] == "image/png"
    assert max(Image.open(io.BytesIO(response.body())).size) == 384
    screenshot("print")
    # a finished print is offered again on the next visit, without rendering anything
    page.reload()
    page.get_by_role("link", name="Save 384 px PNG").wait_for(timeout=10_000)
    job_id = state["collage_url"].rsplit("/", 1)[1]
    items = page.request.get(f"/collages/{job_id}/prints").json()["items"]
    assert [(p["size"], p["attempts"]) for p in items] == [(384, 1)]
    assert page.console_errors == []


def test_change_a_parameter_and_rerun(page, screenshot, state) -> None:
    page.goto(state["collage_url"])
    page.get_by_role("link", name="Tweak and rerun").click()
    page.wait_for_url(re.compile(r"#/new\?from="))
    page.locator("summary", has_text="Advanced parameters").click()
    assert page.locator("#param-size").input_value() == "384"  # prefilled from the job
    page.locator("#param-levels").fill("2")
    page.get_by_role("button", name="Rerun with these settings").click()
    page.wait_for_url(re.compile(r"#/collages/[\w-]+$"))
    assert page.url != state["collage_url"]
    page.locator(".result").wait_for(state="visible", timeout=TIMEOUT)
    job_id = page.url.rsplit("/", 1)[1]
    job = page.request.get(f"/collages/{job_id}").json()
    assert job["params"]["levels"] == 2 and job["params"]["size"] == 384
    assert job["seed"] == 5 and job["parent_id"] == state["collage_url"].rsplit("/", 1)[1]
    screenshot("rerun")


def test_an_invalid_value_is_refused_with_its_message(page, screenshot) -> None:
    page.goto("/#/new")
    page.locator(".target-choice").first.click()
    page.locator("summary", has_text="Advanced parameters").click()
    levels = page.locator("#param-levels")
    levels.fill("99")
    error = page.locator("#param-levels-error")
    assert error.is_visible() and "between 1 and" in error.inner_text()
    assert levels.get_attribute("aria-invalid") == "true"
    submit = page.get_by_role("button", name="Make the collage")
    assert submit.is_disabled()
    levels.fill("2.5")
    assert "whole number" in error.inner_text()
    levels.fill("2")
    assert not error.is_visible() and submit.is_enabled()
    screenshot("invalid")


def test_history_lists_the_collages(page, state) -> None:
    page.goto("/#/history")
    cards = page.locator(".history-card")
    cards.first.wait_for()
    assert cards.count() >= 2
    cards.first.locator("a").click()
    page.wait_for_url(re.compile(r"#/collages/"))


def test_every_control_has_a_label(page) -> None:
    for route in ("/#/new", "/#/libraries", "/#/history", "/#/teams", "/#/tokens"):
        page.goto(route)
        page.wait_for_load_state("networkidle")
        unlabelled = page.evaluate("""() => [...document.querySelectorAll('input, select, button')]
            .filter(el => el.type !== 'hidden' && !el.closest('[hidden]'))
            .filter(el => !(el.labels && el.labels.length) && !el.getAttribute('aria-label')
                          && !el.textContent.trim() && !el.getAttribute('aria-labelledby'))
            .map(el => el.outerHTML.slice(0, 80))""")
        assert unlabelled == [], (route, unlabelled)


def test_the_result_page_fits_a_phone(phone_page, screenshot, state) -> None:
    phone_page.goto(state["collage_url"])
    phone_page.locator(".result").wait_for(state="visible", timeout=TIMEOUT)
    overflow = phone_page.evaluate("document.documentElement.scrollWidth - window.innerWidth")
    assert overflow <= 1
    screenshot("phone-collage", phone_page)
    assert phone_page.console_errors == []
