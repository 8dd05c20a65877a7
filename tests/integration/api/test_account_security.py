"""Issue 13's account items through the API, on SQLite and PostgreSQL: tokens cannot
make stronger or longer-lived tokens, X-Forwarded-For only from trusted proxies, the
password policy, changing one's password and signing out everywhere."""

from __future__ import annotations

import ipaddress
from datetime import UTC, datetime, timedelta

import pytest
from fastapi.testclient import TestClient

from backend.settings import Settings
from tests.integration.api.conftest import PASSWORD, as_token, sign_up, token_for
from tests.integration.api.test_accounts import csrf, new_client
from tests.integration.api.test_libraries import error_of


def _expiry(answer) -> datetime:
    return datetime.fromisoformat(answer.json()["expires_at"])


def test_an_expiring_token_cannot_create_one_that_outlives_it(app) -> None:
    owner = new_client(app)
    sign_up(owner, "t@example.com")
    week = as_token(new_client(app), token_for(owner, expires_in_days=7))
    for body in ({"name": "forever"}, {"name": "longer", "expires_in_days": 7},
                 {"name": "much longer", "expires_in_days": 365}):
        refused = week.post("/tokens", json=body)
        assert refused.status_code == 403, (body, refused.text)
        assert error_of(refused)["code"] == "token_exceeds_parent"
        assert "at most 6 days" in error_of(refused)["message"]
    shorter = week.post("/tokens", json={"name": "shorter", "expires_in_days": 6})
    assert shorter.status_code == 201
    parent = min(t["expires_at"] for t in owner.get("/tokens").json()["items"]
                 if t["name"] == "tests")
    assert _expiry(shorter) <= datetime.fromisoformat(parent)
    # a child of the child is bounded by it in turn
    child = as_token(new_client(app), shorter.json()["token"])
    assert child.post("/tokens", json={"name": "x", "expires_in_days": 6}).status_code == 403
    assert child.post("/tokens", json={"name": "x", "expires_in_days": 5}).status_code == 201


def test_a_lasting_token_and_a_session_may_create_any_token(app) -> None:
    owner = new_client(app)
    sign_up(owner, "u@example.com")
    lasting = as_token(new_client(app), token_for(owner))
    for body in ({"name": "a"}, {"name": "b", "read_only": True, "expires_in_days": 3650}):
        assert lasting.post("/tokens", json=body).status_code == 201
    made = owner.post("/tokens", json={"name": "c"}, headers=csrf(owner))
    assert made.status_code == 201 and made.json()["expires_at"] is None


def test_a_read_only_token_creates_no_token(app) -> None:
    owner = new_client(app)
    sign_up(owner, "r@example.com")
    reader = as_token(new_client(app), token_for(owner, read_only=True))
    for body in ({"name": "rw"}, {"name": "ro", "read_only": True}):
        refused = reader.post("/tokens", json=body)
        assert refused.status_code == 403 and error_of(refused)["code"] == "read_only_token"
    assert len(owner.get("/tokens").json()["items"]) == 1


def _wrong_logins(client: TestClient, count: int, forwarded: list[str]) -> list[int]:
    return [client.post("/auth/login", json={"email": f"ghost{i}@example.com",
                                             "password": "not it at all"},
                        headers={"X-Forwarded-For": forwarded[i % len(forwarded)]}
                        ).status_code for i in range(count)]


def test_x_forwarded_for_is_ignored_from_an_untrusted_peer(settings: Settings, app) -> None:
    settings.login_attempts_per_address = 3
    with TestClient(app, client=("192.0.2.50", 40000)) as client:
        # a new made-up address each time does not escape the per-address limit
        codes = _wrong_logins(client, 5, [f"203.0.113.{i}" for i in range(1, 6)])
    assert codes == [401, 401, 401, 429, 429]


def test_x_forwarded_for_names_the_client_behind_a_trusted_proxy(settings: Settings,
                                                                 app) -> None:
    settings.login_attempts_per_address = 3
    settings.trusted_proxies = (ipaddress.ip_network("10.0.0.0/8"),)
    sign_up(new_client(app), "behind@example.com")
    with TestClient(app, client=("10.0.0.2", 40000)) as proxy:
        # the proxy appends the client's address; what a client wrote on the left is not it
        assert _wrong_logins(proxy, 4, ["1.1.1.1, 203.0.113.7", "8.8.8.8, 203.0.113.7"]) == [
            401, 401, 401, 429]
        right = {"email": "behind@example.com", "password": PASSWORD}
        limited = proxy.post("/auth/login", json=right,
                             headers={"X-Forwarded-For": "203.0.113.7"})
        other = proxy.post("/auth/login", json=right, headers={"X-Forwarded-For": "203.0.113.8"})
    assert limited.status_code == 429
    assert other.status_code == 200


