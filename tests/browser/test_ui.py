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

import numpy as np
import pytest
from PIL import Image
from playwright.sync_api import expect

from tests.browser.conftest import ZOOM_SIZE
from tests.conftest import synthetic_photo

TIMEOUT = 120_000
PHOTO_NAME = r"(photo\d\d\.jpg|more\.zip/inside/z\d\.jpg)"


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
    # the summary is the library's counts, read just before the grid: it may say one
    # refresh (1.5 s) longer that photos are waiting
    expect(page.locator("#library-summary")).to_contain_text("15 indexed", timeout=TIMEOUT)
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


_VIEWER_READY = ("() => document.querySelector('pc-deep-zoom')?.viewer?.world.getItemCount() > 0"
                 " && document.querySelector('pc-deep-zoom').viewer.world.getItemAt(0)"
                 ".getFullyLoaded()")


def test_open_a_tiles_source_photo(page, screenshot, state) -> None:
    page.goto(state["collage_url"])
    viewer = page.locator("pc-deep-zoom")
    viewer.wait_for(state="visible", timeout=TIMEOUT)
    page.wait_for_function(_VIEWER_READY, timeout=TIMEOUT)
    page.wait_for_timeout(500)  # the label map loads
    box = viewer.bounding_box()
    page.mouse.click(box["x"] + box["width"] * 0.3, box["y"] + box["height"] * 0.4)
    info = page.locator(".tile-info")
    info.get_by_role("link", name="Open the photo").wait_for(timeout=10_000)
    name = info.locator(".tile-name").inner_text()
    assert re.fullmatch(PHOTO_NAME, name), name
    href = info.get_by_role("link", name="Open the photo").get_attribute("href")
    response = page.request.get(href)
    assert response.ok and response.headers["content-type"] == "image/jpeg"
    # keyboard: + zooms in (OpenSeadragon's own keys), Enter picks the tile in the middle
    zoom = "() => document.querySelector('pc-deep-zoom').viewer.viewport.getZoom(true)"
    before = page.evaluate(zoom)
    page.locator(".openseadragon-canvas").focus()
    page.keyboard.press("+")
    page.wait_for_function(f"() => ({zoom})() > {before} * 1.05")
    page.keyboard.press("Enter")
    screenshot("tile")
    # full screen holds the viewer with its buttons; the same button leaves it
    full = viewer.get_by_role("button", name="Full screen")
    full.click()
    page.wait_for_function("() => document.fullscreenElement?.localName === 'pc-deep-zoom'")
    full.click()
    page.wait_for_function("() => document.fullscreenElement === null")
    assert page.console_errors == []


def _png_array(response) -> np.ndarray:
    return np.asarray(Image.open(io.BytesIO(response.body())).convert("RGB")).astype(int)


