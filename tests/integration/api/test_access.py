"""Authorization: EVERY route of the OpenAPI schema, for every kind of caller.

A table gives, per route, the answer expected for anonymous, a non-member, a team
viewer, editor and owner, and the administrator: 2xx (allowed), 401, 403 (may see but
not change) or 404 (may not see: not even its existence). The test fails if a route is
missing from the table, so a new route cannot be forgotten. Routes that destroy what
they act on get a fresh resource per case.
"""

from __future__ import annotations

import io
import itertools
import json
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

from backend.db.models import Collage, CollagePass, CollageState, Photo, PrintJob
from backend.db.session import create_engine_for, session_factory
from backend.main import create_app
from backend.settings import Settings
from backend.storage import LocalStorage
from tests.integration.api.conftest import PASSWORD, jpeg_bytes, png_bytes, sign_up, token_for

ROLES = ("anonymous", "nonmember", "viewer", "editor", "owner", "admin")
OK = "ok"
_unique = itertools.count(1000)


@dataclass
class World:
    app: Any
    settings: Settings
    clients: dict[str, TestClient]
    ids: dict[str, str] = field(default_factory=dict)

    def call(self, role: str, method: str, path: str, **kwargs):
        client = self.clients[role]
        client.cookies.clear()  # only the token (or nothing) speaks for the caller
        return client.request(method, path, **kwargs)

    def as_(self, role: str) -> TestClient:
        return self.clients[role]


def _client(app, token: str | None) -> TestClient:
    client = TestClient(app)
    client.__enter__()
    client.cookies.clear()
    if token:
        client.headers["Authorization"] = f"Bearer {token}"
    return client


@pytest.fixture(scope="module")
def world(tmp_path_factory) -> Iterator[World]:
    from backend.db.migrate import upgrade

    tmp = tmp_path_factory.mktemp("access")
    url = f"sqlite:///{tmp / 'db.sqlite'}"
    upgrade(url)
    settings = Settings(data_dir=tmp / "data", database_url=url,
                        broker_url=f"sqla+sqlite:///{tmp / 'broker.db'}", sample_library=False,
                        quota_jobs=10_000, max_concurrent_jobs=10_000)
    app = create_app(settings)
    tokens, users = {}, {}
    for role in ROLES[1:]:
        email = "admin@x.org" if role == "admin" else f"{role}@x.org"
        with TestClient(app) as c:
            answer = sign_up(c, email)
            users[role] = answer["user"]
            tokens[role] = token_for(c)
    assert users["admin"]["is_admin"] is False  # signed up second: see below
    clients = {role: _client(app, tokens.get(role)) for role in ROLES}
    w = World(app, settings, clients)
    w.ids.update({f"user_{r}": u["id"] for r, u in users.items()})
    w.ids["emails"] = json.dumps({r: ("admin@x.org" if r == "admin" else f"{r}@x.org")
                                  for r in ROLES[1:]})
    _make_admin(w)
    w.ids["team"] = make_team(w)
    w.ids["other_team"] = clients["nonmember"].post("/teams", json={"name": "Other"}).json()["id"]
    w.ids["library"] = make_library(w)
    w.ids["image"] = make_image(w, w.ids["library"])
    w.ids["collage"], w.ids["target"] = make_finished_collage(w)
    yield w
    for client in clients.values():  # the app's lifespan ends with the last of them
        client.__exit__(None, None, None)


def _make_admin(w: World) -> None:
    """The first account of an install is its administrator; here accounts are made in
    role order, so promote the 'admin' account directly in the database."""
    from backend.db.models import User

    engine = create_engine_for(w.settings.resolved_database_url)
    with session_factory(engine)() as session:
        session.get(User, w.ids["user_admin"]).is_admin = True
        session.get(User, w.ids["user_nonmember"]).is_admin = False
        session.commit()
    engine.dispose()


def accept_invite_to(client: TestClient, team: str) -> None:
    """``client`` accepts its pending invite to ``team``."""
    mine = [i["id"] for i in client.get("/invites").json()["items"] if i["team"]["id"] == team]
    assert len(mine) == 1, mine
    assert client.post(f"/invites/{mine[0]}/accept").status_code == 200


