"""Print renders: a finished collage's plan rendered at print size, as a job.

A print is asked for with ``POST`` (never by a ``GET``), by whoever may make
collages from the library and change the collage (its creator, the team's owners
and editors; not viewers, not read-only tokens). It takes a slot of the
concurrent-jobs quota like a collage, and its size is one of a small set
(:data:`PRINT_SIZES` up to ``Settings.max_print_size``, and the plan's own), or a
physical size (cm or inches at 150 or 300 dpi) up to the same limit. A render is a
PNG, JPEG (with its quality) or TIFF with the DPI written, or the deep-zoom pyramid
(``dzi``) the result page's viewer reads; one is made automatically when a collage
succeeds (:func:`start_zoom`, ``Settings.zoom_size``). There is one render per
collage, size, format, DPI and quality: asking again returns the same job (a failed
one is queued again); a collage has at most ``Settings.max_prints_per_collage``.
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass

import sqlalchemy as sa
from sqlalchemy.orm import Session

from backend.db.models import Collage, CollageState, Photo, PrintJob
from backend.queue import RENDER_PRINT, TaskQueue
from backend.services import access, job_slots
from backend.services.access import Action, Principal
from backend.services.errors import Conflict, InvalidInput, NotFound, TooManyJobs
from backend.services.job_lease import now
from backend.settings import Settings
from backend.storage import Storage

log = logging.getLogger(__name__)

#: Long sides (px) a print may have, besides the plan's own size.
PRINT_SIZES = (4000, 8000, 12000, 16000)
#: What a render makes: files to download, and the deep-zoom pyramid.
FORMATS = ("png", "jpeg", "tiff", "dzi")
#: Resolutions a physical size is printed at (pixels per inch).
PRINT_DPIS = (150, 300)
#: Centimetres per unit of a physical size.
UNITS = {"cm": 1.0, "in": 2.54}
#: The JPEG quality when none is asked for.
DEFAULT_QUALITY = 90


@dataclass(frozen=True, slots=True)
class PrintSpec:
    """One render: long side ``size`` (px), ``format``, the ``dpi`` written in the file
    (0: none) and the JPEG ``quality`` (0 for the other formats). ``physical``: the size
    came from a length at a DPI (any pixel size up to the limit), not from the set."""

    size: int
    format: str = "png"
    dpi: int = 0
    quality: int = 0
    physical: bool = False


def physical_size(length: float, unit: str, dpi: int) -> int:
    """The long side in pixels of a print ``length`` ``unit`` (cm or in) long at ``dpi``."""
    if unit not in UNITS or dpi not in PRINT_DPIS or not length > 0:
        msg = (f"a physical size is a length > 0 in {' or '.join(UNITS)} at "
               f"{' or '.join(map(str, PRINT_DPIS))} dpi, got {length} {unit} at {dpi}")
        raise InvalidInput(msg, code="invalid_parameter", details={"parameter": "length"})
    return round(length * UNITS[unit] / 2.54 * dpi)


def make_spec(*, size: int | None = None, length: float | None = None, unit: str = "px",
              dpi: int | None = None, format: str = "png",
              quality: int | None = None) -> PrintSpec:
    """The render asked for: a pixel ``size``, or a ``length`` in ``unit`` at ``dpi``;
    :class:`InvalidInput` naming the parameter for a wrong combination."""
    if format not in FORMATS:
        raise InvalidInput(f"format must be one of {', '.join(FORMATS)}, got {format!r}",
                           code="invalid_parameter", details={"parameter": "format"})
    if format == "dzi" and (dpi or quality or length is not None):
        msg = "the deep-zoom pyramid (format dzi) takes a pixel size only"
        raise InvalidInput(msg, code="invalid_parameter", details={"parameter": "format"})
    if quality is not None and format != "jpeg":
        raise InvalidInput("quality is for JPEG prints", code="invalid_parameter",
                           details={"parameter": "quality"})
    jpeg_quality = (quality or DEFAULT_QUALITY) if format == "jpeg" else 0
    if length is not None:
        if size is not None:
            raise InvalidInput("give a pixel size or a physical length, not both",
                               code="invalid_parameter", details={"parameter": "size"})
        pixels = physical_size(length, unit, dpi or 0)
        return PrintSpec(pixels, format, dpi or 0, jpeg_quality, physical=True)
    if size is None:
        raise InvalidInput("give the print's size: size (px) or length, unit and dpi",
                           code="invalid_parameter", details={"parameter": "size"})
    if dpi is not None and dpi not in PRINT_DPIS:
        msg = f"dpi must be one of {', '.join(map(str, PRINT_DPIS))}, got {dpi}"
        raise InvalidInput(msg, code="invalid_parameter", details={"parameter": "dpi"})
    return PrintSpec(size, format, dpi or 0, jpeg_quality)


def _finished(job: Collage) -> None:
    if job.state != CollageState.SUCCEEDED:
        raise Conflict("only a finished collage can be rendered for print", code="not_ready",
                       details={"state": job.state.value})


def plan_size(storage: Storage, job: Collage) -> int:
    """The long side of the collage's plan (its own size, at working resolution)."""
    plan = json.loads(storage.read_bytes(job.plan_key))
    return max(int(v) for v in plan["size"])