@pytest.mark.parametrize(("password", "reason"), [
    (" " * 10, "too_short"), ("  short   pw  "[:9].center(20), "too_short"),
    ("x" * 12, "repeated"), ("w@example.com", "personal"), ("Wilma Weak", "personal"),
    ("password123", "common"), ("qwertzuiop", "guessable"),
])
def test_sign_up_refuses_trivially_weak_passwords_and_says_why(app, password: str,
                                                               reason: str) -> None:
    client = new_client(app)
    answer = client.post("/auth/signup", json={"email": "w@example.com", "password": password,
                                               "name": "Wilma Weak"})
    assert answer.status_code == 422, answer.text
    error = error_of(answer)
    assert error["code"] == "weak_password"
    assert error["details"] == {"field": "password", "reason": reason}
    assert client.get("/auth/status").json()["has_users"] is False


def _login(app, email: str, password: str):
    return new_client(app).post("/auth/login", json={"email": email, "password": password})


def test_changing_the_password_needs_the_current_one_and_ends_other_sessions(
        settings: Settings, app) -> None:
    here = new_client(app)
    sign_up(here, "p@example.com")
    elsewhere = new_client(app)
    assert elsewhere.post("/auth/login", json={"email": "p@example.com",
                                               "password": PASSWORD}).status_code == 200
    script = as_token(new_client(app), token_for(here))
    new = "a brand new passphrase"
    wrong = here.post("/auth/password", json={"current_password": "not the one at all",
                                              "new_password": new}, headers=csrf(here))
    assert wrong.status_code == 403 and error_of(wrong)["details"]["field"] == "current_password"
    weak = here.post("/auth/password", json={"current_password": PASSWORD,
                                             "new_password": "1234567890"}, headers=csrf(here))
    assert weak.status_code == 422
    assert error_of(weak)["details"] == {"field": "new_password", "reason": "common"}
    same = here.post("/auth/password", json={"current_password": PASSWORD,
                                             "new_password": PASSWORD}, headers=csrf(here))
    assert same.status_code == 422
    done = here.post("/auth/password", json={"current_password": PASSWORD,
                                             "new_password": new}, headers=csrf(here))
    assert done.status_code == 204, done.text
    assert here.get("/auth/me").status_code == 200  # this session stays
    assert elsewhere.get("/auth/me").status_code == 401  # the others end
    assert script.get("/auth/me").status_code == 200  # tokens are not sessions
    assert _login(app, "p@example.com", PASSWORD).status_code == 401
    assert _login(app, "p@example.com", new).status_code == 200


def test_wrong_current_passwords_count_against_the_log_in_limit(settings: Settings,
                                                                app) -> None:
    settings.login_attempts_per_account = 3
    here = new_client(app)
    sign_up(here, "g@example.com")
    codes = [here.post("/auth/password", json={"current_password": f"guess number {i}",
                                               "new_password": "a brand new passphrase"},
                       headers=csrf(here)).status_code for i in range(4)]
    assert codes == [403, 403, 403, 429]
    assert _login(app, "g@example.com", PASSWORD).status_code == 429


def test_signing_out_everywhere_ends_every_session_and_on_request_every_token(app) -> None:
    here = new_client(app)
    sign_up(here, "e@example.com")
    elsewhere = new_client(app)
    elsewhere.post("/auth/login", json={"email": "e@example.com", "password": PASSWORD})
    tokens = [as_token(new_client(app), token_for(here)) for _ in range(2)]
    out = here.post("/auth/logout-everywhere", headers=csrf(here))
    assert out.status_code == 200 and out.json() == {"sessions_ended": 2, "tokens_revoked": 0}
    assert here.get("/auth/me").status_code == 401
    assert elsewhere.get("/auth/me").status_code == 401
    assert all(t.get("/auth/me").status_code == 200 for t in tokens)
    revoked = tokens[0].post("/auth/logout-everywhere", json={"revoke_tokens": True})
    assert revoked.json() == {"sessions_ended": 0, "tokens_revoked": 2}
    assert [t.get("/auth/me").status_code for t in tokens] == [401, 401]
    assert _login(app, "e@example.com", PASSWORD).status_code == 200  # the password stays


def test_an_expired_parent_limit_is_checked_against_the_clock(app, settings: Settings) -> None:
    """A token that expires in less than a day can create no token at all."""
    from backend.db.models import ApiToken
    from backend.db.session import create_engine_for, session_factory

    owner = new_client(app)
    sign_up(owner, "c@example.com")
    brief = as_token(new_client(app), token_for(owner, expires_in_days=1))
    engine = create_engine_for(settings.resolved_database_url)
    with session_factory(engine)() as session:
        row = session.query(ApiToken).one()
        row.expires_at = datetime.now(UTC) + timedelta(hours=5)
        session.commit()
    engine.dispose()
    refused = brief.post("/tokens", json={"name": "x", "expires_in_days": 1})
    assert refused.status_code == 403
    assert "none: it expires in less than a day" in error_of(refused)["message"]


def test_the_longest_password_allowed_is_accepted(app) -> None:
    """zxcvbn scores at most 72 characters: a 1024-character password is not a 500."""
    client = new_client(app)
    long = ("a fine passphrase " * 57)[:1024]
    assert client.post("/auth/signup", json={"email": "l@example.com",
                                             "password": long}).status_code == 201
    assert _login(app, "l@example.com", long).status_code == 200
