"""Housekeeping in a real browser (issue 17, point 3): deleting a collage (from its page
and from a history card) and a target, each after a confirmation; a photo is deleted only
once confirmed; finished print renders are listed after a reload; history cards name the
target and library, can be filtered, and follow the workspace, as does the library
picker (which starts on a library with photos); a target dropped on the target card; and
"Make the collage" says why it cannot be pressed. Screenshots go to tests/browser/artifacts/.

The data is made through the API as the signed-in administrator (``page.request``, with
the session's CSRF token); what is checked is what the page shows.
"""

from __future__ import annotations

import io
import json
import re
import time

import pytest
from PIL import Image
from playwright.sync_api import expect

from tests.conftest import synthetic_photo

TIMEOUT = 120_000
#: A small, quick collage: one pass at 256 px.
QUICK = {"size": 256, "levels": 1}


def _jpeg(seed: int, size: tuple[int, int] = (180, 240)) -> bytes:
    data = io.BytesIO()
    Image.fromarray(synthetic_photo(*size, seed=seed)).save(data, "JPEG", quality=90)
    return data.getvalue()


class Api:
    """The signed-in administrator's API calls, through the page's own cookies."""

    def __init__(self, page) -> None:
        self.request = page.request
        self.csrf = page.request.get("/auth/me").json()["csrf_token"]

    def call(self, method: str, path: str, **options):
        response = self.request.fetch(path, method=method,
                                      headers={"X-CSRF-Token": self.csrf}, **options)
        assert response.ok, (method, path, response.status, response.text()[:300])
        return response.json() if response.status != 204 else None

    def library(self, name: str, photos: int, seed: int, team_id: str | None = None) -> str:
        lib = self.call("POST", "/libraries", data={"name": name, "team_id": team_id})["id"]
        for i in range(photos):  # one request a photo: Playwright's multipart has one part a name
            self.call("POST", f"/libraries/{lib}/images", multipart={"files": {
                "name": f"{name.lower().replace(' ', '-')}-{i}.jpg", "mimeType": "image/jpeg",
                "buffer": _jpeg(seed + i)}})
        return lib

    def collage(self, library: str, target_name: str, seed: int) -> dict:
        return self.call("POST", "/collages", multipart={
            "library_id": library, "params": json.dumps(QUICK), "seed": "3",
            "target": {"name": target_name, "mimeType": "image/jpeg",
                       "buffer": _jpeg(seed, (150, 200))}})

    def wait(self, path: str, done, timeout: float = TIMEOUT / 1000):
        deadline = time.monotonic() + timeout
        while True:
            answer = self.call("GET", path)
            if done(answer):
                return answer
            assert time.monotonic() < deadline, (path, answer)
            time.sleep(0.5)


def _finished(api: Api, job: dict) -> dict:
    return api.wait(f"/collages/{job['id']}", lambda j: j["state"] in
                    ("succeeded", "failed", "cancelled"))


_VIEWER_SETTLED = ("() => { const zoom = document.querySelector('pc-deep-zoom');"
                   " return zoom?.dataset.view === 'deep' && zoom.viewer.world.getItemCount()"
                   " === 1 && zoom.viewer.world.getItemAt(0).getFullyLoaded(); }")


@pytest.fixture(scope="module")
def world() -> dict:
    return {}


def test_setup_a_library_and_two_finished_collages(page, world) -> None:
    api = Api(page)
    world["library"] = api.library("Seaside", 6, seed=700)
    api.wait(f"/libraries/{world['library']}", lambda lib: lib["states"]["indexed"] == 6)
    # one after the other: each is followed by its deep-zoom render (the job quota is 4)
    world["first"] = _finished(api, api.collage(world["library"], "lighthouse.jpg", seed=801))
    world["second"] = _finished(api, api.collage(world["library"], "harbour.jpg", seed=802))
    assert world["first"]["state"] == world["second"]["state"] == "succeeded"


