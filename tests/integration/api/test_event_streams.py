"""Many open event streams on a tiny database pool: streams hold no connection while
they wait, the rest of the API keeps answering, and every stream gets every event
(the process's one EventHub poller fans them out). SQLite and PostgreSQL."""

from __future__ import annotations

import threading
import time

import pytest
from fastapi.testclient import TestClient

from backend import events
from backend.settings import Settings
from tests.integration.api.test_collages import post_collage
from tests.integration.workers import iter_sse

STREAMS = 12


@pytest.fixture
def settings(settings: Settings) -> Settings:
    # 5 threads, 1 request session at a time: before the hub, each open stream held one
    return settings.model_copy(update={"api_threads": 5})


def test_a_dozen_streams_on_one_session_slot_all_get_every_event(
        client: TestClient, photos_uploaded: str) -> None:
    job_id = post_collage(client, photos_uploaded).json()["id"]
    url = f"/collages/{job_id}/events"
    received: dict[int, list[tuple[int, str]]] = {i: [] for i in range(STREAMS)}
    opened = threading.Barrier(STREAMS + 1, timeout=60)

    def listen(i: int) -> None:
        with client.stream("GET", url) as response:
            assert response.status_code == 200
            for n, (event_id, kind, _data) in enumerate(iter_sse(response.iter_lines())):
                received[i].append((event_id, kind))
                if n == 0:  # the backlog's "queued": subscribed
                    opened.wait()

    threads = [threading.Thread(target=listen, args=(i,), daemon=True) for i in range(STREAMS)]
    for thread in threads:
        thread.start()
    opened.wait()
    # every stream is open and waiting: the API still answers at once
    began = time.monotonic()
    assert client.get(f"/collages/{job_id}").status_code == 200
    assert client.get("/libraries").status_code == 200
    assert time.monotonic() - began < 5
    sessions = client.app.state.sessions
    with sessions() as session:
        events.publish(session, job_id, events.StageEvent(stage="matching", percent=10.0))
        events.publish(session, job_id, events.FailedEvent(reason="a test's end"))
        session.commit()
    for thread in threads:
        thread.join(30)
        assert not thread.is_alive(), "a stream did not end after the terminal event"
    kinds = [[kind for _id, kind in got] for got in received.values()]
    assert kinds == [["state", "stage", "failed"]] * STREAMS
    ids = {tuple(event_id for event_id, _kind in got) for got in received.values()}
    assert len(ids) == 1  # the same events, same ids, for everyone
    assert client.app.state.event_hub.streams == 0  # all unsubscribed


def test_a_stream_resumes_after_its_last_event_id(client: TestClient,
                                                  photos_uploaded: str) -> None:
    job_id = post_collage(client, photos_uploaded).json()["id"]
    with client.app.state.sessions() as session:
        for percent in (10.0, 20.0, 30.0):
            events.publish(session, job_id, events.StageEvent(stage="matching", percent=percent))
        events.publish(session, job_id, events.CancelledEvent())
        session.commit()
    url = f"/collages/{job_id}/events"
    with client.stream("GET", url) as response:
        everything = list(iter_sse(response.iter_lines()))
    assert [kind for _id, kind, _ in everything] == ["state", "stage", "stage", "stage",
                                                     "cancelled"]
    middle = everything[2][0]
    with client.stream("GET", url, headers={"Last-Event-ID": str(middle)}) as response:
        rest = list(iter_sse(response.iter_lines()))
    assert rest == everything[3:]
