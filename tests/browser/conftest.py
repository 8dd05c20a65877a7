"""Browser tests: Debian's Chromium driven by Playwright against ``photocollage serve``.

Chromium is the system one (``apt-get install chromium chromium-driver``; ``make
browser-deps`` does it, and ``make test`` runs that under ``CI=true``), never
Playwright's own download. ``PHOTOCOLLAGE_TEST_CHROMIUM`` (default
``/usr/bin/chromium``) names the executable. Where it or the ``playwright``
package is missing the browser tests are skipped with the reason, except under
``CI=true``, where that is a failure. Every test here carries the ``browser``
marker: ``pytest -m "not browser"`` leaves them out.

Fixtures: ``served`` (the service in a subprocess, once per session), ``browser``,
``admin`` (once per session: the first visitor of the fresh service signs up through the
sign-up page and becomes the administrator; their logged-in ``storage_state`` is kept),
``page`` (desktop, 1280x860) and ``phone_page`` (390x844, touch), both signed in as the
administrator, with ``base_url`` set and the console errors collected in
``.console_errors``; ``new_page(storage_state=None, phone=False)`` opens more pages in
contexts of their own (signed out unless given a storage state); a failing test leaves
``artifacts/<test>-failure.png``; ``screenshot(name)`` saves ``artifacts/<name>.png``.

The pages run under the app's Content-Security-Policy (no ``'unsafe-eval'``): give
``wait_for_function`` a function (``"() => ..."``), never an expression string, which
Playwright polls with ``eval`` and the policy refuses (``evaluate`` takes either).
"""

from __future__ import annotations

import contextlib
import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import httpx
import pytest

from tests.integration.workers import free_port, start_serve

#: Long side of the deep-zoom pyramid ``serve`` makes after each collage here.
ZOOM_SIZE = 1536

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent.parent
ARTIFACTS = HERE / "artifacts"
CHROMIUM = os.environ.get("PHOTOCOLLAGE_TEST_CHROMIUM", "/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
    "--disable-quic", "--no-first-run", "--disable-component-update", "--disable-sync",
]
DESKTOP = {"width": 1280, "height": 860}
PHONE = {"width": 390, "height": 844}


# -- the marker and the outcome of each test (for the failure screenshot) ----------------

@pytest.hookimpl(tryfirst=True)  # before -m deselects
def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        if HERE in item.path.parents:
            item.add_marker(pytest.mark.browser)


_OUTCOME = pytest.StashKey[dict[str, pytest.TestReport]]()


@pytest.hookimpl(wrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo) -> Any:
    report = yield
    item.stash.setdefault(_OUTCOME, {})[report.when] = report
    return report


def _failed(request: pytest.FixtureRequest) -> bool:
    reports = request.node.stash.get(_OUTCOME, {})
    return any(r.failed for r in reports.values())


