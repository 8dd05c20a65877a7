from __future__ import annotations

from typing import Any

import sqlalchemy as sa
from fastapi import APIRouter

from backend.api.deps import PlainText, SessionDep
from backend.api.schemas.errors import ERROR_RESPONSES

router = APIRouter(tags=["health"], responses=ERROR_RESPONSES,
                   dependencies=[PlainText])


@router.get("/health")
def health(session: SessionDep) -> dict[str, Any]:
    """Liveness plus a database round-trip (503 with Retry-After if it is down)."""
    session.execute(sa.text("select 1"))
    return {"status": "ok"}