def make_team(w: World) -> str:
    owner = w.as_("owner")
    team = owner.post("/teams", json={"name": f"Team {next(_unique)}"}).json()["id"]
    emails = json.loads(w.ids["emails"])
    for role in ("editor", "viewer"):
        response = owner.post(f"/teams/{team}/invites", json={"email": emails[role],
                                                              "role": role})
        assert response.status_code == 201, response.text
        accept_invite_to(w.as_(role), team)
    return team


def make_library(w: World, team: str | None = None) -> str:
    response = w.as_("editor").post("/libraries", json={"name": f"Lib {next(_unique)}",
                                                        "team_id": team or w.ids["team"]})
    assert response.status_code == 201, response.text
    return response.json()["id"]


def make_image(w: World, library: str) -> str:
    files = [("files", (f"p{next(_unique)}.jpg", jpeg_bytes(next(_unique)), "image/jpeg"))
             for _ in range(2)]
    body = w.as_("editor").post(f"/libraries/{library}/images", files=files).json()
    assert body["accepted"] == 2, body
    image = body["files"][0]["image_id"]
    storage = LocalStorage(w.settings.storage_dir)
    engine = create_engine_for(w.settings.resolved_database_url)
    with session_factory(engine)() as session:  # as if indexed: it has a thumbnail
        session.get(Photo, image).thumbnail_key = storage.put_bytes(jpeg_bytes(1), suffix=".jpg")
        session.commit()
    engine.dispose()
    return image


def make_collage(w: World, library: str | None = None) -> tuple[str, str]:
    response = w.as_("editor").post(
        "/collages", data={"library_id": library or w.ids["library"],
                           "params": json.dumps({"size": 256})},
        files={"target": ("t.jpg", jpeg_bytes(next(_unique)), "image/jpeg")})
    assert response.status_code == 202, response.text
    return response.json()["id"], response.json()["target_id"]


def make_finished_collage(w: World) -> tuple[str, str]:
    """A queued job made finished in the database, with real stored images."""
    from backend import events

    collage_id, target_id = make_collage(w)
    storage = LocalStorage(w.settings.storage_dir)
    png = storage.put_bytes(png_bytes(np.zeros((8, 12, 3), np.uint8)), suffix=".png")
    layers = io.BytesIO()
    np.savez(layers, labels=np.zeros((8, 12), np.int32))
    plan = {"size": [8, 12], "tiles": [], "metrics": {}}
    engine = create_engine_for(w.settings.resolved_database_url)
    with session_factory(engine)() as session:
        job = session.get(Collage, collage_id)
        job.state = CollageState.SUCCEEDED
        job.result_key = job.animation_key = png
        job.plan_key = storage.put_bytes(json.dumps(plan).encode(), suffix=".json")
        job.layers_key = storage.put_bytes(layers.getvalue(), suffix=".npz")
        session.add(CollagePass(collage_id=collage_id, level=0, image_key=png,
                                error_map_key=png, active_key=png, metrics={}))
        session.add(PrintJob(collage_id=collage_id, size=12, state=CollageState.SUCCEEDED,
                             result_key=png))
        jpeg = PrintJob(collage_id=collage_id, size=12, format="jpeg", dpi=300, quality=90,
                        state=CollageState.SUCCEEDED, result_key=png)
        session.add(jpeg)
        session.add(PrintJob(collage_id=collage_id, size=12, format="dzi",
                             state=CollageState.SUCCEEDED, result_key=_pyramid(w, storage)))
        session.flush()
        w.ids["jpeg_print"] = jpeg.id
        events.publish(session, collage_id, events.DoneEvent(urls={}, metrics={}))
        session.commit()
    engine.dispose()
    return collage_id, target_id


def _pyramid(w: World, storage: LocalStorage) -> str:
    """A real deep-zoom pyramid (zip) of an 8 x 12 image, stored."""
    from worker.print_files import Output, save, write_raw

    folder = w.settings.data_dir / "pyramid"
    folder.mkdir(parents=True)
    write_raw(folder / "r.raw", [(0, np.zeros((8, 12, 3), np.uint8))], 8)
    return storage.put_file(save(folder / "r.raw", (8, 12), Output("dzi"), folder),
                            suffix=".zip")


