"""Collage jobs: their parameters, creating, listing, cancelling and rerunning them.

A job is created queued (the caller commits, then :func:`enqueue`); a worker takes
it through :mod:`backend.services.job_lease`.
"""

from __future__ import annotations

import random
import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import sqlalchemy as sa
from sqlalchemy.orm import Session

from backend import events
from backend.db.models import Collage, CollageState, Library, Photo, PhotoState, Target
from backend.queue import RUN_COLLAGE, TaskQueue
from backend.services import access, job_slots
from backend.services.access import Action, Principal
from backend.services.errors import Conflict, InvalidInput, NotFound
from backend.services.job_lease import mark_finished, now
from backend.settings import Settings
from worker.engine.params import (
    MIN_LIBRARY_PHOTOS,
    Params,
    UnknownPresetError,
    json_schema,
    library_size_problem,
    make_params,
)

_PARAMETER = re.compile(r"parameter '(\w+)'")


# --------------------------------------------------------------------------- parameters


def parameter_schema() -> dict[str, Any]:
    """The engine's parameter schema, defaults and presets, for the UI."""
    return json_schema()


def validate_params(values: Mapping[str, Any] | None, preset: str) -> Params:
    """The engine's parameters from a request: the one validation on their way from the
    form to the engine (the job stores them as :meth:`Params.to_dict`, which the worker
    reads back); :class:`InvalidInput` names the parameter."""
    try:
        return make_params(dict(values or {}), preset=preset)
    except UnknownPresetError as exc:
        raise InvalidInput(str(exc), code="invalid_preset",
                           details={"parameter": "preset"}) from None
    except ValueError as exc:
        found = _PARAMETER.search(str(exc))
        details = {"parameter": found.group(1)} if found else {}
        raise InvalidInput(str(exc), code="invalid_parameter", details=details) from None



# --------------------------------------------------------------------------- jobs


@dataclass(frozen=True, slots=True)
class JobRequest:
    library_id: str
    params: Mapping[str, Any]
    preset: str = "balanced"
    seed: int | None = None
    target_id: str | None = None


def create_collage(session: Session, principal: Principal, settings: Settings,
                   request: JobRequest, target: Target, *,
                   parent_id: str | None = None) -> Collage:
    """A queued job (the caller commits, then :func:`enqueue`)."""
    library = access.library(session, principal, request.library_id, Action.USE)
    params = validate_params(request.params, request.preset)
    indexed = session.scalar(sa.select(sa.func.count()).where(
        Photo.library_id == library.id, Photo.state == PhotoState.INDEXED)) or 0
    pending = session.scalar(sa.select(sa.func.count()).where(
        Photo.library_id == library.id, Photo.state == PhotoState.PENDING)) or 0
    if indexed + pending < MIN_LIBRARY_PHOTOS:
        msg = (f"library {library.name!r} has {indexed} indexed photo(s); a collage needs at "
               f"least {MIN_LIBRARY_PHOTOS}: upload more photos first")
        raise Conflict(msg, code="library_too_small", details={"field": "library_id"})
    problem = library_size_problem(params, (target.height, target.width),
                                   indexed + pending)
    if problem is not None:
        raise Conflict(problem, code="library_too_small", details={"field": "max_uses"})
    if request.seed is not None and not 0 <= request.seed < 2**63:
        raise InvalidInput("seed must be in [0, 2**63)", code="invalid_parameter",
                           details={"parameter": "seed"})
    seed = request.seed if request.seed is not None else random.SystemRandom().randrange(2**31)
    job_slots.reserve(session, settings, library)  # locks the quota space until commit
    job = Collage(library_id=library.id, params=params.to_dict(), preset=request.preset, seed=seed,
                  target_key=target.key, target_id=target.id, parent_id=parent_id,
                  created_by=principal.user_id, enqueued_at=now(),
                  team_id=access.collage_team(session, principal, library),
                  levels=params.levels)
    session.add(job)
    session.flush()
    events.publish(session, job.id, events.StateEvent(state="queued"))
    return job


def enqueue(queue: TaskQueue, job: Collage) -> None:
    """Send the job's task (the caller has committed the row)."""
    queue.send(RUN_COLLAGE, [job.id])


def list_collages(session: Session, principal: Principal, *, offset: int = 0,
                  limit: int = 50, library_id: str | None = None,
                  workspace: str | None = None, text: str | None = None
                  ) -> tuple[list[Collage], int]:
    """Visible collages, newest first; ``workspace``: ``"personal"`` (the caller's own,
    made outside any team) or a team id (made in it); ``text``: in the target's or the
    library's name (any case)."""
    where = [access.visible_collages(principal)]
    if library_id is not None:
        where.append(Collage.library_id == library_id)
    if workspace == "personal":
        where += [Collage.team_id.is_(None), Collage.created_by == principal.user_id]
    elif workspace:
        where.append(Collage.team_id == workspace)
    if text and text.strip():
        needle = text.strip().lower()
        names = sa.select(Target.id).where(sa.func.lower(Target.name).contains(
            needle, autoescape=True))
        libraries = sa.select(Library.id).where(sa.func.lower(Library.name).contains(
            needle, autoescape=True))
        where.append(sa.or_(Collage.target_id.in_(names), Collage.library_id.in_(libraries)))
    query = (sa.select(Collage).where(*where).order_by(Collage.created_at.desc(), Collage.id)
             .offset(offset).limit(limit))
    rows = list(session.scalars(query))
    total = session.scalar(sa.select(sa.func.count()).select_from(Collage).where(*where)) or 0
    return rows, total


def cancel(session: Session, principal: Principal, collage_id: str) -> Collage:
    """Cancel at once if queued; a running job stops at its worker's next progress point."""
    job = access.collage(session, principal, collage_id, Action.WRITE)
    if CollageState(job.state).finished:
        msg = f"the job has already {job.state.value}"
        raise Conflict(msg, code="job_finished")
    if job.state == CollageState.QUEUED:
        mark_finished(job, CollageState.CANCELLED)
        events.publish(session, job.id, events.CancelledEvent())
    else:
        job.cancel_requested = True
    session.flush()
    return job


def rerun(session: Session, principal: Principal, settings: Settings, collage_id: str,
          changes: Mapping[str, Any], *, preset: str | None = None,
          seed: int | None = None, keep_seed: bool = True) -> Collage:
    """A new job with this one's target, library and parameters, ``changes`` applied."""
    job = access.collage(session, principal, collage_id, Action.USE)
    target = session.get(Target, job.target_id) if job.target_id else None
    if target is None:
        raise NotFound("the target of this collage is gone", code="target_not_found")
    # this job's resolved parameters, or a fresh preset, with the changes on top
    params = (dict(job.params) if preset is None else {}) | dict(changes)
    preset = preset or job.preset
    new_seed = seed if seed is not None else (job.seed if keep_seed else None)
    request = JobRequest(library_id=job.library_id, params=params, preset=preset,
                         seed=new_seed, target_id=target.id)
    return create_collage(session, principal, settings, request, target, parent_id=job.id)

