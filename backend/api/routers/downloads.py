"""Downloads made on demand from a finished collage's stored files: every pass in a zip."""

from __future__ import annotations

from fastapi import APIRouter
from fastapi.responses import StreamingResponse

from backend.api.deps import CurrentUser, PlainText, SessionDep, StorageDep
from backend.api.routers.files import content_disposition
from backend.api.schemas.errors import ERROR_RESPONSES
from backend.services import access, pass_downloads
from backend.services.access import Action

router = APIRouter(tags=["collages"], responses=ERROR_RESPONSES, dependencies=[PlainText])


@router.get("/collages/{collage_id}/passes.zip", response_class=StreamingResponse,
            responses={200: {"content": {"application/zip": {}}}})
def passes_zip(collage_id: str, session: SessionDep, storage: StorageDep,
               me: CurrentUser) -> StreamingResponse:
    """Every pass's collage and error map, then the result, as a zip (409 until it succeeded)."""
    job = access.collage(session, me, collage_id, Action.READ)
    files = pass_downloads.members(job)
    pass_downloads.check_stored(storage, files)
    return StreamingResponse(
        pass_downloads.stream(storage, files), media_type="application/zip",
        headers={"Content-Disposition": content_disposition(
            "attachment", f"collage-{job.id}-passes.zip"), "Cache-Control": "private, no-cache"})