def make_team_with_extra(w: World) -> tuple[str, str]:
    team = make_team(w)
    extra = f"extra{next(_unique)}@x.org"
    with TestClient(w.app) as c:
        user = sign_up(c, extra)["user"]["id"]
        added = w.as_("owner").post(f"/teams/{team}/invites",
                                    json={"email": extra, "role": "viewer"})
        assert added.status_code == 201
        c.headers["X-CSRF-Token"] = c.get("/auth/me").json()["csrf_token"]
        accept_invite_to(c, team)
    return team, user


def make_addressed_invite(w: World, role: str) -> str:
    """An invite to a fresh team of the owner's, addressed to ``role``'s e-mail address.
    The owner cannot invite themselves: theirs is the viewer's (someone else's) invite."""
    addressee = "viewer" if role in ("anonymous", "owner") else role
    owner = w.as_("owner")
    team = owner.post("/teams", json={"name": f"Team {next(_unique)}"}).json()["id"]
    email = json.loads(w.ids["emails"])[addressee]
    assert owner.post(f"/teams/{team}/invites", json={"email": email}).status_code == 201
    return next(i["id"] for i in w.as_(addressee).get("/invites").json()["items"]
                if i["team"]["id"] == team)


def make_offer(w: World) -> str:
    """An outsider's personal library offered to the world's team (pending)."""
    with TestClient(w.app) as outsider:
        sign_up(outsider, f"offerer{next(_unique)}@x.org")
        outsider.headers["X-CSRF-Token"] = outsider.get("/auth/me").json()["csrf_token"]
        library = outsider.post("/libraries", json={"name": "Offered"}).json()["id"]
        offered = outsider.post(f"/libraries/{library}/shares", json={"team_id": w.ids["team"]})
        assert offered.json()["shared_with"][0]["state"] == "pending", offered.text
    return library


def make_invite(w: World) -> str:
    """A link to a fresh team (accepting must not change who belongs to the world's team)."""
    answer = w.as_("owner").post(f"/teams/{make_team(w)}/invites", json={"role": "viewer"})
    return answer.json()["invite"]["token"]


def make_share(w: World) -> tuple[str, str]:
    """A library offered to a team of an outsider (none of the roles belongs to it)."""
    library = make_library(w)
    with TestClient(w.app) as outsider:
        sign_up(outsider, f"outsider{next(_unique)}@x.org")
        csrf = outsider.get("/auth/me").json()["csrf_token"]
        team = outsider.post("/teams", json={"name": "Outside"},
                             headers={"X-CSRF-Token": csrf}).json()["id"]
    assert w.as_("editor").post(f"/libraries/{library}/shares",
                                json={"team_id": team}).status_code == 201
    return library, team


PUBLIC = dict.fromkeys(ROLES, OK)
SIGNED_IN = {"anonymous": 401, **dict.fromkeys(ROLES[1:], OK)}
TEAM_READ = {"anonymous": 401, "nonmember": 404, "viewer": OK, "editor": OK, "owner": OK,
             "admin": OK}
TEAM_MANAGE = {**TEAM_READ, "viewer": 403}  # editors and owners (libraries, photos)
TEAM_OWN = {**TEAM_READ, "viewer": 403, "editor": 403}  # owners (the team itself)

Prepare = Callable[[World, str], tuple[dict[str, str], dict[str, Any]]]


def fixed(**kwargs) -> Prepare:
    """Path parameters from the world's ids (``name="key"``) and request options."""
    options = kwargs.pop("_options", {})

    def prepare(w: World, role: str) -> tuple[dict[str, str], dict[str, Any]]:
        return {k: w.ids[v] for k, v in kwargs.items()}, dict(options)
    return prepare


def _signup(w, role):
    return {}, {"json": {"email": f"new{next(_unique)}@x.org", "password": PASSWORD}}


def _login(w, role):
    return {}, {"json": {"email": "viewer@x.org",
                         "password": w.ids.get("password_viewer", PASSWORD)}}


