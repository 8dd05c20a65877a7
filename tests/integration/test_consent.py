"""Issue 13, findings 5 and 6 (invites): nothing lands in a team without its consent.

Against a live ``photocollage serve`` (on SQLite, and on PostgreSQL in a throwaway
schema), each attack as a hostile user would make it, and its refusal:

- an outsider shares a library *into* team A: only an offer, invisible in A until one
  of A's owners accepts it; A's owners decline or remove it (204), its members may not;
- the sharer does not see the collages A's members make from it;
- inviting an existing account by e-mail makes a pending invite, not a member, and the
  answer is the same (status, body, time) whether or not the address has an account.
"""

from __future__ import annotations

import contextlib
import itertools
import json
import os
import signal
import time
from collections.abc import Iterator

import httpx
import pytest

from tests.integration.api.conftest import PASSWORD, jpeg_bytes
from tests.integration.workers import free_port, start_serve, wait_serve_up

_unique = itertools.count(1)


class Person:
    """One account on the served app, signed in by its session cookie."""

    def __init__(self, base: str, email: str) -> None:
        self.email = email
        self.http = httpx.Client(base_url=base, timeout=30)
        answer = self.http.post("/auth/signup", json={"email": email, "password": PASSWORD,
                                                      "name": email.split("@")[0]})
        assert answer.status_code == 201, answer.text
        self.id = answer.json()["user"]["id"]
        self.http.headers["X-CSRF-Token"] = answer.json()["csrf_token"]

    def team(self, name: str) -> str:
        answer = self.http.post("/teams", json={"name": name})
        assert answer.status_code == 201, answer.text
        return answer.json()["id"]

    def library(self, name: str, team: str | None = None, photos: int = 0) -> str:
        answer = self.http.post("/libraries", json={"name": name, "team_id": team})
        assert answer.status_code == 201, answer.text
        library = answer.json()["id"]
        if photos:
            files = [("files", (f"p{i}.jpg", jpeg_bytes(next(_unique)), "image/jpeg"))
                     for i in range(photos)]
            uploaded = self.http.post(f"/libraries/{library}/images", files=files)
            assert uploaded.is_success and uploaded.json()["accepted"] == photos, uploaded.text
        return library

    def invites(self) -> list[dict]:
        return self.http.get("/invites").json()["items"]

    def join(self, owner: Person, team: str, role: str = "viewer") -> None:
        """``owner`` invites me by e-mail and I accept."""
        assert owner.http.post(f"/teams/{team}/invites",
                               json={"email": self.email, "role": role}).status_code == 201
        (mine,) = [i for i in self.invites() if i["team"]["id"] == team]
        assert self.http.post(f"/invites/{mine['id']}/accept").status_code == 200


class Served:
    def __init__(self, base: str) -> None:
        self.base = base

    def person(self, who: str) -> Person:
        return Person(self.base, f"{who}{next(_unique)}@x.org")


@contextlib.contextmanager
def _database(kind: str, request: pytest.FixtureRequest) -> Iterator[dict[str, str]]:
    if kind == "sqlite":
        yield {}
        return
    from tests.integration.conftest import throwaway_schema

    with throwaway_schema(request.getfixturevalue("database_url")) as url:
        yield {"database_url": url}


@pytest.fixture(scope="module",
                params=["sqlite", pytest.param("postgres", marks=pytest.mark.postgres)])
def served(request: pytest.FixtureRequest, tmp_path_factory) -> Iterator[Served]:
    tmp = tmp_path_factory.mktemp(f"consent-{request.param}")
    port, log = free_port(), tmp / "serve.log"
    with _database(request.param, request) as env:
        process = start_serve(tmp / "data", port, log, sample_library="false", **env)
        base = f"http://127.0.0.1:{port}"

        try:
            wait_serve_up(process, base, log, timeout=90)
            Person(base, "admin@x.org")  # the first account is the administrator
            yield Served(base)
        finally:
            if process.poll() is None:
                os.killpg(process.pid, signal.SIGKILL)
                process.wait(timeout=30)


