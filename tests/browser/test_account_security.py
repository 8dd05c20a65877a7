"""Changing one's password and signing out everywhere, from the account (tokens) page."""

from __future__ import annotations

import re

from playwright.sync_api import expect

OLD, NEW = "my first long passphrase", "my second long passphrase"


def _signed_up(new_page, email: str):
    page = new_page()
    answer = page.request.post("/auth/signup", data={"email": email, "password": OLD,
                                                     "name": "Sam Secure"})
    assert answer.status == 201, answer.text()
    return page


def test_change_the_password_then_sign_out_everywhere(admin, new_page, screenshot) -> None:
    """(``admin``: the install's first account exists before this one signs up.)"""
    page = _signed_up(new_page, "sam@example.com")
    other = new_page()  # the same person in another browser
    assert other.request.post("/auth/login", data={"email": "sam@example.com",
                                                   "password": OLD}).ok
    page.goto("/#/tokens")
    page.get_by_role("heading", name="Change your password").wait_for()
    page.get_by_label("Current password").fill(OLD)
    page.get_by_label("New password").fill("1234567890")
    page.get_by_role("button", name="Change password").click()
    expect(page.locator("#password-new-error")).to_contain_text("most common passwords")
    page.get_by_label("New password").fill(NEW)
    page.get_by_role("button", name="Change password").click()
    expect(page.locator(".toast")).to_contain_text("other sessions are signed out")
    screenshot("account-password-changed", page)
    assert other.request.get("/auth/me").status == 401  # the other browser is signed out
    assert page.request.get("/auth/me").ok  # this one is not
    token = page.request.post("/tokens", data={"name": "script"}, headers={
        "X-CSRF-Token": page.request.get("/auth/me").json()["csrf_token"]}).json()["token"]
    bearer = {"Authorization": f"Bearer {token}"}

    page.get_by_label("Also revoke every API token").check()
    page.once("dialog", lambda dialog: dialog.accept())
    page.get_by_role("button", name="Sign out everywhere").click()
    page.wait_for_url(re.compile(r"#/login"))
    assert page.request.get("/auth/me").status == 401
    assert page.context.request.get("/libraries", headers=bearer).status == 401
    assert page.request.post("/auth/login", data={"email": "sam@example.com",
                                                  "password": NEW}).ok
    unexpected = [e for e in page.console_errors
                  if not re.search(r"status of (401|422) .*/auth/(me|password)\)$", e)]
    assert unexpected == []