def _password(w, role):
    """Change the caller's password to a fresh one (and remember it: /auth/login needs it)."""
    current = w.ids.get(f"password_{role}", PASSWORD)
    new = f"{PASSWORD} {next(_unique)}"
    if role != "anonymous":
        w.ids[f"password_{role}"] = new
    return {}, {"json": {"current_password": current, "new_password": new}}


def _own_token(w, role):
    if role == "anonymous":
        return {"token_id": "whatever"}, {}
    token = w.as_(role).post("/tokens", json={"name": "to revoke"}).json()["id"]
    return {"token_id": token}, {}


def _fresh_team(w, role):
    return {"team_id": make_team(w)}, {}


def _member_of_fresh_team(w, role):
    team, extra = make_team_with_extra(w)
    return {"team_id": team, "user_id": extra}, {}


def _transfer(w, role):
    team, extra = make_team_with_extra(w)
    return {"team_id": team}, {"json": {"user_id": extra}}


def _accept(w, role):
    return {}, {"json": {"token": make_invite(w)}}


def _my_invite(w, role):
    return {"invite_id": make_addressed_invite(w, role)}, {}


def _team_invite(w, role):
    answer = w.as_("owner").post(f"/teams/{w.ids['team']}/invites", json={"role": "viewer"})
    return {"team_id": w.ids["team"], "invite_id": answer.json()["invite"]["id"]}, {}


def _offer(w, role):
    return {"team_id": w.ids["team"], "library_id": make_offer(w)}, {}


def _fresh_library(w, role):
    return {"library_id": make_library(w)}, {}


def _fresh_image(w, role):
    library = w.ids["library"]
    return {"library_id": library, "image_id": make_image(w, library)}, {}


def _share(w, role):
    library, team = make_share(w)
    return {"library_id": library, "team_id": team}, {}


def _fresh_queued_collage(w, role):
    return {"collage_id": make_collage(w)[0]}, {}


def _fresh_target(w, role):
    """A target of the editor's used by a queued collage of the team (seen by its members)."""
    collage = make_collage(w)[0]
    return {"target_id": w.as_("editor").get(f"/collages/{collage}").json()["target_id"]}, {}


def _post_collage(w, role):
    return {}, {"json": {"library_id": w.ids["library"], "target_id": w.ids["target"],
                         "params": {"size": 256}}}


def _upload_target(w, role):
    return {}, {"files": {"file": ("t.jpg", jpeg_bytes(next(_unique)), "image/jpeg")}}


def _upload_images(w, role):
    return {"library_id": w.ids["library"]}, {
        "files": [("files", (f"u{next(_unique)}.jpg", jpeg_bytes(next(_unique)), "image/jpeg"))]}