def _shared_with(person: Person, library: str) -> list[dict]:
    return person.http.get(f"/libraries/{library}").json()["shared_with"]


def test_an_outsider_can_only_offer_a_share_that_the_teams_owner_accepts(served) -> None:
    owner, viewer, editor, outsider = (served.person(w) for w in
                                       ("owner", "viewer", "editor", "outsider"))
    team = owner.team("A")
    viewer.join(owner, team, "viewer")
    editor.join(owner, team, "editor")
    library = outsider.library("Unasked", photos=2)
    offered = outsider.http.post(f"/libraries/{library}/shares", json={"team_id": team})
    assert offered.status_code == 201
    assert offered.json()["shared_with"] == [{"id": team, "name": "A", "state": "pending"}]
    # not in the team until accepted: not readable, not listed, not usable
    for member in (viewer, editor, owner):
        assert member.http.get(f"/libraries/{library}").status_code == 404
        assert library not in [lib["id"] for lib in member.http.get(
            "/libraries", params={"team_id": team}).json()["items"]]
    made = viewer.http.post("/collages", data={"library_id": library, "params": "{}"},
                            files={"target": ("t.jpg", jpeg_bytes(1), "image/jpeg")})
    assert made.status_code == 404
    # only the team's owners see the offer, and only they accept it
    assert viewer.http.get(f"/teams/{team}/shares").json()["items"] == []
    (offer,) = owner.http.get(f"/teams/{team}/shares").json()["items"]
    assert (offer["library"]["id"], offer["state"]) == (library, "pending")
    assert offer["offered_by"]["id"] == outsider.id
    accept = f"/teams/{team}/shares/{library}/accept"
    assert viewer.http.post(accept).status_code == 403
    assert editor.http.post(accept).status_code == 403
    assert outsider.http.post(accept).status_code == 404  # not a member of A
    accepted = owner.http.post(accept)
    assert accepted.status_code == 200 and accepted.json()["state"] == "active"
    assert viewer.http.get(f"/libraries/{library}").status_code == 200
    assert _shared_with(outsider, library)[0]["state"] == "active"
    # a second offer, declined: gone on both sides
    other = outsider.library("Declined")
    outsider.http.post(f"/libraries/{other}/shares", json={"team_id": team})
    assert owner.http.delete(f"/libraries/{other}/shares/{team}").status_code == 204
    assert _shared_with(outsider, other) == []
    assert [s["library"]["id"] for s in owner.http.get(f"/teams/{team}/shares").json()[
        "items"]] == [library]
    # a third, withdrawn by the sharer before A answered
    third = outsider.library("Withdrawn")
    outsider.http.post(f"/libraries/{third}/shares", json={"team_id": team})
    assert outsider.http.delete(f"/libraries/{third}/shares/{team}").status_code == 204
    assert len(owner.http.get(f"/teams/{team}/shares").json()["items"]) == 1
    audit = [e["action"] for e in owner.http.get(f"/teams/{team}/audit").json()["items"]]
    for action in ("library.share_offered_with_us", "library.share_accepted",
                   "library.share_declined", "library.share_withdrawn"):
        assert action in audit, audit


def test_an_editor_of_the_team_shares_at_once_a_viewer_only_offers(served) -> None:
    owner, viewer, editor = (served.person(w) for w in ("owner", "viewer", "editor"))
    team = owner.team("A")
    viewer.join(owner, team, "viewer")
    editor.join(owner, team, "editor")
    mine = editor.library("Editor's")
    assert editor.http.post(f"/libraries/{mine}/shares",
                            json={"team_id": team}).json()["shared_with"][0]["state"] == "active"
    assert viewer.http.get(f"/libraries/{mine}").status_code == 200
    theirs = viewer.library("Viewer's")
    assert viewer.http.post(f"/libraries/{theirs}/shares",
                            json={"team_id": team}).json()["shared_with"][0]["state"] == "pending"
    assert editor.http.get(f"/libraries/{theirs}").status_code == 404