def _file_name(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("_")


# -- availability: skip locally, fail under CI=true ---------------------------------------

def _unavailable(reason: str) -> None:
    if os.environ.get("CI", "").lower() == "true":
        pytest.fail(f"{reason}; under CI=true the browser tests must run", pytrace=False)
    pytest.skip(reason)


@pytest.fixture(scope="session")
def chromium_path() -> str:
    path = Path(CHROMIUM)
    if not (path.is_file() and os.access(path, os.X_OK)):
        _unavailable(f"Chromium not found at {CHROMIUM} (PHOTOCOLLAGE_TEST_CHROMIUM); "
                     "install it with `make browser-deps` "
                     "(apt-get install chromium chromium-driver)")
    return str(path)


# -- the service --------------------------------------------------------------------------

@dataclass
class Served:
    base_url: str
    data_dir: Path
    log_path: Path
    process: subprocess.Popen


@pytest.fixture(scope="session")
def served(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Served]:
    """``photocollage serve`` on a fresh data folder and a free port."""
    tmp = tmp_path_factory.mktemp("browser-serve")
    port = free_port()
    log_path = tmp / "serve.log"
    # a collage's deep-zoom pyramid at 4x the tests' 384 px collages (8000 px by default)
    process = start_serve(tmp / "data", port, log_path, job_lease_seconds="4",
                          zoom_size=str(ZOOM_SIZE))
    served = Served(f"http://127.0.0.1:{port}", tmp / "data", log_path, process)
    try:
        deadline = time.monotonic() + 90
        with httpx.Client(base_url=served.base_url, timeout=5) as http:
            while True:
                if process.poll() is not None:
                    raise RuntimeError(f"photocollage serve exited ({process.returncode}): "
                                       f"{log_path.read_text()[-3000:]}")
                try:
                    if http.get("/health").status_code == 200:
                        break
                except httpx.TransportError:
                    pass
                if time.monotonic() > deadline:
                    raise TimeoutError(f"photocollage serve not healthy after 90 s: "
                                       f"{log_path.read_text()[-3000:]}")
                time.sleep(0.25)
        yield served
    finally:
        if process.poll() is None:
            process.send_signal(signal.SIGINT)
            with contextlib.suppress(subprocess.TimeoutExpired):
                process.wait(60)
        # whatever is left of its session (worker processes)
        with contextlib.suppress(ProcessLookupError):
            os.killpg(process.pid, signal.SIGKILL)
        process.wait()


# -- the browser and its pages ------------------------------------------------------------

@pytest.fixture(scope="session")
def browser(chromium_path: str) -> Iterator[Any]:
    try:
        from playwright.sync_api import sync_playwright
    except ImportError as error:
        _unavailable(f"playwright is not installed ({error}); pip install -e '.[test]'")
    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=chromium_path, headless=True,
                                             args=CHROMIUM_ARGS)
        yield browser
        browser.close()


def _open_page(browser: Any, served: Served, **options: Any) -> tuple[Any, Any]:
    context = browser.new_context(base_url=served.base_url, **options)
    page = context.new_page()
    errors: list[str] = []
    page.on("console", lambda message: errors.append(
        f"console.error: {message.text} ({message.location.get('url', '')})")
        if message.type == "error" else None)
    page.on("pageerror", lambda error: errors.append(f"pageerror: {error}"))
    page.console_errors = errors
    return context, page


def _close_page(request: pytest.FixtureRequest, context: Any, page: Any, suffix: str) -> None:
    try:
        if _failed(request):
            ARTIFACTS.mkdir(parents=True, exist_ok=True)
            path = ARTIFACTS / f"{_file_name(request.node.name)}{suffix}-failure.png"
            try:
                page.screenshot(path=str(path), full_page=True)
            except Exception as error:  # the page may be gone; the test's failure matters
                print(f"failure screenshot {path} not taken: {error}", file=sys.stderr)
            if page.console_errors:
                print("browser console errors:\n  " + "\n  ".join(page.console_errors),
                      file=sys.stderr)
    finally:
        context.close()


# -- the administrator: the first visitor of the fresh service -----------------------------

@dataclass
class Account:
    email: str
    password: str
    name: str
    storage_state: Path
    first_visit: dict[str, Any]  # what the first visitor saw: url, heading, console errors


ADMIN_EMAIL = "admin@example.com"
ADMIN_PASSWORD = "correct horse battery"
ADMIN_NAME = "Ada Admin"


