"""One delivery of a collage job: claim it, run the pipeline, publish, finish.

A failure a person can act on (bad target, too small a library, out-of-range
parameter) fails the job with that reason; anything else fails it with the
error named, and the traceback goes to the worker's log. Either way the
passes already published stay viewable.
"""

from __future__ import annotations

import logging
import shutil
import time
from datetime import timedelta

from backend import events
from backend.db.models import Collage
from backend.services import collage_runs, job_lease, prints
from backend.storage import CorruptObject, StorageUnavailable
from backend.storage.base import unwritable
from worker.context import WorkerContext
from worker.engine.io import ImageDecodeError, read_image
from worker.engine.params import make_params
from worker.engine.pipeline import features_key, iter_events, prepare_features
from worker.engine.store import Library, StoreError
from worker.engine.tiling import tile_counts
from worker.fanout import PassAbandoned, SharedRunner, worker_name
from worker.reporting import Heartbeat, JobCancelled, JobLost, Reporter

log = logging.getLogger(__name__)

#: How long a job waits for its library's pending photos to be indexed.
INDEX_WAIT_SECONDS = 900.0


def lease(settings) -> timedelta:
    return timedelta(seconds=settings.job_lease_seconds)


class JobFailed(Exception):
    """The job cannot be done for a reason a person can act on (the message says it)."""


def _fail(context: WorkerContext, job_id: str, attempt: int, reason: str) -> None:
    with context.sessions() as session:
        collage_runs.fail(session, job_id, attempt, reason)
        session.commit()


def _cancelled(context: WorkerContext, job_id: str, attempt: int) -> None:
    with context.sessions() as session:
        collage_runs.cancelled(session, job_id, attempt)
        session.commit()


def _wait_for_index(context: WorkerContext, job: Collage, reporter: Reporter) -> None:
    """Block while the library still has photos waiting to be indexed."""
    deadline = time.monotonic() + INDEX_WAIT_SECONDS
    announced = False
    while True:
        with context.sessions() as session:
            pending = collage_runs.pending_photos(session, job.library_id)
        if not pending:
            return
        if not announced:  # the job's stage is "indexing" meanwhile
            reporter.report(events.StageEvent(stage="indexing", percent=0.0), stage="indexing")
            announced = True
        if time.monotonic() > deadline:
            msg = (f"the library still has {pending} photo(s) waiting to be indexed after "
                   f"{INDEX_WAIT_SECONDS / 60:.0f} minutes; is an index worker running?")
            raise JobFailed(msg)
        reporter.check()
        time.sleep(0.5)


def _start_zoom(context: WorkerContext, job_id: str) -> None:
    """Queue the deep-zoom pyramid of the collage that just succeeded (see
    :func:`prints.start_zoom`); a failure to queue it leaves the collage as it is."""
    try:
        with context.sessions() as session:
            render = prints.start_zoom(session, context.settings, job_id)
            session.commit()
        if render is not None:
            prints.enqueue(context.queue, render)
    except Exception:
        log.exception("collage %s: its deep-zoom pyramid could not be queued", job_id)


def _cached_features(context: WorkerContext, target_key: str, target, params):
    """The target's feature maps, from the cache when a job with the same target and
    feature parameters ran before (a rerun with other matching or colour settings)."""
    import os
    import pickle

    from backend.storage.base import digest_of

    folder = context.settings.data_dir / "cache" / "features"
    path = folder / f"{features_key(digest_of(target_key), params)}.pkl"
    try:
        with open(path, "rb") as handle:
            return pickle.load(handle)
    except (OSError, pickle.UnpicklingError, EOFError, AttributeError):
        pass
    features = prepare_features(target, params)
    folder.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "wb") as handle:
        pickle.dump(features, handle, protocol=pickle.HIGHEST_PROTOCOL)
    os.replace(tmp, path)
    return features


def _measure(reporter: Reporter, library: Library, job_id: str) -> None:
    """The discernibility measure, after the collage is published: a failure of it
    leaves the succeeded job as it is (without the measure) and is logged."""
    try:
        reporter.measure(library)
    except Exception:
        log.exception("collage %s: the discernibility measure failed", job_id)


def run(context: WorkerContext, delivered_id: str) -> str:
    """Run the job this delivery claims (the fairest waiting one, see
    :func:`job_lease.claim`); return what happened. Raises :class:`job_lease.Busy` when a
    live worker holds the delivered job and nothing else waits (retry later)."""
    settings = context.settings
    with context.sessions() as session:
        job = job_lease.claim(session, delivered_id, lease=lease(settings), worker=worker_name())
        if job is None:
            return "nothing to do"
    job_id, attempt = job.id, job.attempts
    for old in settings.work_dir.glob(f"{job_id}-*"):
        shutil.rmtree(old, ignore_errors=True)
    heartbeat = Heartbeat(context, job_id, attempt,
                          job_lease.heartbeat_interval(lease(settings)))
    heartbeat.start()
    store = settings.stores_dir / job.library_id
    runner = SharedRunner(settings.work_dir / f"{job_id}-{attempt}", str(store), context.queue,
                          chunks=settings.match_chunks, cancelled=heartbeat.stopping)
    reporter = Reporter(context, job, attempt, heartbeat, runner)
    try:
        _wait_for_index(context, job, reporter)
        params = make_params(job.params)
        target = read_image(context.storage.verified_path(job.target_key),
                            max_pixels=settings.max_target_pixels)
        try:
            library = Library.open(store)
        except StoreError:
            msg = "the library has no indexed photos yet: upload photos and wait for indexing"
            raise JobFailed(msg) from None
        features = _cached_features(context, job.target_key, target, params)
        shape = features.yiq.shape[:2]
        reporter.expect(tile_counts(shape, initial_tiles=params.initial_tiles,
                                    growth=params.tile_growth, levels=params.levels),
                        params.refine_fraction, shape)
        try:
            for event in iter_events(target, library, params, rng=job.seed, runner=runner,
                                     features=features):
                reporter.handle(event)
        except PassAbandoned:
            reporter.check()
            raise
        _start_zoom(context, job_id)
        _measure(reporter, library, job_id)
        return "succeeded"
    except (JobCancelled, PassAbandoned):
        _cancelled(context, job_id, attempt)
        return "cancelled"
    except JobLost:
        return "lost to another attempt"
    # ValueError: the engine's word for parameters or a library it cannot work with
    except (JobFailed, ValueError, ImageDecodeError, StoreError, FileNotFoundError,
            StorageUnavailable, CorruptObject) as exc:
        _fail(context, job_id, attempt, str(exc))
        return "failed"
    except OSError as exc:
        if (translated := unwritable(exc)) is None:
            raise
        _fail(context, job_id, attempt, str(translated))  # the work folder: disk full
        return "failed"
    except Exception as exc:
        log.exception("collage %s failed", job_id)
        _fail(context, job_id, attempt, f"internal error ({type(exc).__name__}: {exc}); "
              "the worker log has the details")
        return "failed"
    finally:
        heartbeat.stop()
        runner.close()
