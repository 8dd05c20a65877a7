"""The API in-process (httpx via Starlette's TestClient) on SQLite and on PostgreSQL.

The broker is a real kombu SQLAlchemy queue in a temporary SQLite file: the
tests read what the API enqueued from it (no worker runs here).
"""

from __future__ import annotations

import io
import sqlite3
import zipfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from fastapi.testclient import TestClient
from PIL import Image

from backend.db.migrate import upgrade
from backend.db.session import create_engine_for, session_factory
from backend.main import create_app
from backend.queue import TaskQueue
from backend.settings import Settings
from backend.storage import LocalStorage
from tests.conftest import synthetic_photo
from worker.context import WorkerContext


@pytest.fixture(params=["sqlite", pytest.param("postgres", marks=pytest.mark.postgres)])
def settings(request: pytest.FixtureRequest, tmp_path: Path) -> Settings:
    if request.param == "sqlite":
        url = f"sqlite:///{tmp_path / 'db.sqlite'}"
    else:
        url = request.getfixturevalue("pg_schema_url")
    upgrade(url)
    return Settings(data_dir=tmp_path / "data", database_url=url,
                    broker_url=f"sqla+sqlite:///{tmp_path / 'broker.db'}",
                    sample_library=False, max_pixels=4_000_000)


PASSWORD = "correct horse battery"

#: Clients a test opened outside a ``with`` block (:func:`opened`): closed after it, so
#: that their app's lifespan ends, its database pool and reconciler with it (left open
#: they outlive the test's database and hold PostgreSQL connections to the end).
_OPENED: list[TestClient] = []


def opened(app) -> TestClient:
    """A TestClient inside ``app``'s lifespan until the end of the test."""
    client = TestClient(app)
    client.__enter__()
    _OPENED.append(client)
    return client


@pytest.fixture(autouse=True)
def _close_opened() -> Iterator[None]:
    yield
    while _OPENED:
        _OPENED.pop().__exit__(None, None, None)


def sign_up(client: TestClient, email: str, **extra) -> dict:
    """Sign up on ``client`` (which keeps the session cookie); returns the answer."""
    response = client.post("/auth/signup", json={"email": email, "password": PASSWORD,
                                                 "name": email.split("@")[0], **extra})
    assert response.status_code == 201, response.text
    return response.json()


def token_for(client: TestClient, **extra) -> str:
    """An API token of the client's signed-in user."""
    csrf = client.get("/auth/me").json()["csrf_token"]
    response = client.post("/tokens", json={"name": "tests", **extra},
                           headers={"X-CSRF-Token": csrf})
    assert response.status_code == 201, response.text
    return response.json()["token"]


def as_token(client: TestClient, token: str) -> TestClient:
    client.cookies.clear()
    client.headers["Authorization"] = f"Bearer {token}"
    return client


@pytest.fixture
def indexer(settings: Settings) -> Iterator[WorkerContext]:
    """What a worker process has, in-process: index_library(indexer, library_id)."""
    engine = create_engine_for(settings.resolved_database_url)
    yield WorkerContext(settings, session_factory(engine), LocalStorage(settings.storage_dir),
                        TaskQueue(settings))
    engine.dispose()


@pytest.fixture
def app(settings: Settings):
    return create_app(settings)


@pytest.fixture
def client(app) -> Iterator[TestClient]:
    """Signed in (by API token) as alice, an ordinary user; the administrator is another."""
    with TestClient(app) as admin:
        sign_up(admin, "admin@example.com")
        with TestClient(app) as test_client:
            sign_up(test_client, "alice@example.com")
            yield as_token(test_client, token_for(test_client))


def queued_tasks(settings: Settings, queue: str) -> int:
    """Messages waiting in ``queue`` of the SQLite broker."""
    path = settings.resolved_broker_url.removeprefix("sqla+sqlite:///")
    if not Path(path).exists():
        return 0
    with sqlite3.connect(path) as db:
        row = db.execute("select count(*) from kombu_message m join kombu_queue q "
                         "on m.queue_id = q.id where q.name = ? and m.visible = 1",
                         (queue,)).fetchone()
    return int(row[0])


def jpeg_bytes(seed: int, size: tuple[int, int] = (96, 128)) -> bytes:
    buffer = io.BytesIO()
    Image.fromarray(synthetic_photo(*size, seed=seed)).save(buffer, "JPEG", quality=90)
    return buffer.getvalue()


def png_bytes(pixels: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    Image.fromarray(pixels).save(buffer, "PNG")
    return buffer.getvalue()


def zip_bytes(members: dict[str, bytes]) -> bytes:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as archive:
        for name, data in members.items():
            archive.writestr(name, data)
    return buffer.getvalue()


@pytest.fixture
def library_id(client: TestClient) -> str:
    return client.post("/libraries", json={"name": "Holidays"}).json()["id"]


@pytest.fixture
def photos_uploaded(client: TestClient, library_id: str) -> str:
    files = [("files", (f"p{i}.jpg", jpeg_bytes(i), "image/jpeg")) for i in range(4)]
    assert client.post(f"/libraries/{library_id}/images", files=files).status_code == 200
    return library_id
