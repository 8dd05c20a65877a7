"""The house task decorator: explicit name and queue, late acks, bound."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from backend.queue import QUEUES
from worker.celery_app import app


def task(name: str, **options: Any) -> Callable[[Callable[..., Any]], Any]:
    """Register a task under ``name`` on its queue from :data:`backend.queue.QUEUES`.

    Late acks with ``reject_on_worker_lost``: a task whose process dies is
    redelivered, so every task must be idempotent (they take IDs and re-fetch).
    """
    defaults = {"name": name, "queue": QUEUES[name], "bind": True, "acks_late": True,
                "reject_on_worker_lost": True, "max_retries": None}
    return app.task(**(defaults | options))
