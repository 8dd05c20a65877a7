"""Engine events -> stored PNGs, pass rows, job progress and published job events.

A :class:`Reporter` belongs to one attempt of one job. Every write is guarded
by the attempt (an attempt that lost the job to a redelivery stops writing),
and a pass that an earlier attempt already published is not published again
(the seed makes it the same). A :class:`Heartbeat` thread renews the job's
lease and notices a cancel request; the reporter raises :class:`JobCancelled`
at the next event.
"""

from __future__ import annotations

import io
import json
import logging
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from sqlalchemy.orm import Session

from backend import events
from backend.db.models import Collage
from backend.services import collage_runs, eta, job_lease
from worker.context import WorkerContext
from worker.engine.events import Event, Finished, PassDone, Progress, StageStarted
from worker.engine.io import encode_png
from worker.engine.visualise import error_heatmap, passes_animation
from worker.fanout import SharedRunner

log = logging.getLogger(__name__)

#: At most one progress write per this many seconds (the last one always).
PROGRESS_SECONDS = 0.3


class JobCancelled(Exception):
    """The job was cancelled while running."""


class JobLost(Exception):
    """Another attempt owns the job now (this one was presumed dead)."""


class Heartbeat(threading.Thread):
    """Renews the job's (or a print's) lease every few seconds; records cancellation
    and loss."""

    def __init__(
        self,
        context: WorkerContext,
        job_id: str,
        attempt: int,
        interval: float,
        *,
        model: job_lease.LeasedModel = Collage,
    ) -> None:
        super().__init__(name=f"heartbeat-{job_id}", daemon=True)
        self.context, self.job_id, self.attempt, self.interval = context, job_id, attempt, interval
        self.model = model
        self.cancelled = threading.Event()
        self.lost = threading.Event()
        self._stop_event = threading.Event()

    def run(self) -> None:
        while not self._stop_event.wait(self.interval):
            self.beat()

    def beat(self) -> None:
        if self.model is not Collage:  # a print: no cancelling, only the lease
            with self.context.sessions() as session:
                if not job_lease.heartbeat(session, self.job_id, self.attempt, model=self.model):
                    self.lost.set()
            return
        with self.context.sessions() as session:
            held = job_lease.collage_heartbeat(session, self.job_id, self.attempt)
        if held == "lost":
            self.lost.set()
        elif held == "cancelled":
            self.cancelled.set()

    def stop(self) -> None:
        self._stop_event.set()

    def stopping(self) -> bool:
        return self.cancelled.is_set() or self.lost.is_set()


def percent(stage: str, level: int | None, fraction: float, levels: int) -> float:
    """Overall progress: features 0-5 %, each level an equal share of 5-95 %
    (matching 70 %, compositing 20 %, tiling the next 10 % of it), then post-processing."""
    if stage == "features":
        return 1.0
    if stage in ("postprocess", "metrics"):
        return 95.0 if stage == "postprocess" else 98.0
    share = 90.0 / max(1, levels)
    level = level or 0
    within = {"matching": 0.7 * fraction, "compositing": 0.7, "tiling": 0.9}.get(stage, 0.0)
    if stage == "tiling" and level == 0:
        return 4.0
    if stage == "tiling":
        level, within = level - 1, 0.9
    return round(5.0 + share * (level + within), 2)