def test_the_receiving_teams_owner_removes_a_share_and_its_members_cannot(served) -> None:
    owner, viewer, outsider = (served.person(w) for w in ("owner", "viewer", "outsider"))
    team = owner.team("A")
    viewer.join(owner, team)
    stranger_team = outsider.team("B")
    library = outsider.library("B's", team=stranger_team)
    outsider.http.post(f"/libraries/{library}/shares", json={"team_id": team})
    owner.http.post(f"/teams/{team}/shares/{library}/accept")
    assert viewer.http.get(f"/libraries/{library}").status_code == 200
    # a member who sees the library may not remove it; a stranger sees nothing
    assert viewer.http.delete(f"/libraries/{library}/shares/{team}").status_code == 403
    assert served.person("nobody").http.delete(
        f"/libraries/{library}/shares/{team}").status_code == 404
    # the owner of A may remove a share into A, not one into another team
    assert owner.http.delete(f"/libraries/{library}/shares/{stranger_team}").status_code == 404
    assert owner.http.delete(f"/libraries/{library}/shares/{team}").status_code == 204
    assert viewer.http.get(f"/libraries/{library}").status_code == 404
    assert owner.http.get(f"/libraries/{library}").status_code == 404
    assert _shared_with(outsider, library) == []
    audit = [e["action"] for e in owner.http.get(f"/teams/{team}/audit").json()["items"]]
    assert "library.unshared" in audit and "library.share_accepted" in audit


def test_the_sharer_does_not_see_what_the_receiving_team_makes(served) -> None:
    owner, viewer, sharer, sharers_mate = (served.person(w) for w in
                                           ("owner", "viewer", "sharer", "mate"))
    team = owner.team("A")
    viewer.join(owner, team)
    team_b = sharer.team("B")
    sharers_mate.join(sharer, team_b, "editor")
    library = sharer.library("B's photos", team=team_b, photos=3)
    sharer.http.post(f"/libraries/{library}/shares", json={"team_id": team})
    owner.http.post(f"/teams/{team}/shares/{library}/accept")
    made = viewer.http.post("/collages", data={"library_id": library,
                                               "params": json.dumps({"size": 256})},
                            files={"target": ("t.jpg", jpeg_bytes(7), "image/jpeg")})
    assert made.status_code == 202, made.text
    job = made.json()
    # A's members see it (it was made in A) ...
    assert owner.http.get(f"/collages/{job['id']}").status_code == 200
    assert job["id"] in [c["id"] for c in owner.http.get("/collages").json()["items"]]
    # ... the library's side does not: not the collage, its events, nor the target
    for outside in (sharer, sharers_mate):
        for url in (f"/collages/{job['id']}", f"/collages/{job['id']}/events",
                    f"/targets/{job['target_id']}", f"/targets/{job['target_id']}/image"):
            assert outside.http.get(url).status_code == 404, url
        assert outside.http.get("/collages").json()["total"] == 0
        assert outside.http.post(f"/collages/{job['id']}/cancel").status_code == 404
    # unless the policy lets them already: the sharer joins A, and now sees it
    sharer.join(owner, team)
    assert sharer.http.get(f"/collages/{job['id']}").status_code == 200


