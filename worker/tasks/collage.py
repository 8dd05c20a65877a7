from __future__ import annotations

from backend.queue import RENDER_PRINT, RUN_COLLAGE
from backend.services.job_lease import Busy
from worker import collage_job, printing
from worker.context import context
from worker.tasks.base import task


@task(RUN_COLLAGE)
def run_collage(self, collage_id: str) -> str:
    """Run a collage job; a delivery finding it held by a live worker retries after the lease."""
    try:
        return collage_job.run(context(), collage_id)
    except Busy as exc:
        raise self.retry(countdown=context().settings.job_lease_seconds) from exc


@task(RENDER_PRINT)
def render_print(self, print_id: str) -> str:
    """Render a print; a delivery finding it held by a live worker retries after the lease."""
    try:
        return printing.render_print(context(), print_id)
    except Busy as exc:
        raise self.retry(countdown=context().settings.job_lease_seconds) from exc