#: A print enlarging a tile's original more than this prints soft.
SHARP_UPSCALE = 2.0


def sharp_size(session: Session, storage: Storage, job: Collage) -> int | None:
    """The largest long side (px) at which no tile's original photo is enlarged more
    than :data:`SHARP_UPSCALE` times (long side of the photo in the print over the
    original's), from the plan and the photos' stored sizes; ``None`` if no size is known.
    The print job measures the same on the decoded originals once it has rendered."""
    plan = json.loads(storage.read_bytes(job.plan_key))
    long_side = max(int(v) for v in plan["size"])
    shas = {tile["photo"]["sha256"] for tile in plan["tiles"]}
    rows = session.execute(sa.select(Photo.sha256, Photo.width, Photo.height).where(
        Photo.library_id == job.library_id, Photo.sha256.in_(shas))) if shas else []
    originals = {sha: max(width or 0, height or 0) for sha, width, height in rows}
    limits = [SHARP_UPSCALE * long_side * originals[tile["photo"]["sha256"]]
              / max(int(v) for v in tile["size"])
              for tile in plan["tiles"] if originals.get(tile["photo"]["sha256"])]
    return int(min(limits)) if limits else None


def allowed_sizes(settings: Settings, own: int) -> list[int]:
    """The print sizes one may ask for: the fixed set up to the install's limit, and
    the plan's own size."""
    return sorted({s for s in PRINT_SIZES if s <= settings.max_print_size} | {own})


def _check_size(settings: Settings, storage: Storage, job: Collage, spec: PrintSpec) -> None:
    """A pixel size from the allowed set, or a physical one within the install's limit."""
    sizes = allowed_sizes(settings, plan_size(storage, job))
    if spec.physical:
        if not 256 <= spec.size <= settings.max_print_size:
            msg = (f"that physical size is {spec.size} px on its long side; prints are "
                   f"256 to {settings.max_print_size} px")
            raise InvalidInput(msg, code="invalid_parameter",
                               details={"parameter": "length", "pixels": spec.size})
    elif spec.size not in sizes:
        msg = f"print size must be one of {', '.join(map(str, sizes))} px, got {spec.size}"
        raise InvalidInput(msg, code="invalid_parameter",
                           details={"parameter": "size", "allowed": sizes})


def _same(job: Collage, spec: PrintSpec) -> sa.Select:
    return sa.select(PrintJob).where(PrintJob.collage_id == job.id, PrintJob.size == spec.size,
                                     PrintJob.format == spec.format, PrintJob.dpi == spec.dpi,
                                     PrintJob.quality == spec.quality)


def request_print(session: Session, principal: Principal, settings: Settings,
                  storage: Storage, collage_id: str, size: int | PrintSpec
                  ) -> tuple[PrintJob, bool]:
    """The print render of ``size`` (a long side in px for a plain PNG, or a
    :class:`PrintSpec`): the existing one (``False``), or a new or failed one queued now
    (``True``: the caller commits, then :func:`enqueue`)."""
    spec = size if isinstance(size, PrintSpec) else PrintSpec(size)
    job = access.collage(session, principal, collage_id, Action.WRITE)
    library = access.library(session, principal, job.library_id, Action.USE)
    _finished(job)
    _check_size(settings, storage, job, spec)
    job_slots.lock(session, library)  # one render per size, even for requests at once
    existing = session.scalar(_same(job, spec))
    if existing is not None and existing.state != CollageState.FAILED:
        return existing, False
    if existing is None:
        _check_count(session, settings, job)
    job_slots.reserve(session, settings, library)
    return _queue(session, job, spec, existing, principal.user_id), True


def _check_count(session: Session, settings: Settings, job: Collage) -> None:
    count = session.scalar(sa.select(sa.func.count()).where(PrintJob.collage_id == job.id))
    if count >= settings.max_prints_per_collage:
        msg = (f"this collage has {count} print renders, the most one may have; "
               "download one of them")
        raise Conflict(msg, code="too_many_prints",
                       details={"limit": settings.max_prints_per_collage})