def _frame(image: np.ndarray) -> np.ndarray:
    """A uint8 copy of a pass's collage at its own size (an animation frame; a quarter of
    the float image's memory)."""
    return (np.clip(image, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)


class Reporter:
    """Publishes one attempt's engine events (see the module docstring)."""

    def __init__(
        self,
        context: WorkerContext,
        job: Collage,
        attempt: int,
        heartbeat: Heartbeat,
        runner: SharedRunner | None = None,
    ) -> None:
        self.context, self.job_id, self.attempt, self.heartbeat = (
            context,
            job.id,
            attempt,
            heartbeat,
        )
        self.levels = job.levels
        self.library_id = job.library_id
        self.stage, self.level = "starting", None
        self.passes: list[dict[str, Any]] = []
        self.finished: tuple[Finished, dict[str, Any]] | None = None  # the event, its plan
        self.frames: list[np.ndarray] = []  # uint8 copies of the pass collages
        self._last_progress = 0.0
        self.runner = runner
        self.clock = eta.JobClock()  # the time left

    # -- plumbing --------------------------------------------------------------

    def _chunks_by_worker(self) -> dict[str, int]:
        """How many matching chunks each worker computed (none without a shared runner)."""
        return {} if self.runner is None else dict(self.runner.computed_by)

    def check(self) -> None:
        if self.heartbeat.lost.is_set():
            raise JobLost(self.job_id)
        if self.heartbeat.cancelled.is_set():
            raise JobCancelled(self.job_id)

    def report(self, event: events.JobPayload | None, **values: Any) -> None:
        """Write the job's ``values`` (stage, progress, level) and publish ``event``;
        raises :class:`JobCancelled` or :class:`JobLost` when the attempt cannot."""
        self._owned(lambda session: collage_runs.report(session, self.job_id, self.attempt,
                                                        event, **values))

    def _owned(self, write: Callable[[Session], bool]) -> None:
        """Run ``write`` in a session and commit it; raise :class:`JobCancelled` or
        :class:`JobLost` (nothing written) when the attempt no longer owns the job."""
        with self.context.sessions() as session:
            if write(session):
                session.commit()
                return
            session.rollback()
        self.heartbeat.beat()
        self.check()
        raise JobLost(self.job_id)

    def _put_png(self, image: np.ndarray) -> str:
        return self.context.storage.put_bytes(encode_png(image), suffix=".png")

    # -- the time left -----------------------------------------------------------

    def expect(self, tile_counts: list[int], refine_fraction: float,
               shape: tuple[int, int]) -> None:
        """What the job will do (its levels' tile counts at its working ``shape``), and
        the rates of recent collages, for the time left before this one measured any."""
        with self.context.sessions() as session:
            prior = eta.recent_rates(session, shape[0] * shape[1] / 1e6,
                                     library_id=self.library_id)
        self.clock.expect(tile_counts, refine_fraction, shape, prior)

    # -- events ----------------------------------------------------------------

    def handle(self, event: Event) -> None:
        self.check()
        if isinstance(event, StageStarted):
            self.stage, self.level = event.stage, event.level
            self.clock.enter(event.stage, event.level)
            pct = percent(event.stage, event.level, 0.0, self.levels)
            values = {"stage": event.stage, "progress": pct / 100}
            if event.level is not None:  # post-processing keeps the last pass's number
                values["level"] = event.level
            self.report(
                events.StageEvent(stage=event.stage, level=event.level, percent=pct,
                                  eta_seconds=self.clock.seconds_left()), **values
            )
        elif isinstance(event, Progress):
            now = time.monotonic()
            if event.done < event.total and now - self._last_progress < PROGRESS_SECONDS:
                return
            self._last_progress = now
            pct = percent(event.stage, event.level, event.done / max(1, event.total), self.levels)
            self.report(
                events.ProgressEvent(
                    stage=event.stage,
                    level=event.level,
                    done=event.done,
                    total=event.total,
                    percent=pct,
                    eta_seconds=self.clock.seconds_left(event.done, event.total),
                ),
                progress=pct / 100,
            )
        elif isinstance(event, PassDone):
            self._pass(event)
        elif isinstance(event, Finished):
            self._finished(event)

    def _pass(self, event: PassDone) -> None:
        self.clock.passed(event.level, event.n_active, event.n_tiles, event.next_active)
        keys = {
            "image_key": self._put_png(event.collage),
            "error_map_key": self._put_png(error_heatmap(event.error_map)),
            "active_key": (
                self._put_png(event.active_overlay) if event.active_overlay is not None else None
            ),
        }
        pct = percent("tiling", event.level + 1, 0.0, self.levels)
        record = events.PassRecord(level=event.level, tiles=event.n_tiles,
                                   refined=event.n_active, next_active=event.next_active,
                                   metrics=event.metrics)
        self.passes.append(record.model_dump())
        self.frames.append(_frame(event.collage))
        published = events.PassEvent(**record.model_dump(), levels=self.levels, percent=pct,
                                     eta_seconds=self.clock.seconds_left())
        self._owned(lambda session: collage_runs.record_pass(
            session, self.job_id, self.attempt, record, keys, published, progress=pct / 100))

    def _finished(self, event: Finished) -> None:
        self.clock.finished()
        storage = self.context.storage
        result_key = self._put_png(event.result)
        layers = io.BytesIO()
        np.savez_compressed(
            layers,
            labels=event.labels.astype(np.int32),
            correction=event.correction.astype(np.float16),
            strength=event.strength.astype(np.float16),
        )
        layers_key = storage.put_bytes(layers.getvalue(), suffix=".npz")
        animation_key = storage.put_bytes(
            passes_animation([*self.frames, _frame(event.result)]), suffix=".gif")
        with self.context.sessions() as session:
            plan = collage_runs.plan_of(
                session, self.job_id, event.plan,
                matching={"chunks_by_worker": self._chunks_by_worker()},
                passes=self.passes)
        plan_key = storage.put_bytes(json.dumps(plan, default=float).encode(), suffix=".json")
        with self.context.sessions() as session:
            if not collage_runs.succeed(session, self.job_id, self.attempt, plan["metrics"],
                                        result_key=result_key, plan_key=plan_key,
                                        layers_key=layers_key, animation_key=animation_key,
                                        timings=self._timings(plan["timings"])):
                session.rollback()
                raise JobLost(self.job_id)
            session.commit()
        self.finished = (event, plan)

    def _timings(self, timings: dict[str, Any]) -> dict[str, Any]:
        record = self.clock.record()
        return {**timings, eta.RATES_KEY: record} if record is not None else timings

    def measure(self, library: Any) -> dict[str, Any] | None:
        """Take the discernibility measure of the published collage (seconds of work, so
        after it is shown) and add it to the job's metrics and plan; returns it (None when
        the store has no SIFT features: the reason is logged)."""
        from worker.engine.discernibility import measure_collage, tile_verdicts
        from worker.engine.recognition import MissingFeaturesError

        if self.finished is None:
            return None
        event, plan = self.finished
        try:
            measured = measure_collage(event.plan, event.labels, event.correction,
                                       event.strength, library)
        except MissingFeaturesError as exc:
            log.warning("collage %s: discernibility not measured: %s", self.job_id, exc)
            value, tiles, seconds = None, plan["tiles"], None
        else:
            value, seconds = measured.metrics, measured.seconds["total"]
            tiles = [{**tile, "discernible": verdict}
                     for tile, verdict in zip(plan["tiles"], tile_verdicts(measured), strict=True)]
        plan = {**plan, "tiles": tiles, "metrics": {**plan["metrics"], "discernibility": value},
                "timings": {**plan["timings"], "discernibility": seconds}}
        key = self.context.storage.put_bytes(json.dumps(plan, default=float).encode(),
                                             suffix=".json")
        with self.context.sessions() as session:
            done, replaced = job_lease.add_metrics(session, self.job_id, self.attempt,
                                                   {"discernibility": value}, key)
            if done:
                session.commit()
        # nothing unreferenced is left behind (`photocollage check` reports orphans)
        stale = replaced if done else key
        if stale is not None:
            self.context.storage.delete(stale)
        return value