def test_an_invite_by_email_waits_for_the_addressee(served) -> None:
    owner, invitee, someone = (served.person(w) for w in ("owner", "invitee", "someone"))
    team = owner.team("A")
    answer = owner.http.post(f"/teams/{team}/invites",
                             json={"email": invitee.email.upper(), "role": "editor"})
    assert answer.status_code == 201
    assert invitee.id not in [m["user"]["id"] for m in owner.http.get(
        f"/teams/{team}").json()["members"]]
    assert invitee.http.get(f"/teams/{team}").status_code == 404
    (pending,) = invitee.invites()
    assert (pending["team"]["id"], pending["role"]) == (team, "editor")
    assert pending["invited_by"]["id"] == owner.id
    # nobody else sees or answers it
    assert someone.invites() == []
    assert someone.http.post(f"/invites/{pending['id']}/accept").status_code == 404
    assert someone.http.post(f"/invites/{pending['id']}/decline").status_code == 404
    # declined: gone, still not a member; invited again and accepted: a member
    assert invitee.http.post(f"/invites/{pending['id']}/decline").status_code == 204
    assert invitee.invites() == []
    assert invitee.http.get(f"/teams/{team}").status_code == 404
    owner.http.post(f"/teams/{team}/invites", json={"email": invitee.email, "role": "viewer"})
    (again,) = invitee.invites()
    joined = invitee.http.post(f"/invites/{again['id']}/accept")
    assert joined.status_code == 200 and joined.json()["team"]["role"] == "viewer"
    assert invitee.http.get(f"/teams/{team}").json()["role"] == "viewer"
    assert invitee.http.post(f"/invites/{again['id']}/accept").status_code == 404  # used
    taken = owner.http.post(f"/teams/{team}/invites", json={"email": invitee.email})
    assert taken.status_code == 409  # a member already, as the member list shows
    # an address without an account: the invite waits for whoever signs up with it
    email = f"later{next(_unique)}@x.org"
    owner.http.post(f"/teams/{team}/invites", json={"email": email})
    later = Person(served.base, email)
    assert [i["team"]["id"] for i in later.invites()] == [team]


def _invite_answer(owner: Person, team: str, email: str) -> tuple[int, dict, float]:
    start = time.perf_counter()
    answer = owner.http.post(f"/teams/{team}/invites", json={"email": email})
    return answer.status_code, answer.json(), time.perf_counter() - start


def _shape(body: dict, email: str) -> str:
    """The body with the address (the caller's own input) and the date blanked."""
    invite = {**body["invite"], "email": "*", "expires_at": "*", "id": "*"}
    assert body["invite"]["email"] == email
    return json.dumps({**body, "invite": invite}, sort_keys=True)


def test_the_invite_answer_tells_nothing_about_the_address(served) -> None:
    """Same status and body shape for addresses with and without an account (that the
    same statements run, so timing tells nothing either, is
    tests/unit/backend/services/test_invites.py; timings belong in benchmarks)."""
    owner = served.person("owner")
    team = owner.team("A")
    known = [served.person("known").email for _ in range(4)]
    unknown = [f"unknown{next(_unique)}@x.org" for _ in range(4)]
    shapes = set()
    for mine, theirs in zip(known, unknown, strict=True):
        for email in (mine, theirs):
            status, body, _seconds = _invite_answer(owner, team, email)
            assert status == 201, body
            shapes.add(_shape(body, email))
    assert len(shapes) == 1, shapes


def test_an_owner_revokes_an_open_invite(served) -> None:
    owner, editor = served.person("owner"), served.person("editor")
    team = owner.team("A")
    editor.join(owner, team, "editor")
    email = f"mistyped{next(_unique)}@x.org"
    addressed = owner.http.post(f"/teams/{team}/invites", json={"email": email}).json()
    link = owner.http.post(f"/teams/{team}/invites", json={"role": "viewer"}).json()
    listed = owner.http.get(f"/teams/{team}/invites").json()["items"]
    assert {(i["id"], i["email"]) for i in listed} == {(addressed["invite"]["id"], email),
                                                       (link["invite"]["id"], None)}
    assert editor.http.get(f"/teams/{team}/invites").status_code == 403
    for invite in (addressed, link):
        url = f"/teams/{team}/invites/{invite['invite']['id']}"
        assert editor.http.delete(url).status_code == 403
        assert owner.http.delete(url).status_code == 204
        assert owner.http.delete(url).status_code == 404
    assert owner.http.get(f"/teams/{team}/invites").json()["items"] == []
    later = Person(served.base, email)
    assert later.invites() == []
    joined = later.http.post("/invites/accept", json={"token": link["invite"]["token"]})
    assert joined.status_code == 404
