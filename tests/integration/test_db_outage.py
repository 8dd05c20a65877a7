"""The database goes away under a running API and comes back: while it is away the
API answers 503 with Retry-After (not 500, not a hang), and it recovers by
itself, with no restart, as soon as PostgreSQL answers again.

The outage is a real one on the wire: the API reaches PostgreSQL through a TCP
relay that the test cuts (every open connection reset, new ones refused) and
puts back, as a database restart or a network blip does."""

from __future__ import annotations

import contextlib
import socket
import threading

import pytest
from fastapi.testclient import TestClient
from sqlalchemy.engine import make_url

from backend.db.migrate import upgrade
from backend.main import create_app
from backend.settings import Settings
from tests.integration.api.conftest import as_token, sign_up, token_for

pytestmark = pytest.mark.postgres


class Relay:
    """Forwards 127.0.0.1:``port`` to ``upstream``; :meth:`cut` and :meth:`mend` it."""

    def __init__(self, upstream: tuple[str, int]) -> None:
        self.upstream = upstream
        self.port = 0
        self._listener: socket.socket | None = None
        self._open: list[socket.socket] = []
        self._lock = threading.Lock()
        self.mend()

    def mend(self) -> None:
        listener = socket.socket()
        listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        listener.bind(("127.0.0.1", self.port))
        listener.listen(16)
        self.port = listener.getsockname()[1]
        self._listener = listener
        threading.Thread(target=self._accept, args=(listener,), daemon=True).start()

    def cut(self) -> None:
        """Refuse new connections and reset every open one (``shutdown`` wakes the
        threads blocked on them; a bare ``close`` would not)."""
        _shutdown(self._listener)
        self._listener.close()
        with self._lock:
            for sock in self._open:
                _shutdown(sock)
                sock.close()
            self._open.clear()

    def _accept(self, listener: socket.socket) -> None:
        while True:
            try:
                client, _ = listener.accept()
            except OSError:
                return  # cut
            server = socket.create_connection(self.upstream)
            with self._lock:
                self._open += [client, server]
            for a, b in ((client, server), (server, client)):
                threading.Thread(target=self._pipe, args=(a, b), daemon=True).start()

    @staticmethod
    def _pipe(source: socket.socket, sink: socket.socket) -> None:
        try:
            while data := source.recv(65536):
                sink.sendall(data)
        except OSError:
            return
        finally:
            _shutdown(source)
            _shutdown(sink)


def _shutdown(sock: socket.socket) -> None:
    with contextlib.suppress(OSError):
        sock.shutdown(socket.SHUT_RDWR)


def test_the_api_is_503_while_the_database_is_away_and_recovers_by_itself(
        pg_schema_url: str, tmp_path) -> None:
    upgrade(pg_schema_url)
    url = make_url(pg_schema_url)
    relay = Relay((url.host, url.port or 5432))
    through_relay = url.set(host="127.0.0.1", port=relay.port).render_as_string(
        hide_password=False)
    settings = Settings(data_dir=tmp_path / "data", database_url=through_relay,
                        broker_url=f"sqla+sqlite:///{tmp_path / 'broker.db'}",
                        sample_library=False, reconcile_seconds=0)
    with TestClient(create_app(settings)) as api:
        sign_up(api, "outage@example.com")
        as_token(api, token_for(api))
        assert api.post("/libraries", json={"name": "Before"}).status_code == 201

        relay.cut()
        for _ in range(3):  # pooled connections are dead, new ones refused
            response = api.get("/libraries")
            assert response.status_code == 503, response.text
            assert response.headers["retry-after"] == "5"
            assert response.json()["error"]["code"] == "database_unavailable"
        assert api.get("/health").status_code == 503
        assert api.post("/libraries", json={"name": "During"}).status_code == 503

        relay.mend()
        response = api.get("/libraries")  # the very next request: no restart, no retry
        assert response.status_code == 200, response.text
        assert [lib["name"] for lib in response.json()["items"]] == ["Before"]
        assert api.get("/health").status_code == 200
        assert api.post("/libraries", json={"name": "After"}).status_code == 201