@pytest.fixture(scope="session")
def admin(browser: Any, served: Served, tmp_path_factory: pytest.TempPathFactory) -> Account:
    """The administrator, signed up through the page a fresh install shows its first visitor.

    Whichever browser test runs first, the service is fresh (``served`` is per session):
    the visit to ``/`` must land on ``#/signup`` titled "Create the administrator account".
    The session cookie is saved as a Playwright ``storage_state`` for ``page``.
    """
    path = tmp_path_factory.mktemp("browser-admin") / "storage_state.json"
    context, page = _open_page(browser, served, viewport=DESKTOP)
    try:
        status = page.request.get("/auth/status").json()
        seen: dict[str, Any] = {"has_users": status["has_users"]}
        if not status["has_users"]:
            page.goto("/")
            page.wait_for_url(re.compile(r"#/signup"))
            heading = page.get_by_role("heading", level=1)
            heading.wait_for()
            seen |= {"url": page.url, "heading": heading.inner_text()}
            ARTIFACTS.mkdir(parents=True, exist_ok=True)
            page.screenshot(path=str(ARTIFACTS / "signup-admin.png"), full_page=True)
            page.get_by_label("Your name").fill(ADMIN_NAME)
            page.get_by_label("E-mail").fill(ADMIN_EMAIL)
            page.get_by_label("Password").fill(ADMIN_PASSWORD)
            page.get_by_role("button", name="Create the administrator account").click()
            page.locator("pc-account .account-button").wait_for()
        else:  # a service someone signed up on already (not the fresh one of ``served``)
            response = page.request.post("/auth/login", data={"email": ADMIN_EMAIL,
                                                              "password": ADMIN_PASSWORD})
            assert response.ok, response.text()
        seen["console_errors"] = list(page.console_errors)
        context.storage_state(path=str(path))
    finally:
        context.close()
    return Account(ADMIN_EMAIL, ADMIN_PASSWORD, ADMIN_NAME, path, seen)


@pytest.fixture
def page(request: pytest.FixtureRequest, browser: Any, served: Served,
         admin: Account) -> Iterator[Any]:
    """A desktop page (1280x860) signed in as the administrator; ``page.goto("/docs")`` is
    relative to the service."""
    context, page = _open_page(browser, served, viewport=DESKTOP,
                               storage_state=str(admin.storage_state))
    yield page
    _close_page(request, context, page, "")


@pytest.fixture
def phone_page(request: pytest.FixtureRequest, browser: Any, served: Served,
               admin: Account) -> Iterator[Any]:
    """A phone-sized touch page (390x844, mobile viewport) signed in as the administrator."""
    context, page = _open_page(browser, served, viewport=PHONE, is_mobile=True,
                               has_touch=True, storage_state=str(admin.storage_state))
    yield page
    _close_page(request, context, page, "-phone")


@pytest.fixture
def new_page(request: pytest.FixtureRequest, browser: Any,
             served: Served) -> Iterator[Callable[..., Any]]:
    """``new_page(storage_state=None, phone=False, **context_options)``: a page in a context
    of its own (another person, or the same one in another browser), closed after the test;
    ``context_options`` go to ``browser.new_context`` (e.g. ``color_scheme="dark"``)."""
    opened: list[tuple[Any, Any, str]] = []

    def open_one(storage_state: Any = None, phone: bool = False, **context_options: Any) -> Any:
        options: dict[str, Any] = ({"viewport": PHONE, "is_mobile": True, "has_touch": True}
                                   if phone else {"viewport": DESKTOP}) | context_options
        if storage_state is not None:
            options["storage_state"] = (str(storage_state) if isinstance(storage_state, Path)
                                        else storage_state)
        context, page = _open_page(browser, served, **options)
        opened.append((context, page, f"-{len(opened) + 1}"))
        return page

    yield open_one
    for context, page, suffix in opened:
        _close_page(request, context, page, suffix)


@pytest.fixture
def screenshot(request: pytest.FixtureRequest) -> Callable[..., Path]:
    """``screenshot(name, target=None)`` -> ``artifacts/<name>.png`` (full page).

    ``target`` defaults to the test's ``page`` (or its ``phone_page`` if it has no ``page``).
    """

    def take(name: str, target: Any = None) -> Path:
        if target is None:
            fixture = "phone_page" if ("phone_page" in request.fixturenames
                                       and "page" not in request.fixturenames) else "page"
            target = request.getfixturevalue(fixture)
        ARTIFACTS.mkdir(parents=True, exist_ok=True)
        path = ARTIFACTS / f"{_file_name(name)}.png"
        target.screenshot(path=str(path), full_page=True)
        return path

    return take
