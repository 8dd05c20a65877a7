"""Fuzzing the HTTP API from its own OpenAPI schema (schemathesis, in-process over ASGI).

Every operation of ``/openapi.json`` gets requests that fit its schema and
requests that do not, sent as an ordinary user with a Bearer token who owns a
library with photos, a target, a (cancelled) collage and a team: half the time a
path parameter names one of them, so the routes behind the 404s run too. The
property: no 5xx, and every response is one the schema declares (status code,
content type, body schema, headers). Derandomized, so CI runs the same
requests every time; the regression tests below pin what the fuzzer found.
"""

from __future__ import annotations

import json

import pytest
import schemathesis
from fastapi.testclient import TestClient
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from schemathesis import checks

from tests.integration.api.conftest import as_token, jpeg_bytes, sign_up, token_for
from tests.integration.api.test_collages import post_collage, read_events
from tests.integration.api.test_libraries import error_of

#: Requests per database, spread over the operations (valid and invalid ones).
EXAMPLES = 600
#: What every response must satisfy. Left out: positive_data_acceptance (a request the schema
#: allows may still be refused for what it cannot say, "a real photo") and
#: negative_data_rejection (pydantic takes 0.0 for false and "7" for 7, as forms need).
CHECKS = [checks.not_a_server_error, checks.status_code_conformance,
          checks.content_type_conformance, checks.response_schema_conformance,
          checks.response_headers_conformance]


@pytest.fixture
def real_ids(app) -> dict[str, str | int]:
    """What alice owns, by the name of the path parameter that addresses it; her token."""
    with TestClient(app) as admin:
        sign_up(admin, "admin@example.com")
    with TestClient(app) as client:
        alice = sign_up(client, "alice@example.com")
        as_token(client, token_for(client))
        library = client.post("/libraries", json={"name": "Fuzzed"}).json()["id"]
        files = [("files", (f"p{i}.jpg", jpeg_bytes(i), "image/jpeg")) for i in range(3)]
        uploaded = client.post(f"/libraries/{library}/images", files=files).json()
        collage = post_collage(client, library).json()
        # cancelled: no worker runs here, and the event stream of a job ends with the job
        assert client.post(collage["urls"]["cancel"]).status_code == 200
        team = client.post("/teams", json={"name": "Fuzzers"}).json()["id"]
    return {"library_id": library, "image_id": uploaded["files"][0]["image_id"],
            "collage_id": collage["id"], "target_id": collage["target_id"],
            "team_id": team, "user_id": alice["user"]["id"], "level": 1,
            "kind": "collage", "authorization": client.headers["Authorization"]}


@pytest.fixture
def api_schema(app, real_ids: dict[str, str | int]) -> schemathesis.BaseSchema:
    schema = schemathesis.openapi.from_asgi("/openapi.json", app)
    schema.config.update(headers={"Authorization": real_ids["authorization"]})

    @schema.hook("flatmap_path_parameters")
    def sometimes_real(context: schemathesis.HookContext, path_parameters: dict | None):
        if not path_parameters or context.operation.method.upper() == "DELETE":
            return st.just(path_parameters)  # deleting what is real would end the rest
        return st.fixed_dictionaries({
            name: st.sampled_from([value, real_ids[name]]) if name in real_ids else st.just(value)
            for name, value in path_parameters.items()})

    return schema


def test_no_request_makes_a_server_error_or_an_undeclared_response(
    api_schema: schemathesis.BaseSchema,
) -> None:
    requests = st.one_of(api_schema.as_strategy(mode) for mode in schemathesis.GenerationMode)

    # no deadline: a loaded machine is slow, not wrong (pytest-timeout catches a hang)
    @settings(max_examples=EXAMPLES, deadline=None, derandomize=True,
              database=None, suppress_health_check=list(HealthCheck))
    @given(case=requests)
    def fuzz(case: schemathesis.Case) -> None:
        case.call_and_validate(checks=CHECKS)

    fuzz()


# -------------------------------------------------------------- what the fuzzer found


def _multipart(field: str, filename: bytes, data: bytes) -> tuple[bytes, dict[str, str]]:
    """A one-file multipart body whose file name is sent byte for byte (httpx would escape it)."""
    body = (b"--fz\r\nContent-Disposition: form-data; name=\"" + field.encode()
            + b"\"; filename=\"" + filename + b"\"\r\nContent-Type: image/jpeg\r\n\r\n"
            + data + b"\r\n--fz--\r\n")
    return body, {"Content-Type": "multipart/form-data; boundary=fz"}


