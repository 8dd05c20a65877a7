"""Swagger UI's Authorize button (issue 17, point 5): a token typed into its dialog is sent
with "Try it out" as ``Authorization: Bearer ...``, by a browser that has no session."""

from __future__ import annotations

from typing import Any

from tests.browser.conftest import Account, Served

EMAIL = "swagger@example.com"
PASSWORD = "correct horse battery"


def test_swaggers_authorize_sends_the_token(new_page: Any, served: Served, admin: Account,
                                            screenshot: Any) -> None:
    # someone of their own (after the administrator, the fresh service's first visitor):
    # the administrator's tokens stay as the other tests expect them
    owner = new_page()
    signed_up = owner.request.post("/auth/signup", data={"email": EMAIL, "password": PASSWORD,
                                                         "name": "Swagger user"})
    assert signed_up.ok, signed_up.text()
    made = owner.request.post("/tokens", data={"name": "swagger"},
                              headers={"X-CSRF-Token": signed_up.json()["csrf_token"]})
    assert made.ok and made.json()["read_only"] is False, made.text()
    token = made.json()["token"]

    docs = new_page()  # signed out: only the token can make the call succeed
    docs.goto("/docs")
    docs.locator(".swagger-ui .opblock").first.wait_for(timeout=30_000)
    docs.locator(".auth-wrapper button.authorize").click()
    dialog = docs.locator(".modal-ux")
    dialog.locator("input").fill(token)
    dialog.locator("button.authorize").click()
    dialog.locator("button.btn-done").click()
    screenshot("docs-authorized", docs)

    operation = docs.locator("#operations-accounts-me_auth_me_get")
    operation.locator(".opblock-summary").click()
    operation.get_by_role("button", name="Try it out").click()
    with docs.expect_response(f"{served.base_url}/auth/me") as answered:
        operation.get_by_role("button", name="Execute").click()
    response = answered.value
    assert response.request.headers.get("authorization") == f"Bearer {token}"
    assert response.status == 200 and response.json()["user"]["email"] == EMAIL
    assert docs.console_errors == []
