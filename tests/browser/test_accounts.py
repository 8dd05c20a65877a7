"""Accounts, teams, roles, API tokens and library sharing in a real browser.

The administrator signs up on the fresh service (the ``admin`` fixture: the first visitor),
creates a team with a library and an invite link; a second person signs up with the link in
a browser of their own and sees the team; the owner makes them a viewer, who then sees the
team's library without any upload or remove control; a library is shared with the team and
unshared through the Share dialog; a token is created, used and revoked; someone logs in with
a wrong password, then the right one, and out again. Screenshots go to tests/browser/artifacts/.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from PIL import Image
from playwright.sync_api import expect

from tests.browser.conftest import ADMIN_NAME, Account
from tests.conftest import synthetic_photo

TIMEOUT = 60_000
MEMBER = {"name": "Vera Viewer", "email": "vera@example.com", "password": "a long passphrase"}
OTTO = {"name": "Otto Other", "email": "otto@example.com", "password": "another passphrase"}
NINA = {"name": "Nina Outsider", "email": "nina@example.com", "password": "a third passphrase"}


@pytest.fixture(scope="module")
def state() -> dict:
    return {}


def photos(folder: Path, count: int) -> list[str]:
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for i in range(count):
        path = folder / f"team{i}.jpg"
        Image.fromarray(synthetic_photo(120, 160, seed=500 + i)).save(path, quality=90)
        paths.append(str(path))
    return paths


def unexpected(errors: list[str], *allowed: str) -> list[str]:
    """The console errors but those matching one of the ``allowed`` patterns: a refusal the
    test asks for is logged by Chromium as "Failed to load resource: ... status of 404"."""
    return [e for e in errors if not any(re.search(p, e) for p in allowed)]


# a signed-out visitor's page asks /auth/me first: its 401 is the answer "signed out"
SIGNED_OUT = r"status of 401 .*/auth/me\)$"


def unlabelled_controls(page) -> list[str]:
    return page.evaluate("""() => [...document.querySelectorAll('input, select, button')]
        .filter(el => el.type !== 'hidden' && !el.closest('[hidden]'))
        .filter(el => !(el.labels && el.labels.length) && !el.getAttribute('aria-label')
                      && !el.textContent.trim() && !el.getAttribute('aria-labelledby'))
        .map(el => el.outerHTML.slice(0, 80))""")


def test_the_first_visitor_creates_the_administrator_account(admin: Account, page,
                                                              screenshot) -> None:
    seen = admin.first_visit
    assert seen["has_users"] is False  # the service is fresh for the whole session
    assert seen["url"].endswith("#/signup")
    assert seen["heading"] == "Create the administrator account"
    assert unexpected(seen["console_errors"], SIGNED_OUT) == []
    page.goto("/#/libraries")
    account = page.locator("pc-account .account-button")
    account.wait_for()
    assert ADMIN_NAME in account.inner_text()
    me = page.request.get("/auth/me").json()
    assert me["user"]["is_admin"] is True and me["user"]["name"] == ADMIN_NAME
    # the header: workspace switcher and the account menu (Tokens, Log out)
    assert page.get_by_label("Workspace").input_value() == "personal"
    account.click()
    menu = page.locator("#account-menu")
    assert menu.is_visible() and account.get_attribute("aria-expanded") == "true"
    assert menu.get_by_role("link", name="API tokens").is_visible()
    assert menu.get_by_role("button", name="Log out").is_visible()
    screenshot("account-menu")
    page.keyboard.press("Escape")
    assert menu.is_hidden()
    assert page.evaluate("document.activeElement.classList.contains('account-button')")
    assert page.console_errors == []


def test_create_a_team_with_a_library_and_an_invite_link(page, screenshot, tmp_path,
                                                         state) -> None:
    page.goto("/#/teams")
    page.get_by_label("New team").fill("Darkroom")
    page.get_by_role("button", name="Create").click()
    page.wait_for_url(re.compile(r"#/teams/[\w-]+$"))
    state["team_url"] = page.url
    state["team_id"] = page.url.rsplit("/", 1)[1]
    expect(page.get_by_role("heading", level=1)).to_have_text(re.compile(r"^Darkroom"))
    # the new team is in the workspace switcher; choosing it makes new libraries the team's
    workspace = page.get_by_label("Workspace")
    workspace.select_option(label="Darkroom")
    page.goto("/#/libraries")
    expect(page.get_by_label("Workspace")).to_have_value(state["team_id"])
    expect(page.locator("main")).to_contain_text("Darkroom has no libraries yet")
    page.get_by_label("New library").fill("Darkroom prints")
    page.get_by_role("button", name="Create").click()
    page.wait_for_url(re.compile(r"#/libraries/[\w-]+$"))
    state["library_url"] = page.url
    expect(page.locator(".owner-box")).to_contain_text("Owner: team Darkroom")
    page.locator("#photo-input").set_input_files(photos(tmp_path, 3))
    page.wait_for_function("() => document.querySelectorAll('.thumb.state-indexed img')"
                           ".length === 3",
                           timeout=TIMEOUT)
    # an invite link, with its full URL and a copy button
    page.goto(state["team_url"])
    page.get_by_label("Role", exact=True).select_option("editor")
    page.get_by_role("button", name="Create invite link").click()
    link = page.get_by_role("textbox", name="Invite link")
    link.wait_for()
    url = link.input_value()
    assert re.fullmatch(r"http://127\.0\.0\.1:\d+/#/invite/[\w-]+", url), url
    state["invite_url"] = url
    page.get_by_role("button", name="Copy invite link").click()
    page.locator(".copy-status", has_text=re.compile("Copied|copy it")).wait_for()
    assert page.locator(".quota").count() == 3
    assert "Storage" in page.locator(".quota").first.inner_text()
    screenshot("team-invite")
    assert page.console_errors == []


def test_a_second_person_signs_up_with_the_invite(new_page, screenshot, state) -> None:
    page = new_page()
    page.goto(state["invite_url"])
    page.get_by_role("heading", name="You are invited to a team").wait_for()
    # signed out, the header offers to log in (and come back here)
    header_login = page.locator("pc-account").get_by_role("link", name="Log in")
    assert header_login.get_attribute("href").startswith("#/login?next=%23%2Finvite%2F")
    page.get_by_role("link", name="Create an account").click()
    page.wait_for_url(re.compile(r"#/signup\?invite="))
    expect(page.get_by_role("heading", level=1)).to_have_text("Create an account")
    page.get_by_label("Your name").fill(MEMBER["name"])
    page.get_by_label("E-mail").fill(MEMBER["email"])
    page.get_by_label("Password").fill("too short")
    page.get_by_role("button", name="Create the account").click()
    expect(page.locator("#signup-password-error")).to_contain_text("at least 10 characters")
    assert page.get_by_label("Password").get_attribute("aria-invalid") == "true"
    screenshot("signup-invite", page)
    page.get_by_label("Password").fill(MEMBER["password"])
    page.get_by_role("button", name="Create the account").click()
    page.wait_for_url(re.compile(r"#/teams/[\w-]+$"))
    assert page.url == state["team_url"]
    expect(page.get_by_role("heading", level=1)).to_have_text(re.compile(r"^Darkroom"))
    assert MEMBER["name"] in page.locator("pc-account .account-button").inner_text()
    assert page.get_by_label("Workspace").input_value() == state["team_id"]
    expect(page.locator(".member-list .card")).to_have_count(2)
    assert page.locator(".member-list").get_by_text("(you)").is_visible()
    # an editor does not manage the team: no role selects, no invite form, no audit log
    assert page.locator(".role-select").count() == 0
    assert page.get_by_role("button", name="Create invite link").count() == 0
    assert page.get_by_role("heading", name="Audit log").count() == 0
    assert page.get_by_role("button", name="Leave team").is_visible()
    state["member_state"] = page.context.storage_state()
    screenshot("team-member", page)
    assert unexpected(page.console_errors, SIGNED_OUT) == []


def test_the_owner_makes_the_member_a_viewer(page, screenshot, state) -> None:
    page.goto(state["team_url"])
    role = page.get_by_label(f"Role of {MEMBER['name']}")
    expect(role).to_have_value("editor")
    role.select_option("viewer")
    page.locator(".toast", has_text=f"{MEMBER['name']} is now viewer").wait_for()
    team = page.request.get(f"/teams/{state['team_id']}").json()
    assert {m["user"]["email"]: m["role"] for m in team["members"]}[MEMBER["email"]] == "viewer"
    audit = page.locator("table.audit")
    expect(audit).to_contain_text("changed the role of")
    assert "joined" in audit.inner_text() and "editor → viewer" in audit.inner_text()
    # the owner cannot remove themself (only leave), but can remove the member
    assert page.get_by_role("button", name=f"Remove {MEMBER['name']}").is_visible()
    assert page.get_by_role("button", name=f"Remove {ADMIN_NAME}").count() == 0
    screenshot("team-owner")
    assert unlabelled_controls(page) == []
    assert page.console_errors == []


def test_an_existing_account_logs_in_to_accept_a_link_then_accepts_an_email_invite(
        page, new_page, screenshot, state) -> None:
    # a third person with an account of their own (sign-up is open on the embedded default)
    other = new_page()
    assert other.request.get("/auth/status").json()["signup"] == "open"
    signed_up = other.request.post("/auth/signup", data={**OTTO, "invite": None})
    assert signed_up.status == 201, signed_up.text()
    other.request.post("/auth/logout", headers={"X-CSRF-Token": signed_up.json()["csrf_token"]})
    # a link for viewers, opened signed out: log in first, then it is accepted
    page.goto(state["team_url"])
    page.get_by_label("Role", exact=True).select_option("viewer")
    page.get_by_role("button", name="Create invite link").click()
    url = page.get_by_role("textbox", name="Invite link").input_value()
    other.goto(url)
    other.get_by_role("link", name="Log in").last.click()
    other.wait_for_url(re.compile(r"#/login\?next="))
    expect(other.locator("main")).to_contain_text("accept the invitation")
    other.get_by_label("E-mail").fill(OTTO["email"])
    other.get_by_label("Password").fill(OTTO["password"])
    other.get_by_role("button", name="Log in").click()
    expect(other.get_by_role("heading", level=1)).to_have_text("You joined Darkroom")
    expect(other.locator("main")).to_contain_text("viewer")
    screenshot("invite-accepted", other)
    # the link works once
    other.reload()
    expect(other.get_by_role("heading", level=1)).to_have_text("This invitation cannot be used")
    # inviting by e-mail someone who is already in the team is refused at the field
    page.reload()
    page.get_by_label("E-mail address").fill(OTTO["email"])
    page.get_by_role("button", name="Send invitation").click()
    expect(page.locator("#invite-email-error")).to_contain_text("already a member")
    # an owner removes a member
    page.once("dialog", lambda dialog: dialog.accept())
    page.get_by_role("button", name=f"Remove {OTTO['name']}").click()
    expect(page.get_by_role("button", name=f"Remove {OTTO['name']}")).to_have_count(0)
    # and invites them back by the e-mail of their account, as an editor: not a member yet
    page.get_by_label("E-mail address").fill(OTTO["email"])
    page.get_by_label("Role", exact=True).select_option("editor")
    page.get_by_role("button", name="Send invitation").click()
    expect(page.locator(".invite-result")).to_contain_text(f"Invitation sent to {OTTO['email']}")
    expect(page.get_by_label(f"Role of {OTTO['name']}")).to_have_count(0)
    expect(page.locator(".open-invites")).to_contain_text(OTTO["email"])
    screenshot("invite-by-email-sent")
    # Otto sees the invitation under Teams and accepts it: now an editor of Darkroom
    other.goto("/#/teams")
    invitation = other.locator("pc-invites .card", has_text="Darkroom")
    expect(invitation).to_contain_text(f"{ADMIN_NAME} invites you as editor")
    screenshot("invite-pending", other)
    other.get_by_role("button", name="Accept the invitation to Darkroom").click()
    other.wait_for_url(state["team_url"])
    expect(other.get_by_role("heading", level=1)).to_have_text(re.compile(r"^Darkroom"))
    expect(other.locator("main")).to_contain_text("You are an editor")
    other.goto("/#/teams")
    expect(other.locator("pc-invites")).to_be_hidden()
    page.reload()
    expect(page.get_by_label(f"Role of {OTTO['name']}")).to_have_value("editor")
    expect(page.locator(".open-invites li")).to_have_count(0)  # accepted: no longer open
    # a link made by mistake is revoked: it no longer works
    page.get_by_role("button", name="Create invite link").click()
    revoked_url = page.get_by_role("textbox", name="Invite link").input_value()
    page.get_by_role("button", name="Revoke the invitation of a link").click()
    expect(page.locator(".invite-result")).to_contain_text("Revoked the invitation of a link")
    expect(page.locator(".open-invites li")).to_have_count(0)
    token = revoked_url.rsplit("/", 1)[1]
    refused = other.request.post("/invites/accept", data={"token": token},
                                 headers={"X-CSRF-Token": other.request.get(
                                     "/auth/me").json()["csrf_token"]})
    assert refused.status == 404
    expect(page.locator("table.audit")).to_contain_text(f"sent an invitation to {OTTO['email']}")
    assert unexpected(page.console_errors, r"status of 409 .*/invites\)$") == []
    assert unexpected(other.console_errors, SIGNED_OUT, r"status of 404 .*/accept\)$") == []


def test_an_outsider_offers_a_library_and_the_owner_accepts_then_removes_it(
        page, new_page, screenshot, state) -> None:
    nina = new_page()
    signed_up = nina.request.post("/auth/signup", data=NINA)
    assert signed_up.status == 201, signed_up.text()
    nina.goto("/#/libraries")
    nina.get_by_label("Workspace").select_option("personal")
    nina.get_by_label("New library").fill("Nina's street photos")
    nina.get_by_role("button", name="Create").click()
    nina.wait_for_url(re.compile(r"#/libraries/[\w-]+$"))
    library_id = nina.url.rsplit("/", 1)[1]
    # Nina is not in Darkroom: sharing into it by its id is only an offer
    nina.get_by_role("button", name="Share").click()
    dialog = nina.get_by_role("dialog")
    dialog.get_by_label("Team", exact=True).select_option(label="Another team, by its id…")
    dialog.get_by_label("Team id").fill(state["team_id"])
    dialog.get_by_role("button", name="Share", exact=True).click()
    expect(dialog.get_by_role("status")).to_have_text(
        "Offered to Darkroom: its owners accept or decline")
    dialog.get_by_role("button", name="Withdraw the offer to Darkroom").wait_for()
    screenshot("share-offered", nina)
    dialog.get_by_role("button", name="Done").click()
    expect(nina.locator(".owner-box")).to_contain_text("offered to Darkroom")
    # the team's viewer does not see it; the owner sees the offer and accepts it
    viewer = new_page(storage_state=state["member_state"])
    assert viewer.request.get(f"/libraries/{library_id}").status == 404
    page.goto(state["team_url"])
    offer = page.locator(".offer-list .card", has_text="Nina's street photos")
    expect(offer).to_contain_text(f"offered by {NINA['name']}")
    screenshot("share-offer-waiting")
    page.get_by_role("button", name="Accept Nina's street photos").click()
    shared = page.locator(".shared-into-list .card", has_text="Nina's street photos")
    expect(shared).to_contain_text(f"shared by {NINA['name']}")
    expect(page.locator(".offer-list .card")).to_have_count(0)
    expect(page.locator("table.audit")).to_contain_text("accepted the library")
    assert viewer.request.get(f"/libraries/{library_id}").status == 200
    viewer.goto(state["team_url"])
    viewer_card = viewer.locator(".shared-into-list .card", has_text="Nina's street photos")
    expect(viewer_card).to_be_visible()
    assert viewer_card.get_by_role("button").count() == 0  # only owners remove shares
    # the owner removes it from the team: the viewer no longer sees it
    page.once("dialog", lambda d: d.accept())
    page.get_by_role("button", name="Remove Nina's street photos from the team").click()
    expect(shared).to_have_count(0)
    assert viewer.request.get(f"/libraries/{library_id}").status == 404
    nina.reload()
    expect(nina.locator(".owner-box")).not_to_contain_text("Darkroom")
    assert unlabelled_controls(page) == []
    assert page.console_errors == []
    assert nina.console_errors == [] and viewer.console_errors == []


def test_a_viewer_sees_no_upload_controls(new_page, screenshot, state) -> None:
    page = new_page(storage_state=state["member_state"])
    page.goto("/#/libraries")
    page.get_by_label("Workspace").select_option(label="Darkroom")
    card = page.locator(".card", has_text="Darkroom prints")
    card.wait_for()
    assert "Owner: team Darkroom" in card.inner_text()
    assert card.get_by_role("button", name=re.compile("Rename|Delete")).count() == 0
    assert page.get_by_label("New library").is_hidden()  # a viewer adds no libraries
    card.get_by_role("link", name="Darkroom prints").click()
    page.wait_for_url(state["library_url"])
    expect(page.locator(".thumb.state-indexed img")).to_have_count(3)
    assert page.locator("#photo-input").count() == 0
    assert page.locator(".dropzone").count() == 0
    assert page.locator(".thumb-remove").count() == 0
    assert page.get_by_role("button", name="Share").count() == 0
    assert page.locator("#read-only-note").is_visible()
    assert page.get_by_role("link", name="Make a collage").is_visible()
    # and the server agrees: an upload is refused
    me = page.request.get("/auth/me").json()
    library_id = state["library_url"].rsplit("/", 1)[1]
    refused = page.request.post(f"/libraries/{library_id}/images",
                                headers={"X-CSRF-Token": me["csrf_token"]},
                                multipart={"files": {"name": "x.jpg", "mimeType": "image/jpeg",
                                                     "buffer": b"x"}})
    assert refused.status == 403, refused.text()
    screenshot("library-viewer", page)
    assert page.console_errors == []


def test_share_a_library_with_the_team_and_unshare_it(page, new_page, screenshot,
                                                       state) -> None:
    page.goto("/#/libraries")
    page.get_by_label("Workspace").select_option("personal")
    page.get_by_label("New library").fill("Ada's holidays")
    page.get_by_role("button", name="Create").click()
    page.wait_for_url(re.compile(r"#/libraries/[\w-]+$"))
    library_url = page.url
    share = page.get_by_role("button", name="Share")
    share.click()
    dialog = page.get_by_role("dialog", name="Share “Ada's holidays”")
    dialog.wait_for()
    # the focus moved into the modal dialog
    assert page.evaluate("document.querySelector('dialog').contains(document.activeElement)")
    assert "No team yet" in dialog.inner_text()
    dialog.get_by_label("Team", exact=True).select_option(label="Darkroom")
    dialog.get_by_role("button", name="Share", exact=True).click()
    dialog.get_by_role("button", name="Stop sharing with Darkroom").wait_for()
    expect(dialog.get_by_role("status")).to_have_text("Shared with Darkroom")
    screenshot("share-dialog")
    # a team by id that does not exist is refused with the server's message
    dialog.get_by_label("Team", exact=True).select_option(label="Another team, by its id…")
    dialog.get_by_label("Team id").fill("no-such-team")
    dialog.get_by_role("button", name="Share", exact=True).click()
    expect(dialog.get_by_role("alert")).to_contain_text("no team")
    page.keyboard.press("Escape")
    dialog.wait_for(state="detached")
    assert page.evaluate("document.activeElement.textContent") == "Share"
    expect(page.locator(".owner-box")).to_contain_text("shared with Darkroom")
    # the viewer sees it in the team's workspace, read-only
    viewer = new_page(storage_state=state["member_state"])
    viewer.goto("/#/libraries")
    viewer.get_by_label("Workspace").select_option(label="Darkroom")
    shared = viewer.locator(".card", has_text="Ada's holidays")
    shared.wait_for()
    assert f"Owner: {ADMIN_NAME}" in shared.inner_text()
    assert "view only" in shared.inner_text().lower()
    # unshare: the viewer no longer sees it at all
    page.goto(library_url)
    page.get_by_role("button", name="Share").click()
    page.get_by_role("button", name="Stop sharing with Darkroom").click()
    page.get_by_role("dialog").get_by_text("No team yet").wait_for()
    page.get_by_role("button", name="Done").click()
    library_id = library_url.rsplit("/", 1)[1]
    assert viewer.request.get(f"/libraries/{library_id}").status == 404
    assert unexpected(page.console_errors, r"status of 404 .*/shares\)$") == []
    assert viewer.console_errors == []


def test_create_use_and_revoke_a_token(page, screenshot) -> None:
    page.goto("/#/libraries")
    page.get_by_role("button", name=re.compile("^Account:")).click()
    page.get_by_role("link", name="API tokens").click()
    page.wait_for_url(re.compile(r"#/tokens$"))
    page.get_by_label("Token name").fill("backup script")
    assert not page.get_by_label("Read-only").is_checked()  # read-write by default
    page.get_by_label("Read-only").check()
    page.get_by_label("Expires after").select_option(label="30 days")
    page.get_by_role("button", name="Create token").click()
    secret = page.get_by_role("textbox", name="Token", exact=True)
    secret.wait_for()
    token = secret.input_value()
    assert len(token) > 20
    assert "shown only this once" in page.locator(".token-secret").inner_text()
    card = page.locator(".token", has_text="backup script")
    text = card.inner_text().lower()
    assert "read-only" in text and "active" in text and "never used" in text
    screenshot("tokens")
    bearer = {"Authorization": f"Bearer {token}"}
    request = page.context.request
    assert request.get("/libraries", headers=bearer).ok
    refused = request.post("/teams", headers=bearer, data={"name": "nope"})
    assert refused.status == 403 and refused.json()["error"]["code"] == "read_only_token"
    # the list is what the server says, without the secret
    listed = page.request.get("/tokens").json()["items"]
    assert [t["name"] for t in listed] == ["backup script"] and listed[0].get("token") is None
    page.once("dialog", lambda dialog: dialog.accept())
    card.get_by_role("button", name="Revoke backup script").click()
    page.locator(".token.state-revoked", has_text="backup script").wait_for()
    assert page.locator(".token-secret").count() == 0  # the secret is gone from the page too
    assert request.get("/libraries", headers=bearer).status == 401
    screenshot("tokens-revoked")
    assert page.console_errors == []


def test_a_wrong_password_then_log_in_and_out(new_page, admin: Account, screenshot) -> None:
    page = new_page()
    page.goto("/#/libraries")
    page.wait_for_url(re.compile(r"#/login\?next="))
    assert page.locator("pc-account .account-button").count() == 0
    page.get_by_label("E-mail").fill(admin.email)
    page.get_by_label("Password").fill("not the password")
    page.get_by_role("button", name="Log in").click()
    expect(page.locator("#login-password-error")).to_contain_text(re.compile("password", re.I))
    assert page.get_by_label("Password").get_attribute("aria-invalid") == "true"
    screenshot("login-wrong-password", page)
    page.get_by_label("Password").fill(admin.password)
    page.get_by_role("button", name="Log in").click()
    page.wait_for_url(re.compile(r"#/libraries$"))  # back where the visit started
    account = page.locator("pc-account .account-button")
    account.wait_for()
    assert ADMIN_NAME in account.inner_text()
    account.click()
    page.get_by_role("button", name="Log out").click()
    page.wait_for_url(re.compile(r"#/login"))
    page.get_by_role("heading", name="Log in").wait_for()
    expect(page.locator("pc-account .account-button")).to_have_count(0)
    assert page.request.get("/auth/me").status == 401
    assert unexpected(page.console_errors, SIGNED_OUT,
                      r"status of 401 .*/auth/login\)$") == []


def test_too_many_failed_log_ins_are_refused_with_the_wait(new_page, screenshot) -> None:
    page = new_page()
    page.goto("/#/login")
    email = "nobody@example.com"  # an address of its own: the limit counts per account
    for _ in range(5):
        answer = page.request.post("/auth/login", data={"email": email, "password": "guess 1234"})
        assert answer.status == 401
    page.get_by_label("E-mail").fill(email)
    page.get_by_label("Password").fill("one more guess")
    page.get_by_role("button", name="Log in").click()
    alert = page.locator("#login-error")
    expect(alert).to_contain_text("too many failed log-ins")
    expect(alert).to_contain_text(re.compile(r"\(about \d+ (s|min)\)"))
    assert page.get_by_role("button", name="Log in").is_disabled()  # until Retry-After
    screenshot("login-too-many", page)
    assert unexpected(page.console_errors, SIGNED_OUT, r"status of 429 .*/auth/login\)$") == []


def test_the_account_pages_have_labels_and_fit_a_phone(page, new_page, screenshot,
                                                       state) -> None:
    for route in ("/#/teams", state["team_url"], "/#/tokens", "/#/libraries"):
        page.goto(route)
        page.wait_for_load_state("networkidle")
        assert unlabelled_controls(page) == [], (route, unlabelled_controls(page))
    signed_out = new_page()
    for route in ("/#/login", "/#/signup", "/#/invite/some-token"):
        signed_out.goto(route)
        signed_out.wait_for_load_state("networkidle")
        assert unlabelled_controls(signed_out) == [], (route, unlabelled_controls(signed_out))
    phone = new_page(storage_state=state["member_state"], phone=True)
    for route, name in ((state["team_url"], "phone-team"), ("/#/libraries", "phone-libraries")):
        phone.goto(route)
        phone.wait_for_load_state("networkidle")
        overflow = phone.evaluate("document.documentElement.scrollWidth - window.innerWidth")
        assert overflow <= 1, (route, overflow)
        screenshot(name, phone)
    phone_login = new_page(phone=True)
    phone_login.goto("/#/login")
    phone_login.get_by_role("heading", name="Log in").wait_for()
    assert phone_login.evaluate("document.documentElement.scrollWidth - window.innerWidth") <= 1
    screenshot("phone-login", phone_login)


def test_the_owner_hands_the_team_over(page, new_page, state) -> None:
    page.goto(state["team_url"])
    page.get_by_label("New owner").select_option(label=f"{OTTO['name']} (editor)")
    page.once("dialog", lambda dialog: dialog.accept())
    page.get_by_role("button", name="Transfer ownership").click()
    expect(page.get_by_role("heading", level=1)).to_have_text(re.compile(r"Darkroom\s+editor",
                                                                         re.I))
    # no longer an owner: no role selects, no invite form, no audit log
    expect(page.locator(".role-select")).to_have_count(0)
    # (the page re-renders after the transfer: wait for it rather than read it at once)
    expect(page.get_by_role("button", name="Create invite link")).to_have_count(0)
    expect(page.get_by_role("heading", name="Audit log")).to_have_count(0)
    team = page.request.get(f"/teams/{state['team_id']}").json()
    roles = {m["user"]["email"]: m["role"] for m in team["members"]}
    assert roles[OTTO["email"]] == "owner" and team["role"] == "editor"
    assert page.console_errors == []


def test_an_owner_renames_then_deletes_a_team(page) -> None:
    page.goto("/#/teams")
    page.get_by_label("New team").fill("Bench")
    page.get_by_role("button", name="Create").click()
    page.wait_for_url(re.compile(r"#/teams/[\w-]+$"))
    team_id = page.url.rsplit("/", 1)[1]
    # Rename turns the heading into a form; Cancel gives the heading back
    page.get_by_role("button", name="Rename").click()
    expect(page.get_by_label("Team name")).to_be_focused()
    expect(page.get_by_role("heading", level=1)).to_have_count(0)
    page.get_by_role("button", name="Cancel").click()
    expect(page.get_by_role("heading", level=1)).to_have_text(re.compile(r"^Bench\s+owner"))
    page.get_by_role("button", name="Rename").click()
    page.get_by_label("Team name").fill("Bench two")
    page.get_by_role("button", name="Save").click()
    expect(page.get_by_role("heading", level=1)).to_have_text(re.compile(r"^Bench two\s+owner"))
    page.locator(".toast", has_text="Renamed").wait_for()
    expect(page.get_by_label("Workspace").locator("option", has_text="Bench two")).to_have_count(1)
    assert page.request.get(f"/teams/{team_id}").json()["name"] == "Bench two"
    # Delete team asks first, then goes back to the list of teams
    page.once("dialog", lambda dialog: dialog.accept())
    page.get_by_role("button", name="Delete team").click()
    page.wait_for_url(re.compile(r"#/teams$"))
    page.locator(".toast", has_text="Deleted Bench two").wait_for()
    assert page.request.get(f"/teams/{team_id}").status == 404
    assert page.console_errors == []