def _queue(session: Session, job: Collage, spec: PrintSpec, existing: PrintJob | None,
           user_id: str | None) -> PrintJob:
    """``existing`` (failed) or a new render of ``spec``, queued (flushed)."""
    render = existing or PrintJob(collage_id=job.id, size=spec.size, format=spec.format,
                                  dpi=spec.dpi, quality=spec.quality)
    render.state, render.error, render.progress = CollageState.QUEUED, None, 0.0
    render.finished_at, render.heartbeat_at = None, None
    render.created_by, render.enqueued_at = user_id, now()
    session.add(render)
    session.flush()
    return render


def start_zoom(session: Session, settings: Settings, collage_id: str) -> PrintJob | None:
    """Queue the deep-zoom pyramid of a collage that just succeeded, at
    ``Settings.zoom_size`` (for its creator, in its quota space); ``None`` if pyramids
    are off, one exists, or the quota is full (the page offers to make it later). The
    caller commits, then :func:`enqueue`."""
    size = min(settings.zoom_size, settings.max_print_size)
    job = session.get(Collage, collage_id)
    if size <= 0 or job is None or job.state != CollageState.SUCCEEDED:
        return None
    spec = PrintSpec(size, "dzi")
    library = job.library
    job_slots.lock(session, library)
    if session.scalar(_same(job, spec)) is not None:
        return None
    try:
        job_slots.reserve(session, settings, library)
    except TooManyJobs:
        log.info("collage %s: no job slot free for its deep-zoom pyramid", collage_id)
        return None
    return _queue(session, job, spec, None, job.created_by)


def enqueue(queue: TaskQueue, render: PrintJob) -> None:
    """Send the render's task (the caller has committed the row)."""
    queue.send(RENDER_PRINT, [render.id])


def list_prints(session: Session, principal: Principal, collage_id: str
                ) -> tuple[Collage, list[PrintJob]]:
    """The collage and its print renders, smallest first (any reader may see them)."""
    job = access.collage(session, principal, collage_id, Action.READ)
    rows = session.scalars(sa.select(PrintJob).where(PrintJob.collage_id == job.id)
                           .order_by(PrintJob.size))
    return job, list(rows)


def finished_print(session: Session, principal: Principal, collage_id: str,
                   size: int) -> PrintJob:
    """The finished plain PNG render of ``size`` to download: never starts one.
    :class:`NotFound` if none was asked for, :class:`Conflict` (with its state) while it
    is not done."""
    job = access.collage(session, principal, collage_id, Action.READ)
    render = session.scalar(_same(job, PrintSpec(size)))
    if render is None:
        msg = f"no print of {size} px was asked for: POST /collages/{job.id}/prints first"
        raise NotFound(msg, code="print_not_found")
    return _done(render)


def finished_render(session: Session, principal: Principal, collage_id: str,
                    print_id: str) -> PrintJob:
    """The finished render ``print_id`` of the collage (any format but the pyramid),
    as :func:`finished_print`."""
    job = access.collage(session, principal, collage_id, Action.READ)
    render = session.get(PrintJob, print_id)
    if render is None or render.collage_id != job.id or render.format == "dzi":
        raise NotFound("no such print render of this collage", code="print_not_found")
    return _done(render)


def finished_zoom(session: Session, principal: Principal, collage_id: str,
                  size: int | None = None) -> PrintJob:
    """The collage's finished deep-zoom pyramid of ``size`` px, or its largest one.
    :class:`NotFound` if none was made or asked for, :class:`Conflict` while the only
    ones are being made."""
    job = access.collage(session, principal, collage_id, Action.READ)
    query = sa.select(PrintJob).where(PrintJob.collage_id == job.id, PrintJob.format == "dzi")
    if size is not None:
        query = query.where(PrintJob.size == size)
    rows = list(session.scalars(query.order_by(PrintJob.size.desc())))
    done = [r for r in rows if r.state == CollageState.SUCCEEDED and r.result_key]
    if done:
        return done[0]
    if not rows:
        raise NotFound("this collage has no deep-zoom pyramid"
                       + (f" of {size} px" if size is not None else ""), code="zoom_not_found")
    return _done(rows[0])


def _done(render: PrintJob) -> PrintJob:
    if render.state != CollageState.SUCCEEDED or render.result_key is None:
        raise Conflict(f"the print of {render.size} px is {render.state.value}, not finished",
                       code="not_ready", details={"state": render.state.value})
    return render
