"""The OpenAPI document and ``/docs`` as a script writer meets them (issue 17, point 5):
an API-token security scheme on every authenticated operation (Swagger UI's Authorize
button), a description on every operation, the presets as an enum, ``params`` pointing to
``GET /params/schema``, the event stream's event types described, ``/docs`` on our origin
only; and a token made with the default settings can write."""

from __future__ import annotations

from collections.abc import Iterator
from html.parser import HTMLParser

import pytest
from fastapi.testclient import TestClient

from backend import events
from backend.db.migrate import upgrade
from backend.main import create_app
from backend.settings import Settings
from tests.integration.api.conftest import as_token, jpeg_bytes, sign_up
from worker.engine.params import PRESETS

#: The operations anyone may call: no security requirement in the spec.
PUBLIC = {("GET", "/health"), ("GET", "/auth/status"), ("POST", "/auth/signup"),
          ("POST", "/auth/login"), ("GET", "/params/schema")}


@pytest.fixture(scope="module")
def spec_client(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    tmp = tmp_path_factory.mktemp("openapi")
    url = f"sqlite:///{tmp / 'db.sqlite'}"
    upgrade(url)
    settings = Settings(data_dir=tmp / "data", database_url=url,
                        broker_url=f"sqla+sqlite:///{tmp / 'broker.db'}", sample_library=False)
    with TestClient(create_app(settings)) as client:
        yield client


@pytest.fixture(scope="module")
def spec(spec_client: TestClient) -> dict:
    return spec_client.get("/openapi.json").json()


def _operations(spec: dict) -> Iterator[tuple[str, str, dict]]:
    for path, item in spec["paths"].items():
        for method, operation in item.items():
            yield method.upper(), path, operation


def test_api_tokens_are_a_bearer_scheme_on_every_authenticated_operation(spec: dict) -> None:
    schemes = spec["components"]["securitySchemes"]
    assert schemes == {"APIToken": {"type": "http", "scheme": "bearer",
                                    "bearerFormat": "pct_...",
                                    "description": schemes["APIToken"]["description"]}}
    assert "Authorization: Bearer" in schemes["APIToken"]["description"]
    unsecured = set()
    for method, path, operation in _operations(spec):
        if "security" not in operation:
            unsecured.add((method, path))
        else:  # Swagger UI sends the Authorize dialog's token on exactly these
            assert operation["security"] == [{"APIToken": []}], (method, path)
    assert unsecured == PUBLIC


def test_the_public_operations_need_no_token_and_the_others_do(spec_client: TestClient) -> None:
    assert spec_client.get("/params/schema").status_code == 200
    assert spec_client.get("/auth/status").status_code == 200
    refused = spec_client.get("/collages")
    assert refused.status_code == 401 and "Bearer" in refused.json()["error"]["message"]


def test_every_operation_has_a_summary_and_a_description(spec: dict) -> None:
    bare = [(method, path) for method, path, operation in _operations(spec)
            if not operation.get("summary", "").strip()
            or not operation.get("description", "").strip()]
    assert bare == []
    assert len(list(_operations(spec))) >= 60


def _create_bodies(spec: dict) -> tuple[dict, dict]:
    """The JSON and the multipart schema of ``POST /collages`` (the form's is FastAPI's
    component of the route's form parameters)."""
    content = spec["paths"]["/collages"]["post"]["requestBody"]["content"]
    form = content["multipart/form-data"]["schema"]
    name = form["$ref"].rsplit("/", 1)[-1]
    return content["application/json"]["schema"], {**spec["components"]["schemas"][name],
                                                   "required": form["required"]}


def test_post_collages_takes_json_or_a_multipart_form(spec: dict) -> None:
    as_json, form = _create_bodies(spec)
    assert as_json["required"] == form["required"] == ["library_id"]
    assert set(form["properties"]) == set(as_json["properties"]) | {"target"}
    # a plain binary string, as before FastAPI read the form: Swagger UI's file picker
    assert {k: form["properties"]["target"][k] for k in ("type", "format")} == {
        "type": "string", "format": "binary"}
    assert "anyOf" not in form["properties"]["target"]
    assert form["properties"]["params"]["type"] == "string"  # a JSON object, as text


def test_preset_is_an_enum_of_the_engines_presets(spec: dict) -> None:
    schemas = spec["components"]["schemas"]
    as_json, form = _create_bodies(spec)
    for preset in (as_json["properties"]["preset"], form["properties"]["preset"]):
        assert preset["enum"] == list(PRESETS) and preset["default"] == "balanced"
    rerun = schemas["RerunRequest"]["properties"]["preset"]["anyOf"]
    assert {"type": "string", "enum": list(PRESETS)} in rerun and {"type": "null"} in rerun


def test_params_point_to_the_parameter_schema(spec: dict) -> None:
    schemas = spec["components"]["schemas"]
    as_json, form = _create_bodies(spec)
    for params in (as_json["properties"]["params"], form["properties"]["params"],
                   schemas["RerunRequest"]["properties"]["params"]):
        assert "GET /params/schema" in params["description"]


def test_the_event_streams_types_and_payloads_are_described(spec: dict) -> None:
    operation = spec["paths"]["/collages/{collage_id}/events"]["get"]
    described = operation["description"]
    assert operation["security"] == [{"APIToken": []}]
    assert "text/event-stream" in operation["responses"]["200"]["content"]
    assert "Last-Event-ID" in described
    names = [model.model_fields["type"].default for model in events.EVENT_TYPES]
    assert names == ["state", "stage", "progress", "pass", "done", "failed", "cancelled"]
    for model, name in zip(events.EVENT_TYPES, names, strict=True):
        line = next(line for line in described.splitlines() if line.startswith(f"- `{name}`:"))
        for field in model.model_fields:
            if field != "type":
                assert f"`{field}`:" in line, (name, field)


class _Links(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.urls: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        self.urls += [value or "" for name, value in attrs if name in ("src", "href")]


@pytest.mark.parametrize("page", ["/docs", "/redoc"])
def test_the_docs_pages_reference_only_our_origin(spec_client: TestClient, page: str) -> None:
    answer = spec_client.get(page)
    assert answer.status_code == 200
    assert "http://" not in answer.text and "https://" not in answer.text
    links = _Links()
    links.feed(answer.text)
    assert len(links.urls) >= 3  # the icon, the bundle, its start-up file
    for url in links.urls:
        assert url.startswith("/") and not url.startswith("//"), url
        assert spec_client.get(url).status_code == 200, url
    init = "swagger-init.js" if page == "/docs" else "redoc-init.js"
    script = spec_client.get(f"/docs/assets/{init}").text
    assert "http://" not in script and "https://" not in script


def test_a_token_made_with_the_defaults_can_write(app) -> None:
    """A first script call is a write: a token made with nothing but a name may make one."""
    with TestClient(app) as browser:
        sign_up(browser, "script@example.com")
        csrf = {"X-CSRF-Token": browser.get("/auth/me").json()["csrf_token"]}
        made = browser.post("/tokens", json={"name": "my script"}, headers=csrf)
    assert made.status_code == 201 and made.json()["read_only"] is False
    with TestClient(app) as script:
        as_token(script, made.json()["token"])
        library = script.post("/libraries", json={"name": "From a script"})
        assert library.status_code == 201, library.text
        files = [("files", ("p.jpg", jpeg_bytes(1), "image/jpeg"))]
        uploaded = script.post(f"/libraries/{library.json()['id']}/images", files=files)
        assert uploaded.status_code == 200 and uploaded.json()["accepted"] == 1
        target = script.post("/targets", files={"file": ("t.jpg", jpeg_bytes(2), "image/jpeg")})
        assert target.status_code == 201, target.text
