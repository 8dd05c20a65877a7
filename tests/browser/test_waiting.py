"""While waiting for a collage, and the passes after: the time left, the error map's legend,
a pass enlarged, every pass in one zip.

The job page shows "About N s left" while the job runs: every text the time-left line
showed is recorded by a script Playwright adds before the page's own (a
MutationObserver), so the test waits for the record, whatever the job's speed, and never
times anything.
"""

from __future__ import annotations

import io
import json
import re
import zipfile

import pytest
from PIL import Image

from tests.browser.conftest import ARTIFACTS
from tests.conftest import synthetic_photo
from tests.integration.workers import wait_for

TIMEOUT = 120_000
ETA = r"About \d+ (s|min) left|Almost done"

# every text the time-left line (#job-eta) showed while visible, in window.etaSeen
RECORD_ETA = """
window.etaSeen = [];
new MutationObserver(() => {
  const eta = document.getElementById("job-eta");
  const text = eta && !eta.hidden ? eta.textContent : null;
  if (text && window.etaSeen[window.etaSeen.length - 1] !== text) window.etaSeen.push(text);
}).observe(document, { subtree: true, childList: true, characterData: true, attributes: true });
"""


@pytest.fixture(scope="module")
def state() -> dict:
    return {}


def _jpeg(seed: int, size: tuple[int, int] = (180, 240)) -> bytes:
    data = io.BytesIO()
    Image.fromarray(synthetic_photo(*size, seed=seed)).save(data, "JPEG", quality=90)
    return data.getvalue()


def test_a_library_to_wait_with(page, state) -> None:
    """Made through the API (the pages for it have tests of their own)."""
    csrf = {"X-CSRF-Token": page.request.get("/auth/me").json()["csrf_token"]}
    state["csrf"] = csrf
    library = page.request.post("/libraries", headers=csrf, data={"name": "While waiting"})
    assert library.ok, library.text()
    library_id = library.json()["id"]
    for i in range(14):
        sent = page.request.post(f"/libraries/{library_id}/images", headers=csrf, multipart={
            "files": {"name": f"wait{i:02d}.jpg", "mimeType": "image/jpeg",
                      "buffer": _jpeg(700 + i)}})
        assert sent.ok, sent.text()
    wait_for(lambda: page.request.get(f"/libraries/{library_id}").json()["states"]["indexed"]
             == 14, timeout=TIMEOUT / 1000, what="the library's indexing")
    state["library_id"] = library_id


def test_the_job_page_says_about_how_long_is_left(page, screenshot, state) -> None:
    page.add_init_script(RECORD_ETA)
    started = page.request.post("/collages", headers=state["csrf"], multipart={
        "library_id": state["library_id"], "seed": "3",
        "params": json.dumps({"size": 1536, "levels": 3}),
        "target": {"name": "target.jpg", "mimeType": "image/jpeg",
                   "buffer": _jpeg(17, (600, 800))}})
    assert started.status == 202, started.text()
    # the page replays the job's events from its first, so it may open a moment later
    state["collage_url"] = f"/#/collages/{started.json()['id']}"
    page.goto(state["collage_url"])
    # an estimate was shown while the job ran (recorded as it was shown: not timed)
    page.wait_for_function(
        "() => window.etaSeen.some(t => /^(About \\d+ (s|min) left|Almost done)$/.test(t))",
        timeout=TIMEOUT)
    eta = page.locator("#job-eta")
    if eta.is_visible() and re.fullmatch(ETA, eta.inner_text()):
        screenshot("waiting-job-running")  # for a person to look at; the record is the check
    page.locator(".result").wait_for(state="visible", timeout=TIMEOUT)
    # once finished the line is gone
    page.wait_for_function("() => document.getElementById('job-eta').hidden", timeout=10_000)
    seen = page.evaluate("() => window.etaSeen")
    assert all(re.fullmatch(ETA, t) or t == "Estimating the time left…" for t in seen), seen
    assert page.console_errors == []


def test_the_error_map_has_a_legend(page, screenshot, state) -> None:
    page.goto(state["collage_url"])
    first = page.locator(".pass").first
    first.wait_for(timeout=TIMEOUT)
    legend = first.locator("pc-error-legend")
    assert legend.is_hidden()  # the collage itself needs none
    first.get_by_text("Error map").click()
    legend.wait_for(state="visible")
    text = legend.inner_text()
    assert "Low error" in text and "High error" in text
    assert "next pass redoes the tiles with the most error" in text
    assert legend.get_by_role("img", name=re.compile("Colour scale")).is_visible()
    first.get_by_text("Tiles to refine").click()
    page.wait_for_function("() => /Outlined in orange/.test(document.querySelector('.pass "
                           "pc-error-legend').innerText)")
    assert "tiles the next pass redoes" in legend.inner_text()
    first.get_by_text("Error map").click()
    legend.get_by_text("Low error").wait_for()
    # after the last pass nothing is redone
    last = page.locator(".pass").last
    last.get_by_text("Error map").click()
    last.locator("pc-error-legend").get_by_text("This was the last pass").wait_for()
    screenshot("waiting-error-legend")
    assert page.console_errors == []


