"""The browser's side of the security headers, in Chromium against ``photocollage serve``.

Issue 13, finding 1: a JPEG whose comment holds a script, uploaded as the target
``cat.html``, used to come back as ``text/html`` and run in the viewer's session. Here it
is uploaded through the API, then opened by its URL: the same bytes sent as ``text/html``
(a stand-in for the old answer) run the script, the service's answer does not. The app's
pages, signed out and in, and the API docs raise no Content-Security-Policy violation and
log nothing; /docs and /redoc render with every request kept on our origin.
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import httpx
import pytest

from tests.browser.conftest import Account, Served
from tests.integration.api.conftest import jpeg_bytes
from tests.integration.hostile_files import MARKER, script_jpeg
from tests.integration.workers import wait_for

TIMEOUT = 120_000

# securitypolicyviolation events of each document, kept where the test can read them
RECORD_VIOLATIONS = """
window.__violations = [];
document.addEventListener("securitypolicyviolation", (e) => window.__violations.push(
  `${e.violatedDirective} blocked ${e.blockedURI || "inline"} at ${e.sourceFile}:${e.lineNumber}`));
"""
# a signed-out visitor's page asks /auth/me first: its 401 is the answer "signed out"
SIGNED_OUT = re.compile(r"status of 401 .*/auth/me\)$")


@dataclass
class Hostile:
    """What the module uploads through the API: a hostile target and photo, a collage."""

    base_url: str
    target_url: str
    photo_url: str
    library_id: str
    collage_id: str
    team_id: str


def _api_client(browser: Any, served: Served, admin: Account) -> httpx.Client:
    """An httpx client with an API token the administrator made in their browser session."""
    context = browser.new_context(base_url=served.base_url,
                                  storage_state=str(admin.storage_state))
    try:
        csrf = context.request.get("/auth/me").json()["csrf_token"]
        answer = context.request.post("/tokens", data={"name": "security"},
                                      headers={"X-CSRF-Token": csrf})
        assert answer.ok, answer.text()
        token = answer.json()["token"]
    finally:
        context.close()
    return httpx.Client(base_url=served.base_url, timeout=30,
                        headers={"Authorization": f"Bearer {token}"})


@pytest.fixture(scope="module")
def hostile(browser: Any, served: Served, admin: Account) -> Iterator[Hostile]:
    with _api_client(browser, served, admin) as api:
        team = api.post("/teams", json={"name": "Security team"}).json()
        library = api.post("/libraries", json={"name": "Hostile photos"}).json()
        files = [("files", (f"s{i}.jpg", jpeg_bytes(700 + i), "image/jpeg")) for i in range(6)]
        files.append(("files", ("cat.html", script_jpeg(seed=71), "text/html")))
        upload = api.post(f"/libraries/{library['id']}/images", files=files).json()
        assert upload["accepted"] == 7, upload
        wait_for(lambda: api.get(f"/libraries/{library['id']}").json()["states"]["indexed"]
                 == 7, timeout=120, what="indexing")
        photos = api.get(f"/libraries/{library['id']}/images").json()["items"]
        photo = next(p for p in photos if p["name"] == "cat.html")
        target = api.post("/targets", files={"file": ("cat.html", script_jpeg(size=(192, 256)),
                                                      "text/html")})
        assert target.status_code == 201, target.text
        job = api.post("/collages", json={"library_id": library["id"], "seed": 2,
                                          "target_id": target.json()["id"],
                                          "params": {"size": 256, "levels": 2}})
        assert job.status_code == 202, job.text
        wait_for(lambda: api.get(f"/collages/{job.json()['id']}").json()["state"]
                 == "succeeded", timeout=240, interval=0.5, what="the collage")
        yield Hostile(served.base_url, target.json()["url"], photo["original_url"],
                      library["id"], job.json()["id"], team["id"])


def _console(page: Any) -> list[str]:
    """Every console message of ``page`` from now on (all types), as "type: text (url)"."""
    messages: list[str] = []
    page.on("console", lambda m: messages.append(
        f"{m.type}: {m.text} ({m.location.get('url', '')})"))
    return messages


def _violations(page: Any) -> list[str]:
    return page.evaluate("window.__violations")


def test_the_hostile_target_runs_its_script_only_when_served_as_html(
        page: Any, hostile: Hostile) -> None:
    data = script_jpeg(size=(192, 256))
    # the control: these very bytes answered as text/html (the service before the fix)
    page.route("**/old-service/cat.html", lambda route: route.fulfill(
        status=200, body=data, content_type="text/html"))
    page.goto("/old-service/cat.html")
    assert page.title() == MARKER and page.evaluate("window.xssRan === true")
    page.unroute("**/old-service/cat.html")
    page.evaluate("localStorage.removeItem('xss')")  # what the control wrote

    messages = _console(page)
    for url in (hostile.target_url, hostile.photo_url):
        response = page.goto(url)
        assert response is not None and response.status == 200
        assert response.headers["content-type"] == "image/jpeg"
        assert response.headers["x-content-type-options"] == "nosniff"
        assert "sandbox" in response.headers["content-security-policy"]
        # Chromium shows it as an image, decoded; the script in its comment never ran
        assert page.evaluate("document.contentType") == "image/jpeg"
        assert page.evaluate("document.images.length === 1 && "
                             "document.images[0].naturalWidth > 0")
        assert page.title() != MARKER
        assert page.evaluate("window.xssRan") is None
    page.goto("/#/libraries")
    page.locator("pc-account .account-button").wait_for()
    assert page.evaluate("localStorage.getItem('xss')") is None
    assert [m for m in messages if not m.startswith("debug")] == []


def test_the_app_pages_raise_no_policy_violation_and_log_nothing(
        page: Any, new_page: Any, hostile: Hostile, screenshot: Any) -> None:
    visitor = new_page()
    visitor.add_init_script(RECORD_VIOLATIONS)
    seen = _console(visitor)
    visitor.goto("/#/login")
    visitor.get_by_role("heading", name=re.compile("Log in", re.I)).wait_for()
    assert _violations(visitor) == []
    assert [m for m in seen if not SIGNED_OUT.search(m)] == []

    page.add_init_script(RECORD_VIOLATIONS)
    messages = _console(page)
    steps = [
        ("/#/libraries", "main h1"),
        (f"/#/libraries/{hostile.library_id}", ".thumb.state-indexed img"),
        ("/#/new", "#target-input"),
        # the deep-zoom viewer (OpenSeadragon) once it shows the pyramid's tiles
        (f"/#/collages/{hostile.collage_id}", "pc-deep-zoom[data-view=deep]"),
        ("/#/history", "main h1"),
        (f"/#/teams/{hostile.team_id}", ".progress-fill"),
        ("/#/tokens", "main h1"),
    ]
    for route, ready in steps:
        page.goto(route)
        page.locator(ready).first.wait_for(state="attached", timeout=TIMEOUT)
        page.wait_for_load_state("networkidle")
        if route.startswith("/#/collages/"):
            _compare_view_is_styled(page)
        if route.startswith("/#/teams/"):
            # quota meters are sized through the CSSOM (a style="" attribute is refused);
            # the page renders its meters again when the team's usage arrives, so wait for
            # the meters there, then read them (reading at once raced the re-render in CI)
            page.wait_for_function("""() => {
                const els = [...document.querySelectorAll(".progress-fill")];
                return els.length > 0 && els.every(e => e.style.width.endsWith("%"));
            }""", timeout=TIMEOUT)
            widths = page.eval_on_selector_all(".progress-fill",
                                               "els => els.map(e => e.style.width)")
            assert widths and all(w.endswith("%") for w in widths), widths
        assert _violations(page) == [], route
    screenshot("security-collage-page")
    assert messages == []


def _compare_view_is_styled(page: Any) -> None:
    """The before/after slider's shadow stylesheet (a file now, not an inline <style>)
    applies: its upper image is positioned over the lower one."""
    page.get_by_text("Before / after").click()
    compare = page.locator("pc-compare")
    compare.wait_for(state="visible")
    page.wait_for_function("""() => {
        const img = document.querySelector('pc-compare').shadowRoot.querySelector('img.after');
        return getComputedStyle(img).position === 'absolute' && img.naturalWidth > 0;
    }""", timeout=10_000)


@pytest.mark.parametrize(("path", "rendered"), [
    ("/docs", ".swagger-ui .opblock"),
    ("/redoc", "[data-section-id^='tag/']"),
])
def test_the_api_docs_render_offline_under_the_policy(
        page: Any, served: Served, path: str, rendered: str, screenshot: Any) -> None:
    elsewhere: list[str] = []

    def only_ours(route: Any) -> None:
        if route.request.url.startswith(served.base_url):
            route.continue_()
        else:  # nothing may leave the origin: the docs must work offline
            elsewhere.append(route.request.url)
            route.abort()

    page.context.route("**/*", only_ours)
    page.add_init_script(RECORD_VIOLATIONS)
    messages = _console(page)
    page.goto(path)
    page.locator(rendered).first.wait_for(timeout=30_000)
    page.wait_for_load_state("networkidle")
    assert page.locator(rendered).count() >= 5  # the operations (or tags) of our API
    assert "Photocollage" in page.locator("h1, h2").first.inner_text()
    screenshot(f"docs{path.replace('/', '-')}")
    assert elsewhere == []
    assert _violations(page) == []
    assert messages == []
