"""The Celery app of the workers: ``celery -A worker.celery_app worker -Q match,collage,index``.

Configured from :class:`backend.settings.Settings` on first use (not at import):
late acks with ``task_reject_on_worker_lost`` (a task whose process is killed
goes back to the queue), one message prefetched per process, queues ``index``,
``collage`` and ``match``, a visibility timeout above the longest job.
"""

from __future__ import annotations

from celery import Celery

from backend.queue import LazyCeleryConfig

TASK_MODULES = ("worker.tasks.index", "worker.tasks.collage", "worker.tasks.match")

app = Celery("photocollage", include=list(TASK_MODULES))
app.config_from_object(LazyCeleryConfig())