def test_the_deep_zoom_view_shows_the_print_up_close(page, screenshot, state) -> None:
    """The pyramid made after the collage replaces the working image in the viewer; at its
    deepest level, shown 1:1, the screen is the print render pixel for pixel (within JPEG
    error), and hovering there names the photo of the tile under the pointer."""
    page.goto(state["collage_url"])
    page.wait_for_function("() => document.querySelector('pc-deep-zoom')?.dataset.view "
                           "=== 'deep'", timeout=TIMEOUT)
    # the pyramid is all the view holds (the working image is gone, even if it opened late)
    page.wait_for_timeout(500)
    assert page.evaluate("() => document.querySelector('pc-deep-zoom').viewer.world"
                         ".getItemCount()") == 1
    assert "Print-size view: 1536 px" in page.locator(".zoom-note").inner_text()
    job_id = state["collage_url"].rsplit("/", 1)[1]
    # the print render of the pyramid's size, as a PNG: 5.12 in at 300 dpi = 1536 px
    page.get_by_label("Size in").select_option("in")
    page.get_by_label("Long side (length)").fill("5.12")
    page.get_by_label("Resolution").select_option("300")
    # before rendering: whether that size enlarges a photo more than 2x (the server's limit)
    sharp = page.request.get(f"/collages/{job_id}/prints").json()["sharp_size"]
    word = "some photos are enlarged more than 2×" if sharp < ZOOM_SIZE else "every photo"
    expect(page.locator("pc-prints .sharpness")).to_contain_text(f"At {ZOOM_SIZE} px {word}")
    page.get_by_role("button", name="Render for print").click()
    save = page.get_by_role("link", name="Save 1536 px PNG, 300 dpi")
    save.wait_for(timeout=TIMEOUT)
    render = _png_array(page.request.get(save.get_attribute("href")))
    assert max(render.shape[:2]) == ZOOM_SIZE
    # the deepest level, one print pixel per screen pixel, the view's corner at (x, y)
    x, y = 700, 300
    shown = page.evaluate("""([x, y]) => {
        const viewer = document.querySelector('pc-deep-zoom').viewer;
        const item = viewer.world.getItemAt(0), viewport = viewer.viewport;
        viewport.zoomTo(item.imageToViewportZoom(1), null, true);
        const size = viewport.getContainerSize();
        viewport.panTo(item.imageToViewportCoordinates(x + size.x / 2, y + size.y / 2), true);
        return [size.x, size.y, item.source.maxLevel];
    }""", [x, y])
    width, height, deepest = shown
    page.wait_for_function(f"""() => {{
        const item = document.querySelector('pc-deep-zoom').viewer.world.getItemAt(0);
        return item.getFullyLoaded() && item.lastDrawn.length > 0
            && item.lastDrawn.every(t => t.level === {deepest});
    }}""", timeout=TIMEOUT)
    page.wait_for_timeout(300)  # the last draw reaches the screen
    stage = page.locator(".deep-zoom-stage")
    shot = np.asarray(Image.open(io.BytesIO(stage.screenshot())).convert("RGB")).astype(int)
    assert shot.shape[0] >= height - 1 and shot.shape[1] >= width - 1  # the whole view
    size = 240  # the top-left corner: clear of the zoom buttons
    error = np.abs(shot[:size, :size] - render[y:y + size, x:x + size]).mean()
    off = np.abs(shot[:size, :size] - render[y:y + size, x + 1:x + 1 + size]).mean()
    print(f"deep-zoom screen vs the print: mean abs error {error:.2f} (1 px off: {off:.2f})")
    assert error < 4.0 and off > 1.5 * error
    screenshot("deep-zoom")
    # hovering names the photo of the tile under the pointer, read from the label map
    plan = page.request.get(f"/collages/{job_id}/plan").json()
    labels = _png_array(page.request.get(f"/collages/{job_id}/labels.png"))
    box = stage.bounding_box()
    page.mouse.move(box["x"] + 100, box["y"] + 120)
    factor = ZOOM_SIZE / max(plan["size"])
    tile = labels[int((y + 120) / factor), int((x + 100) / factor)]
    expected = plan["tiles"][tile[0] + 256 * tile[1]]["photo"]["name"]
    info = page.locator(".tile-info .tile-name")
    info.wait_for(timeout=10_000)
    expect(info).to_have_text(expected)
    assert re.fullmatch(PHOTO_NAME, expected)
    # and outlines it, on a layer that follows the zoom: 1:1 here, the print's width
    path = page.locator(".tile-outline path")
    expect(path).to_have_attribute("d", re.compile(r"^M\d"))
    layer = page.locator(".tile-outline").bounding_box()
    assert abs(layer["width"] - ZOOM_SIZE) < 2, layer
    # before/after at this zoom: the target left of the split, the print right of it
    page.mouse.move(box["x"] + 5, box["y"] + box["height"] - 5)  # clear the outline
    page.get_by_label("Before and after: move right").fill("50")
    page.wait_for_function("""() => {
        const world = document.querySelector('pc-deep-zoom').viewer.world;
        return world.getItemCount() === 2 && world.getItemAt(0).getFullyLoaded()
            && world.getItemAt(1).getClip() !== null;
    }""", timeout=30_000)
    page.wait_for_timeout(300)  # the last draw reaches the screen
    split = ZOOM_SIZE // 2 - x  # the image's middle, on the screen
    both = np.asarray(Image.open(io.BytesIO(stage.screenshot())).convert("RGB")).astype(int)
    right = np.abs(both[:size, split + 4:split + 4 + size]
                   - render[y:y + size, x + split + 4:x + split + 4 + size]).mean()
    left = np.abs(both[:size, :split - 4] - render[y:y + size, x:x + split - 4]).mean()
    print(f"before/after: print side {right:.2f}, target side {left:.2f}")
    assert right < 4.0 and left > 2 * right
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
    assert "384 px PNG print ready" in page.locator(".print [role=status]").inner_text()
    response = page.request.get(save.get_attribute("href"))
    assert response.ok and response.headers["content-type"] == "image/png"
    assert max(Image.open(io.BytesIO(response.body())).size) == 384
    screenshot("print")
    # a finished print is offered again on the next visit, without rendering anything
    page.reload()
    page.get_by_role("link", name="Save 384 px PNG").wait_for(timeout=10_000)
    job_id = state["collage_url"].rsplit("/", 1)[1]
    items = page.request.get(f"/collages/{job_id}/prints").json()["items"]
    assert [(p["format"], p["attempts"]) for p in items if p["size"] == 384] == [("png", 1)]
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
    # the page says the settings differ from the preset, and which
    expect(page.locator(".settings-line")).to_have_text(
        "Balanced, 2 settings changed: Collage size 384 (preset 1024), Passes 2 (preset 3)")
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


def test_a_refusal_from_the_server_is_shown_at_the_parameter_it_names(page) -> None:
    page.goto("/#/new")
    page.locator(".target-choice").first.click()
    advanced = page.locator("details.advanced")
    advanced.locator("summary").click()
    # in its own range, but above reduction_coarse (0.33): only the server checks the pair
    fine = page.locator("#param-reduction_fine")
    fine.fill("0.5")
    advanced.locator("summary").click()  # closed again: the refusal opens it
    submit = page.get_by_role("button", name="Make the collage")
    submit.click()
    error = page.locator("#param-reduction_fine-error")
    expect(error).to_contain_text("must not exceed 'reduction_coarse'")
    expect(advanced).to_have_attribute("open", "")
    expect(fine).to_be_focused()
    assert fine.get_attribute("aria-invalid") == "true"
    expect(page.locator(".form-error")).to_contain_text("must not exceed")
    expect(submit).to_be_enabled()
    assert [e for e in page.console_errors if "status of 422" not in e] == []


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
    # clientWidth: a mobile layout viewport (innerWidth) widens to what overflows
    overflow = phone_page.evaluate("document.documentElement.scrollWidth"
                                   " - document.documentElement.clientWidth")
    assert overflow <= 1
    # touch: a tap on the deep-zoom viewer names the tile's photo
    phone_page.wait_for_function(_VIEWER_READY, timeout=TIMEOUT)
    phone_page.wait_for_timeout(500)  # the label map loads
    viewer = phone_page.locator("pc-deep-zoom")
    box = viewer.bounding_box()
    viewer.tap(position={"x": box["width"] * 0.3, "y": box["height"] * 0.4})
    name = phone_page.locator(".tile-info .tile-name")
    name.wait_for(timeout=10_000)
    assert re.fullmatch(PHOTO_NAME, name.inner_text())
    screenshot("phone-collage", phone_page)
    assert phone_page.console_errors == []