def test_a_pass_can_be_enlarged_and_escape_closes_it(page, screenshot, state) -> None:
    page.goto(state["collage_url"])
    page.locator(".result").wait_for(state="visible", timeout=TIMEOUT)
    thumb = page.get_by_role("button", name="Enlarge pass 1")
    thumb.click()
    dialog = page.get_by_role("dialog", name="Enlarged pass")
    dialog.wait_for()
    big = dialog.locator("img.lightbox-image")
    page.wait_for_function("() => document.querySelector('dialog img.lightbox-image')"
                           "?.complete && document.querySelector('dialog img.lightbox-image')"
                           ".naturalWidth > 0")
    assert big.get_attribute("src").endswith("/passes/0/collage.png")
    assert dialog.locator(".lightbox-caption").inner_text() == "Pass 1: collage"
    # larger than the thumbnail it came from
    assert big.bounding_box()["width"] > thumb.bounding_box()["width"] * 1.5
    screenshot("waiting-pass-enlarged")
    dialog.get_by_role("button", name="Next pass").click()
    page.wait_for_function("() => document.querySelector('dialog .lightbox-caption')"
                           ".textContent === 'Pass 2: collage'")
    page.keyboard.press("Escape")
    dialog.wait_for(state="detached")
    # the focus is back on the thumbnail
    page.wait_for_function("() => document.activeElement?.getAttribute('aria-label') === "
                           "'Enlarge pass 1'")
    # the error map enlarged comes with its legend
    page.locator(".pass").first.get_by_text("Error map").click()
    thumb.click()
    dialog.wait_for()
    assert dialog.locator("img.lightbox-image").get_attribute("src").endswith("/error.png")
    dialog.locator("pc-error-legend").get_by_text("High error").wait_for()
    page.keyboard.press("Escape")
    dialog.wait_for(state="detached")
    assert page.console_errors == []


def test_every_pass_downloads_in_one_zip(page, screenshot, state) -> None:
    page.goto(state["collage_url"])
    page.locator(".result").wait_for(state="visible", timeout=TIMEOUT)
    link = page.get_by_role("link", name="Download all passes (zip)")
    with page.expect_download() as info:
        link.click()
    download = info.value
    job_id = state["collage_url"].rsplit("/", 1)[1]
    assert download.suggested_filename == f"collage-{job_id}-passes.zip"
    archive = zipfile.ZipFile(io.BytesIO(open(download.path(), "rb").read()))  # noqa: SIM115
    passes = len(page.request.get(f"/collages/{job_id}").json()["passes"])
    expected = [name for level in range(1, passes + 1)
                for name in (f"pass-{level}.png", f"pass-{level}-error-map.png")]
    assert archive.namelist() == [*expected, "result.png"]
    result = Image.open(io.BytesIO(archive.read("result.png")))
    plan = page.request.get(f"/collages/{job_id}/plan").json()
    assert result.size == (plan["size"][1], plan["size"][0])
    screenshot("waiting-result")
    assert page.console_errors == []


def test_the_legend_and_the_lightbox_in_the_dark_theme(admin, new_page, screenshot,
                                                        state) -> None:
    dark = new_page(storage_state=admin.storage_state, color_scheme="dark")
    dark.goto(state["collage_url"])
    first = dark.locator(".pass").first
    first.wait_for(timeout=TIMEOUT)
    first.get_by_text("Error map").click()
    first.locator("pc-error-legend").get_by_text("High error").wait_for()
    screenshot("waiting-error-legend-dark", dark)
    dark.get_by_role("button", name="Enlarge pass 1").click()
    dark.get_by_role("dialog", name="Enlarged pass").locator("pc-error-legend").get_by_text(
        "High error").wait_for()
    dark.wait_for_function("() => document.querySelector('dialog img.lightbox-image')"
                           "?.complete && document.querySelector('dialog img.lightbox-image')"
                           ".naturalWidth > 0")
    ARTIFACTS.mkdir(parents=True, exist_ok=True)  # the viewport: where the modal is
    dark.screenshot(path=str(ARTIFACTS / "waiting-pass-enlarged-dark.png"))
    assert dark.console_errors == []
