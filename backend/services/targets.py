"""Targets: the images a collage renders, uploaded once and reused by id.

The same bytes uploaded again by the same person give back their earlier target
(matched by SHA-256), not a second one. Deleting a target keeps the collages made from
it whole: each keeps its own reference to the target's file (``Collage.target_key``,
served by ``GET /collages/{id}/target``), so the file stays until the last of them goes;
only a rerun, which needs the target, is no longer possible.
"""

from __future__ import annotations

from typing import BinaryIO

import sqlalchemy as sa
from sqlalchemy.orm import Session

from backend.db.models import Collage, Target
from backend.services import access, audit
from backend.services.access import Action, Principal
from backend.services.errors import InvalidInput
from backend.services.images import inspect_image
from backend.services.uploads import discard_unreferenced
from backend.settings import Settings
from backend.storage import ObjectTooLarge, Storage
from backend.storage.base import digest_of


def add_target(session: Session, storage: Storage, settings: Settings, name: str,
               stream: BinaryIO, *, owner_id: str | None = None) -> Target:
    """Store an uploaded target image, or give back the owner's target of the same bytes."""
    return store_target(session, storage, settings, name, stream, owner_id=owner_id)[0]


def store_target(session: Session, storage: Storage, settings: Settings, name: str,
                 stream: BinaryIO, *, owner_id: str | None = None) -> tuple[Target, bool]:
    """The target of the uploaded bytes and whether it is new (False: the owner uploaded
    the same bytes before, and that target is returned as it is)."""
    try:
        key = storage.put_stream(stream, suffix="", max_bytes=settings.max_image_bytes)
    except ObjectTooLarge:
        msg = f"the target is larger than the limit of {settings.max_image_bytes:,} bytes"
        raise InvalidInput(msg, code="target_too_large", details={"field": "target"}) from None
    same = session.scalars(sa.select(Target).where(
        Target.sha256 == digest_of(key),
        Target.owner_id.is_(None) if owner_id is None else Target.owner_id == owner_id)
        .order_by(Target.created_at, Target.id).limit(1)).first()
    if same is not None:
        return same, False
    try:
        info = inspect_image(storage.path(key), max_pixels=settings.max_target_pixels)
    except InvalidInput as exc:
        discard_unreferenced(session, storage, [key])
        raise InvalidInput(f"target {name!r}: {exc.message}", code=exc.code,
                           details={"field": "target"}) from None
    target = Target(sha256=digest_of(key), key=key, name=(name or "target")[-255:],
                    width=info.width, height=info.height, owner_id=owner_id)
    session.add(target)
    session.flush()
    return target, True


def list_targets(session: Session, principal: Principal, *, offset: int = 0,
                 limit: int = 50) -> tuple[list[Target], int]:
    where = access.visible_targets(principal)
    query = (sa.select(Target).where(where).order_by(Target.created_at.desc(), Target.id)
             .offset(offset).limit(limit))
    total = session.scalar(sa.select(sa.func.count()).select_from(Target).where(where)) or 0
    return list(session.scalars(query)), total


def delete_target(session: Session, principal: Principal, storage: Storage,
                  target_id: str) -> int:
    """Delete the target (its owner, or an administrator); the number of collages made
    from it, which keep showing it. Its file goes once no collage refers to it."""
    target = access.target(session, principal, target_id, Action.DELETE)
    used = session.scalar(sa.select(sa.func.count()).where(Collage.target_id == target.id)) or 0
    audit.record(session, None, principal.user_id, "target.deleted", "target", target.id,
                 {"name": target.name, "collages": used})
    key = target.key
    session.execute(sa.update(Collage).where(Collage.target_id == target.id)
                    .values(target_id=None))
    session.delete(target)
    session.flush()
    discard_unreferenced(session, storage, [key])
    return used