def test_history_cards_show_target_library_and_name_and_filter(page, screenshot, world) -> None:
    page.goto("/#/history")
    cards = page.locator(".history-card")
    first = cards.filter(has=page.locator(f'[href="#/collages/{world["first"]["id"]}"]'))
    first.wait_for()
    expect(first.locator(".history-name")).to_have_text("lighthouse.jpg")
    expect(first.locator(".history-library")).to_have_text("Seaside")
    src = first.locator("img.history-target").get_attribute("src")
    assert src == f"/collages/{world['first']['id']}/target"
    page.wait_for_function("() => [...document.querySelectorAll('img.history-target')]"
                           ".every(img => img.complete && img.naturalWidth > 0)")
    # a text filter: the target's name
    page.get_by_label("Search").fill("HARBOUR")
    page.wait_for_function("() => document.querySelector('.history-grid').dataset.ready"
                           "?.includes('q=HARBOUR')")
    expect(cards).to_have_count(1)
    expect(cards.first.locator(".history-name")).to_have_text("harbour.jpg")
    screenshot("history-filtered")
    page.get_by_label("Search").fill("")
    # by library
    page.get_by_label("Library").select_option(label="Seaside")
    page.wait_for_function("() => document.querySelector('.history-grid').dataset.ready"
                           "?.includes('library_id=') && !document.querySelector('.history-grid')"
                           ".dataset.ready.includes('q=')")
    expect(cards).to_have_count(2)
    screenshot("history")
    assert page.console_errors == []


def test_print_renders_are_listed_after_a_reload(page, screenshot, world) -> None:
    api = Api(page)
    job = world["second"]
    render = api.call("POST", f"/collages/{job['id']}/prints", data={"size": 256})
    api.wait(f"/collages/{job['id']}/prints", lambda answer: any(
        p["id"] == render["id"] and p["state"] == "succeeded" for p in answer["items"]))
    page.goto(f"/#/collages/{job['id']}")
    page.get_by_role("link", name="Save 256 px PNG").wait_for(timeout=TIMEOUT)
    page.reload()
    save = page.get_by_role("link", name="Save 256 px PNG")
    save.wait_for(timeout=TIMEOUT)
    assert page.request.get(save.get_attribute("href")).ok
    screenshot("prints-after-reload")


def test_delete_a_collage_from_its_page(page, screenshot, world) -> None:
    job = world["second"]
    page.goto(f"/#/collages/{job['id']}")
    page.locator(".result").wait_for(state="visible", timeout=TIMEOUT)
    # the viewer has every tile of its print-size view (none is asked for after the delete)
    page.wait_for_function(_VIEWER_SETTLED, timeout=TIMEOUT)
    page.get_by_role("button", name="Delete", exact=True).click()
    dialog = page.get_by_role("dialog")
    expect(dialog).to_contain_text("Delete the collage of harbour.jpg?")
    screenshot("delete-collage-confirm")
    dialog.get_by_role("button", name="Cancel").click()
    expect(dialog).to_have_count(0)
    assert page.request.get(f"/collages/{job['id']}").ok  # nothing happened
    page.get_by_role("button", name="Delete", exact=True).click()
    page.get_by_role("dialog").get_by_role("button", name="Delete").click()
    page.wait_for_url(re.compile(r"#/history$"))
    page.locator(".history-card").first.wait_for()
    expect(page.locator(f'[href="#/collages/{job["id"]}"]')).to_have_count(0)
    assert page.request.get(f"/collages/{job['id']}").status == 404
    assert page.console_errors == []


def test_delete_a_collage_from_its_history_card(page, world) -> None:
    api = Api(page)
    job = api.collage(world["library"], "pier.jpg", seed=803)
    _finished(api, job)
    page.goto("/#/history")
    card = page.locator(".history-card", has=page.locator(f'[href="#/collages/{job["id"]}"]'))
    card.wait_for()
    card.get_by_role("button", name="Delete the collage of pier.jpg").click()
    page.get_by_role("dialog").get_by_role("button", name="Delete").click()
    expect(card).to_have_count(0)
    assert page.request.get(f"/collages/{job['id']}").status == 404