#: (method, path) -> (expected per role, how to fill the path and body)
TABLE: dict[tuple[str, str], tuple[dict[str, Any], Prepare]] = {
    ("GET", "/health"): (PUBLIC, fixed()),
    ("GET", "/params/schema"): (PUBLIC, fixed()),
    ("GET", "/auth/status"): (PUBLIC, fixed()),
    ("POST", "/auth/signup"): (PUBLIC, _signup),
    ("POST", "/auth/login"): (PUBLIC, _login),
    ("POST", "/auth/logout"): (SIGNED_IN, fixed()),
    ("GET", "/auth/me"): (SIGNED_IN, fixed()),
    ("POST", "/auth/password"): (SIGNED_IN, _password),
    # without revoke_tokens: the callers here speak by token
    ("POST", "/auth/logout-everywhere"): (SIGNED_IN, fixed(_options={"json": {}})),
    ("POST", "/tokens"): (SIGNED_IN, fixed(_options={"json": {"name": "t"}})),
    ("GET", "/tokens"): (SIGNED_IN, fixed()),
    ("DELETE", "/tokens/{token_id}"): (SIGNED_IN, _own_token),
    ("POST", "/teams"): (SIGNED_IN, fixed(_options={"json": {"name": "New team"}})),
    ("GET", "/teams"): (SIGNED_IN, fixed()),
    ("GET", "/teams/{team_id}"): (TEAM_READ, fixed(team_id="team")),
    ("PATCH", "/teams/{team_id}"): (TEAM_OWN, fixed(team_id="team",
                                                    _options={"json": {"name": "Renamed"}})),
    ("DELETE", "/teams/{team_id}"): (TEAM_OWN, _fresh_team),
    ("POST", "/teams/{team_id}/invites"): (TEAM_OWN, fixed(
        team_id="team", _options={"json": {"role": "viewer"}})),
    ("POST", "/invites/accept"): (SIGNED_IN, _accept),
    ("GET", "/invites"): (SIGNED_IN, fixed()),
    ("GET", "/teams/{team_id}/invites"): (TEAM_OWN, fixed(team_id="team")),
    ("DELETE", "/teams/{team_id}/invites/{invite_id}"): (TEAM_OWN, _team_invite),
    ("POST", "/invites/{invite_id}/accept"): ({**SIGNED_IN, "owner": 404}, _my_invite),
    ("POST", "/invites/{invite_id}/decline"): ({**SIGNED_IN, "owner": 404}, _my_invite),
    ("GET", "/teams/{team_id}/shares"): (TEAM_READ, fixed(team_id="team")),
    ("POST", "/teams/{team_id}/shares/{library_id}/accept"): (TEAM_OWN, _offer),
    ("PATCH", "/teams/{team_id}/members/{user_id}"): (TEAM_OWN, fixed(
        team_id="team", user_id="user_viewer", _options={"json": {"role": "viewer"}})),
    ("DELETE", "/teams/{team_id}/members/{user_id}"): (TEAM_OWN, _member_of_fresh_team),
    ("POST", "/teams/{team_id}/transfer"): (TEAM_OWN, _transfer),
    ("GET", "/teams/{team_id}/audit"): (TEAM_OWN, fixed(team_id="team")),
    ("POST", "/libraries"): (SIGNED_IN, fixed(_options={"json": {"name": "Mine"}})),
    ("GET", "/libraries"): (SIGNED_IN, fixed()),
    ("GET", "/libraries/{library_id}"): (TEAM_READ, fixed(library_id="library")),
    ("PATCH", "/libraries/{library_id}"): (TEAM_MANAGE, fixed(
        library_id="library", _options={"json": {"name": "Renamed"}})),
    ("DELETE", "/libraries/{library_id}"): (TEAM_MANAGE, _fresh_library),
    ("POST", "/libraries/{library_id}/images"): (TEAM_MANAGE, _upload_images),
    ("GET", "/libraries/{library_id}/images"): (TEAM_READ, fixed(library_id="library")),
    ("GET", "/libraries/{library_id}/images/{image_id}"): (TEAM_READ, fixed(
        library_id="library", image_id="image")),
    ("DELETE", "/libraries/{library_id}/images/{image_id}"): (TEAM_MANAGE, _fresh_image),
    ("GET", "/libraries/{library_id}/images/{image_id}/thumbnail.jpg"): (TEAM_READ, fixed(
        library_id="library", image_id="image")),
    ("GET", "/libraries/{library_id}/images/{image_id}/original"): (TEAM_READ, fixed(
        library_id="library", image_id="image")),
    ("POST", "/libraries/{library_id}/shares"): (TEAM_MANAGE, fixed(
        library_id="library", _options={"json": {"team_id": "x"}})),
    ("DELETE", "/libraries/{library_id}/shares/{team_id}"): (TEAM_MANAGE, _share),
    ("POST", "/targets"): (SIGNED_IN, _upload_target),
    ("GET", "/targets"): (SIGNED_IN, fixed()),
    ("GET", "/targets/{target_id}"): (TEAM_READ, fixed(target_id="target")),
    ("GET", "/targets/{target_id}/image"): (TEAM_READ, fixed(target_id="target")),
    # only who uploaded a target deletes it; the team sees it through its collage (403)
    ("DELETE", "/targets/{target_id}"): ({**TEAM_READ, "viewer": 403, "owner": 403},
                                         _fresh_target),
    ("POST", "/collages"): ({**TEAM_READ}, _post_collage),
    ("GET", "/collages"): (SIGNED_IN, fixed()),
    ("GET", "/collages/{collage_id}"): (TEAM_READ, fixed(collage_id="collage")),
    ("POST", "/collages/{collage_id}/cancel"): (TEAM_MANAGE, _fresh_queued_collage),
    ("DELETE", "/collages/{collage_id}"): (TEAM_MANAGE, _fresh_queued_collage),
    ("GET", "/collages/{collage_id}/target"): (TEAM_READ, fixed(collage_id="collage")),
    ("POST", "/collages/{collage_id}/rerun"): (TEAM_READ, fixed(
        collage_id="collage", _options={"json": {"params": {"levels": 2}}})),
    ("GET", "/collages/{collage_id}/passes/{level}/{kind}.png"): (TEAM_READ, lambda w, r: (
        {"collage_id": w.ids["collage"], "level": "0", "kind": "error"}, {})),
    ("GET", "/collages/{collage_id}/result.png"): (TEAM_READ, fixed(collage_id="collage")),
    ("GET", "/collages/{collage_id}/animation.gif"): (TEAM_READ, fixed(collage_id="collage")),
    ("GET", "/collages/{collage_id}/passes.zip"): (TEAM_READ, fixed(collage_id="collage")),
    ("GET", "/collages/{collage_id}/labels.png"): (TEAM_READ, fixed(collage_id="collage")),
    ("GET", "/collages/{collage_id}/plan"): (TEAM_READ, fixed(collage_id="collage")),
    # a print is a job: only who may change the collage asks for one (not viewers);
    # the world's print of the plan's own size (12 px) is finished, so asking answers it
    ("POST", "/collages/{collage_id}/prints"): (TEAM_MANAGE, fixed(
        collage_id="collage", _options={"json": {"size": 12}})),
    ("GET", "/collages/{collage_id}/prints"): (TEAM_READ, fixed(collage_id="collage")),
    ("GET", "/collages/{collage_id}/prints/{size}.png"): (TEAM_READ, lambda w, r: (
        {"collage_id": w.ids["collage"], "size": "12"}, {})),
    ("GET", "/collages/{collage_id}/prints/{print_id}/file"): (TEAM_READ, fixed(
        collage_id="collage", print_id="jpeg_print")),
    # the deep-zoom pyramid: exactly like the result image (a stranger gets 404)
    ("GET", "/collages/{collage_id}/zoom.dzi"): (TEAM_READ, fixed(collage_id="collage")),
    ("GET", "/collages/{collage_id}/zoom_files/{level}/{col}_{row}.jpg"): (TEAM_READ, lambda w, r: (
        {"collage_id": w.ids["collage"], "level": "4", "col": "0", "row": "0"},
        {"params": {"size": 12}})),
    ("GET", "/collages/{collage_id}/events"): (TEAM_READ, fixed(collage_id="collage")),
}


def _fix_share_body(w: World, role: str, options: dict) -> dict:
    if options.get("json") == {"team_id": "x"}:
        options["json"] = {"team_id": w.ids["other_team"]}
    return options


def test_the_table_covers_every_route_of_the_schema(world: World) -> None:
    schema = world.as_("admin").get("/openapi.json").json()
    routes = {(method.upper(), path) for path, item in schema["paths"].items()
              for method in item}
    assert routes == set(TABLE), {"missing": routes - set(TABLE),
                                  "stale": set(TABLE) - routes}


@pytest.mark.parametrize("route", sorted(TABLE), ids=lambda r: f"{r[0]} {r[1]}")
def test_every_route_answers_each_caller_as_the_policy_says(world: World, route) -> None:
    method, path = route
    expected, prepare = TABLE[route]
    wrong = {}
    for role in ROLES:
        params, options = prepare(world, role)
        options = _fix_share_body(world, role, options)
        response = world.call(role, method, path.format(**params), **options)
        want = expected[role]
        got = response.status_code
        if (want == OK and not 200 <= got < 300) or (want != OK and got != want):
            wrong[role] = (want, got, response.text[:160])
    assert not wrong, wrong
