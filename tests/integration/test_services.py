"""What the later layers rely on from the real Redis and PostgreSQL: a task the API
enqueues by name is on its Redis queue for a worker, and the migrated PostgreSQL schema
keeps what the services write, one attempt claiming a job."""

from __future__ import annotations

import base64
import json
from datetime import timedelta
from pathlib import Path

import pytest

from backend import events
from backend.db.migrate import upgrade
from backend.db.models import Collage, CollagePass, CollageState, Library, User
from backend.db.session import create_engine_for, session_factory
from backend.queue import QUEUES, RUN_COLLAGE, TaskQueue
from backend.services import collage_runs, job_lease
from backend.settings import Settings


@pytest.mark.redis
def test_a_task_sent_by_name_waits_on_its_redis_queue(redis_url: str, redis_client,
                                                      tmp_path: Path) -> None:
    queue = TaskQueue(Settings(data_dir=tmp_path, broker_url=redis_url, sample_library=False))
    try:
        task_id = queue.send(RUN_COLLAGE, ["job-1"])
    finally:
        queue.close()
    waiting = redis_client.lrange(QUEUES[RUN_COLLAGE], 0, -1)
    assert len(waiting) == 1
    message = json.loads(waiting[0])
    assert (message["headers"]["task"], message["headers"]["id"]) == (RUN_COLLAGE, task_id)
    args, kwargs, _embed = json.loads(base64.b64decode(message["body"]))  # protocol 2
    assert (args, kwargs) == (["job-1"], {})


@pytest.mark.postgres
def test_the_migrated_postgres_schema_keeps_a_pass_and_lets_one_attempt_claim(
        pg_schema_url: str) -> None:
    upgrade(pg_schema_url)
    engine = create_engine_for(pg_schema_url)
    sessions = session_factory(engine)
    try:
        with sessions() as session:
            session.add(User(id="u", email="u@x.org", name="u", password_hash="x"))
            session.flush()
            library = Library(name="L", owner_id="u")
            session.add(library)
            session.flush()
            job = Collage(library_id=library.id, state=CollageState.QUEUED, target_key="k",
                          params={"size": 256, "s_roi": 1.5}, created_by="u", levels=2)
            session.add(job)
            session.commit()
            job_id = job.id
        with sessions() as first, sessions() as second:
            assert job_lease.claim(first, job_id, lease=timedelta(minutes=1), worker="a")
            first.commit()
            with pytest.raises(job_lease.Busy):  # held by a live attempt: retry later
                job_lease.claim(second, job_id, lease=timedelta(minutes=1), worker="b")
        record = events.PassRecord(level=0, tiles=8, refined=8, next_active=1,
                                   metrics={"psnr_y": {"0.02": 21.5}, "ssim_y": {"0": 0.4}})
        with sessions() as session:
            assert collage_runs.record_pass(session, job_id, 1, record,
                                            {"image_key": "i", "error_map_key": "e"},
                                            events.PassEvent(**record.model_dump(), levels=2,
                                                             percent=50.0),
                                            progress=0.5)
            session.commit()
        with sessions() as session:
            row = session.query(CollagePass).filter_by(collage_id=job_id).one()
            assert events.PassRecord.model_validate(row.metrics) == record
            job = session.get(Collage, job_id)
            assert (job.params, job.progress, job.worker) == (
                {"size": 256, "s_roi": 1.5}, 0.5, "a")
    finally:
        engine.dispose()
