"""The audit log: who uploaded, deleted, shared, changed roles (visible to team owners)."""

from __future__ import annotations

from typing import Any

import sqlalchemy as sa
from sqlalchemy.orm import Session

from backend.db.models import AuditEntry


def record(session: Session, team_id: str | None, user_id: str | None, action: str,
           subject_type: str, subject_id: str | None, details: dict[str, Any] | None = None
           ) -> None:
    """Add an entry (committed with the caller's transaction). Never holds secrets."""
    session.add(AuditEntry(team_id=team_id, user_id=user_id, action=action,
                           subject_type=subject_type, subject_id=subject_id,
                           details=details or {}))


def entries(session: Session, team_id: str, *, limit: int = 200) -> list[AuditEntry]:
    return list(session.scalars(sa.select(AuditEntry).where(AuditEntry.team_id == team_id)
                                .order_by(AuditEntry.id.desc()).limit(limit)))
