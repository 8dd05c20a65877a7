"""Targets: the images a collage renders, uploaded once and reused by id."""

from __future__ import annotations

from typing import BinaryIO

import sqlalchemy as sa
from sqlalchemy.orm import Session

from backend.db.models import Target
from backend.services import access
from backend.services.access import Principal
from backend.services.errors import InvalidInput
from backend.services.images import inspect_image
from backend.settings import Settings
from backend.storage import ObjectTooLarge, Storage
from backend.storage.base import digest_of


def add_target(session: Session, storage: Storage, settings: Settings, name: str,
               stream: BinaryIO, *, owner_id: str | None = None) -> Target:
    """Store an uploaded target image (the same bytes are stored once)."""
    try:
        key = storage.put_stream(stream, suffix="", max_bytes=settings.max_image_bytes)
    except ObjectTooLarge:
        msg = f"the target is larger than the limit of {settings.max_image_bytes:,} bytes"
        raise InvalidInput(msg, code="target_too_large", details={"field": "target"}) from None
    try:
        info = inspect_image(storage.path(key), max_pixels=settings.max_target_pixels)
    except InvalidInput as exc:
        if not session.scalar(sa.select(sa.func.count()).where(Target.key == key)):
            storage.delete(key)
        raise InvalidInput(f"target {name!r}: {exc.message}", code=exc.code,
                           details={"field": "target"}) from None
    target = Target(sha256=digest_of(key), key=key, name=(name or "target")[-255:],
                    width=info.width, height=info.height, owner_id=owner_id)
    session.add(target)
    session.flush()
    return target


def list_targets(session: Session, principal: Principal, *, offset: int = 0,
                 limit: int = 50) -> tuple[list[Target], int]:
    where = access.visible_targets(principal)
    query = (sa.select(Target).where(where).order_by(Target.created_at.desc(), Target.id)
             .offset(offset).limit(limit))
    total = session.scalar(sa.select(sa.func.count()).select_from(Target).where(where)) or 0
    return list(session.scalars(query)), total