def test_text_with_nul_is_refused_naming_the_field(client: TestClient,
                                                   photos_uploaded: str) -> None:
    """PostgreSQL cannot store NUL in text: it was a 500 from any path, query or body."""
    refused = {
        "library_id": client.get("/libraries/a%00b"),
        "team_id": client.get("/libraries", params={"team_id": "\x00"}),
        "name": client.post("/libraries", json={"name": "Sum\x00mer"}),
        "user_id": client.post("/teams/x/transfer", json={"user_id": "\x00"}),
        "params": client.post("/collages", json={"library_id": photos_uploaded,
                                                 "params": {"size\x00": 256}}),
    }
    for field, response in refused.items():
        assert response.status_code == 422, (field, response.text)
        assert error_of(response)["details"]["field"] == field
        assert "NUL" in error_of(response)["message"]
    form = client.post("/collages", data={"library_id": "\x00", "params": json.dumps({})},
                       files={"target": ("t.jpg", jpeg_bytes(1), "image/jpeg")})
    assert form.status_code == 422 and error_of(form)["details"]["field"] == "library_id"


def test_file_names_with_control_characters_are_kept_readable(client: TestClient,
                                                              library_id: str) -> None:
    body, headers = _multipart("files", b"sun\x00set\x07.jpg", jpeg_bytes(3))
    upload = client.post(f"/libraries/{library_id}/images", content=body, headers=headers)
    answer = upload.json()["files"][0]
    assert (answer["name"], answer["status"]) == ("sun\ufffdset\ufffd.jpg", "accepted")
    body, headers = _multipart("file", b"\x00target\x1b.jpg", jpeg_bytes(4))
    target = client.post("/targets", content=body, headers=headers)
    assert target.status_code == 201 and target.json()["name"] == "\ufffdtarget\ufffd.jpg"


def test_integers_beyond_the_database_columns_are_refused(client: TestClient,
                                                         photos_uploaded: str) -> None:
    """A 30-digit offset was a 500 (PostgreSQL bigint out of range, SQLite OverflowError)."""
    for url in ("/libraries", "/collages", "/targets", f"/libraries/{photos_uploaded}/images"):
        response = client.get(url, params={"offset": 10**30})
        assert response.status_code == 422, url
        assert error_of(response)["details"]["field"] == "offset"
    assert client.get("/libraries", params={"offset": 2**31 - 1}).status_code == 200
    job = post_collage(client, photos_uploaded).json()
    # a print's size in the path (PostgreSQL: integer out of range)
    too_big = client.get(f"/collages/{job['id']}/prints/{2**44}.png")
    assert too_big.status_code == 422 and error_of(too_big)["details"]["field"] == "size"
    assert client.get(f"/collages/{job['id']}/prints/{2**31 - 1}.png").status_code == 404
    events = f"/collages/{job['id']}/events"
    assert client.get(events, params={"last_event_id": 2**40}).status_code == 422
    client.post(job["urls"]["cancel"])  # the stream ends with the job's last event
    # a Last-Event-ID that cannot be ours (a 20-digit id, a superscript two) is ignored
    for header in (b"99999999999999999999", b"\xb2"):
        assert [e[1] for e in read_events(client, events, **{"Last-Event-ID": header})] == [
            "state", "cancelled"]


def test_quotas_beyond_the_database_columns_are_refused(app) -> None:
    with TestClient(app) as admin:
        sign_up(admin, "admin@example.com")  # the first account: the administrator
        csrf = {"X-CSRF-Token": admin.get("/auth/me").json()["csrf_token"]}
        team = admin.post("/teams", json={"name": "Big"}, headers=csrf).json()["id"]
        for field, value in (("max_photos", 2**31), ("max_storage_bytes", 2**63),
                             ("max_concurrent_jobs", -1)):
            response = admin.patch(f"/teams/{team}", json={field: value}, headers=csrf)
            assert response.status_code == 422, (field, response.text)
            assert error_of(response)["details"]["field"] == field
        fine = admin.patch(f"/teams/{team}", json={"max_photos": 2**31 - 1}, headers=csrf)
        assert fine.status_code == 200
