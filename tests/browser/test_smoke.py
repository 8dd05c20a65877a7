"""Smoke tests of the browser set-up: Chromium reaches the service started by ``served``."""

from __future__ import annotations

import json


def test_the_api_docs_page_opens(page, screenshot) -> None:
    # the title is in the HTML the service sends; that Swagger UI renders (offline, under
    # the policy) is test_security.py::test_the_api_docs_render_offline_under_the_policy
    response = page.goto("/docs", wait_until="domcontentloaded")
    assert response is not None and response.status == 200
    assert "Photocollage" in page.title()
    assert screenshot("docs").stat().st_size > 0


def test_the_parameter_schema_over_the_page_request_context(page) -> None:
    response = page.request.get("/params/schema")
    assert response.ok, response.text()
    assert response.headers["content-type"].startswith("application/json")
    schema = json.loads(response.body())
    assert isinstance(schema, dict) and "properties" in schema
    assert page.console_errors == []
