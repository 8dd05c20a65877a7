"""Task names, queues and the Celery configuration shared by the API and the workers.

The API enqueues by task *name* (:meth:`TaskQueue.send`), so it never imports
worker code; the worker registers its tasks under the same names. Nothing here
connects at import time: :func:`celery_config` is read when an app is first used.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from typing import Any

from backend.settings import Settings, get_settings

#: Task names (the contract between API and workers).
INDEX_LIBRARY = "photocollage.index_library"
RUN_COLLAGE = "photocollage.run_collage"
MATCH_CHUNK = "photocollage.match_chunk"
RENDER_PRINT = "photocollage.render_print"

#: Queue of each task. ``match`` holds the pieces of a running pass, so that a
#: worker busy with one job's pass can be helped by every other worker.
QUEUES: Mapping[str, str] = {
    INDEX_LIBRARY: "index",
    RUN_COLLAGE: "collage",
    MATCH_CHUNK: "match",
    RENDER_PRINT: "collage",
}
ALL_QUEUES: tuple[str, ...] = ("match", "collage", "index")


def celery_config(settings: Settings) -> dict[str, Any]:
    """Celery settings: late acks (a task killed with its worker is redelivered),
    one message prefetched per process, no result backend (job state lives in
    the database), JSON only."""
    broker = settings.resolved_broker_url
    # kombu's SQLAlchemy transport hands every transport option to create_engine()
    transport: dict[str, Any] = ({} if broker.startswith("sqla+")
                                 else {"visibility_timeout": settings.visibility_timeout})
    return {
        "broker_url": broker,
        "broker_transport_options": transport,
        "broker_connection_retry_on_startup": True,
        "task_acks_late": True,
        "task_reject_on_worker_lost": True,
        "worker_prefetch_multiplier": 1,
        "task_ignore_result": True,
        "result_backend": None,
        "task_serializer": "json",
        "accept_content": ["json"],
        "task_default_queue": "collage",
        "task_routes": {name: {"queue": queue} for name, queue in QUEUES.items()},
        "worker_hijack_root_logger": False,
        "worker_send_task_events": False,
        "broker_heartbeat": 0,
    }


class LazyCeleryConfig(Mapping[str, Any]):
    """``celery_config(get_settings())`` computed on first access, so that a
    module-level Celery app reads the environment when it is used, not imported."""

    def __init__(self, settings: Settings | None = None) -> None:
        self._settings = settings
        self._config: dict[str, Any] | None = None

    def _load(self) -> dict[str, Any]:
        if self._config is None:
            self._config = celery_config(self._settings or get_settings())
        return self._config

    def __getitem__(self, key: str) -> Any:
        return self._load()[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._load())

    def __len__(self) -> int:
        return len(self._load())


class TaskQueue:
    """Enqueues tasks by name on the configured broker (the API's side)."""

    def __init__(self, settings: Settings) -> None:
        from celery import Celery

        self._app = Celery("photocollage-api", set_as_current=False)
        self._app.config_from_object(celery_config(settings))

    def send(self, name: str, args: Sequence[Any] = (), **options: Any) -> str:
        """Enqueue task ``name`` with JSON ``args`` on its queue; return the task id."""
        if name not in QUEUES:
            msg = f"unknown task {name!r}"
            raise ValueError(msg)
        result = self._app.send_task(name, args=list(args), queue=QUEUES[name], **options)
        return result.id

    def declare(self) -> None:
        """Make every queue on the broker now, from one process before the others start.

        kombu's SQLAlchemy transport (the embedded default's broker) makes a queue's row
        the first time the queue is used, without a lock: an API sending a first task
        while a starting worker declares the same queue collide on the row's unique name
        (a 500 on a fresh install's first upload). Declared beforehand, both find it.
        """
        with self._app.connection_for_write() as connection:
            channel = connection.default_channel
            for queue in ALL_QUEUES:
                channel.queue_declare(queue=queue, durable=True, auto_delete=False)

    def close(self) -> None:
        self._app.close()