def test_delete_a_target_its_collage_keeps_its_copy(page, screenshot, world) -> None:
    api = Api(page)
    job = world["first"]
    page.goto("/#/new")
    item = page.locator(f'.target-item[data-target-id="{job["target_id"]}"]')
    item.wait_for()
    expect(item.locator(".target-name")).to_have_text("lighthouse.jpg")
    item.locator("label").click()
    expect(page.locator(".target-preview")).to_be_visible()
    item.hover()
    item.get_by_role("button", name="Delete the target lighthouse.jpg").click()
    dialog = page.get_by_role("dialog")
    expect(dialog).to_contain_text("keep their own copy")
    screenshot("delete-target-confirm")
    dialog.get_by_role("button", name="Delete").click()
    expect(item).to_have_count(0)
    # the chosen target is gone: the button says what is missing
    reason = page.locator("#submit-reason")
    expect(reason).to_have_text(re.compile(r"^Choose a target first"))
    assert page.get_by_role("button", name="Make the collage").is_disabled()
    assert page.request.get(f"/targets/{job['target_id']}").status == 404
    # the collage still shows it
    after = api.call("GET", f"/collages/{job['id']}")
    assert after["target_id"] is None
    page.goto(f"/#/collages/{job['id']}")
    page.get_by_role("radio", name="Side by side").check()
    target = page.get_by_role("img", name="The target image")
    page.wait_for_function("() => { const img = document.querySelector("
                           "'.side-by-side img'); return img && img.complete "
                           "&& img.naturalWidth > 0; }")
    assert target.get_attribute("src") == f"/collages/{job['id']}/target"
    assert page.console_errors == []


def test_a_photo_is_deleted_only_once_confirmed(page, screenshot, world) -> None:
    page.goto(f"/#/libraries/{world['library']}")
    thumbs = page.locator(".thumb.state-indexed")
    expect(thumbs).to_have_count(6, timeout=TIMEOUT)
    first = thumbs.first
    name = first.locator(".thumb-name").inner_text()
    first.hover()
    first.get_by_role("button", name=f"Remove {name}").click()
    dialog = page.get_by_role("dialog")
    expect(dialog).to_contain_text(f"Delete {name} from Seaside?")
    screenshot("delete-photo-confirm")
    page.keyboard.press("Escape")  # Escape is "no"
    expect(dialog).to_have_count(0)
    expect(thumbs).to_have_count(6)
    first.hover()
    first.get_by_role("button", name=f"Remove {name}").click()
    page.get_by_role("dialog").get_by_role("button", name="Delete").click()
    expect(page.locator(".thumb-name", has_text=name)).to_have_count(0)
    expect(thumbs).to_have_count(5)
    assert page.console_errors == []


def test_drop_a_target_on_the_target_card(page, screenshot) -> None:
    page.goto("/#/new")
    card = page.locator(".target-card")
    card.wait_for()
    # a real DataTransfer with a PNG file, made in the page, dropped on the card
    page.evaluate("""async () => {
        const canvas = document.createElement('canvas');
        canvas.width = 200; canvas.height = 150;
        const ctx = canvas.getContext('2d');
        ctx.fillStyle = '#3a7'; ctx.fillRect(0, 0, 200, 150);
        ctx.fillStyle = '#fc3'; ctx.fillRect(50, 30, 90, 80);
        const blob = await new Promise((resolve) => canvas.toBlob(resolve, 'image/png'));
        const data = new DataTransfer();
        data.items.add(new File([blob], 'dropped-square.png', { type: 'image/png' }));
        const card = document.querySelector('.target-card');
        for (const type of ['dragenter', 'dragover', 'drop']) {
            card.dispatchEvent(new DragEvent(type,
                { dataTransfer: data, bubbles: true, cancelable: true }));
        }
    }""")
    expect(page.locator(".target-file-name")).to_have_text("Chosen: dropped-square.png")
    page.wait_for_function("() => { const img = document.querySelector('.target-preview');"
                           " return !img.hidden && img.complete && img.naturalWidth === 200; }")
    expect(page.locator(".target-card")).not_to_have_class(re.compile(r"\bover\b"))
    expect(page.locator(".target-choice input:checked")).to_have_count(0)
    screenshot("target-dropped")
    assert page.console_errors == []


def test_the_library_picker_starts_on_one_with_photos_and_says_why_not(page, screenshot,
                                                                        world) -> None:
    api = Api(page)
    empty = api.library("Empty for now", 0, seed=0)  # the newest library: no photos
    page.goto("/#/new")
    picker = page.locator("#library-select")
    picker.wait_for()
    assert picker.input_value() != empty
    picked = api.call("GET", f"/libraries/{picker.input_value()}")
    assert picked["states"]["indexed"] >= 2
    page.locator(".target-choice").first.click()
    submit = page.get_by_role("button", name="Make the collage")
    expect(submit).to_be_enabled()
    expect(page.locator("#submit-reason")).to_be_hidden()
    picker.select_option(empty)
    expect(submit).to_be_disabled()
    expect(page.locator("#submit-reason")).to_have_text(
        "The library Empty for now has no photos yet: add some on its page, or choose another.")
    assert submit.get_attribute("aria-describedby") == "submit-reason"
    screenshot("new-collage-disabled-reason")
    api.call("DELETE", f"/libraries/{empty}")


def test_a_team_workspace_shows_only_its_own(page, screenshot, world) -> None:
    api = Api(page)
    team = api.call("POST", "/teams", data={"name": "Lab"})["id"]
    world["team"] = team
    team_library = api.library("Lab bench", 3, seed=900, team_id=team)
    job = api.collage(team_library, "beaker.jpg", seed=901)
    page.goto("/#/history")
    personal_card = page.locator(f'[href="#/collages/{world["first"]["id"]}"]')
    personal_card.wait_for()
    expect(page.locator(f'[href="#/collages/{job["id"]}"]')).to_have_count(0)
    page.get_by_label("Workspace").select_option(team)
    page.locator(f'[href="#/collages/{job["id"]}"]').wait_for()
    expect(personal_card).to_have_count(0)
    expect(page.locator(".lede")).to_contain_text("The collages made in Lab")
    library_options = page.locator("#history-library option").all_inner_texts()
    assert library_options == ["All libraries", "Lab bench"]
    screenshot("history-team")
    # the library picker of a new collage: only the team's libraries
    page.goto("/#/new")
    page.locator("#library-select option").first.wait_for(state="attached")
    options = page.locator("#library-select option").all_inner_texts()
    assert len(options) == 1 and options[0].startswith("Lab bench"), options
    # back to personal: the team's library is not offered
    page.get_by_label("Workspace").select_option("personal")
    page.wait_for_function("() => ![...document.querySelectorAll('#library-select option')]"
                           ".some(o => o.textContent.startsWith('Lab bench'))")
    assert page.console_errors == []


def test_a_viewer_of_the_team_is_not_offered_delete(page, new_page, world) -> None:
    api = Api(page)
    viewer = new_page()
    answer = viewer.request.post("/auth/signup", data={
        "email": "vic.house@example.com", "password": "correct horse battery", "name": "Vic"})
    assert answer.status == 201, answer.text()
    api.call("POST", f"/teams/{world['team']}/invites",
             data={"email": "vic.house@example.com", "role": "viewer"})
    vera = Api(viewer)
    invite = next(i for i in vera.call("GET", "/invites")["items"]
                  if i["team"]["id"] == world["team"])
    vera.call("POST", f"/invites/{invite['id']}/accept")
    viewer.goto("/#/history")
    viewer.get_by_label("Workspace").select_option(world["team"])
    card = viewer.locator(".history-card", has_text="beaker.jpg")
    card.wait_for()
    expect(card.get_by_role("button")).to_have_count(0)
    card.locator("a").click()
    viewer.wait_for_url(re.compile(r"#/collages/"))
    viewer.get_by_role("link", name="Tweak and rerun").wait_for()
    expect(viewer.get_by_role("button", name="Delete", exact=True)).to_be_hidden()
    assert viewer.console_errors == []
