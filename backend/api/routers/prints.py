"""Print renders of a finished collage and its deep-zoom pyramid.

A print is asked for with ``POST /collages/{id}/prints`` (a job); its file is a
download. The pyramid (a render of format ``dzi``) is read by the result page's viewer
through ``zoom.dzi`` and ``zoom_files/<level>/<col>_<row>.jpg``, access-checked like
the result image: a stranger gets 404. With ``?size=`` (the URLs the page uses) the
answer is one stored pyramid's and cached for good; without it, the largest finished
pyramid's, revalidated (a larger one may be made later).
"""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Path, Query, Response, status
from fastapi.responses import JSONResponse

from backend.api.deps import MAX_INT, CurrentUser, QueueDep, SessionDep, SettingsDep, StorageDep
from backend.api.routers.files import image_bytes, stored_image, xml_bytes
from backend.api.schemas.collages import PrintList, PrintOut, PrintRequest
from backend.db.models import CollageState
from backend.services import prints, pyramids

router = APIRouter()

#: Cache-Control of a pyramid answer without ``?size=``: the largest pyramid may change.
REVALIDATE = "private, no-cache"
#: ``?size=``: the long side of the pyramid meant (default: the largest finished one).
PyramidSize = Annotated[int | None, Query(ge=1, le=MAX_INT,
                                          description="The pyramid's long side (px).")]
#: A tile's level, column or row.
TileIndex = Annotated[int, Path(ge=0, le=MAX_INT)]
#: A print's long side in a path (a larger number was a 500 on PostgreSQL's integer column).
PrintSize = Annotated[int, Path(ge=1, le=MAX_INT, description="The long side (px).")]


@router.post("/collages/{collage_id}/prints", response_model=PrintOut,
             status_code=status.HTTP_202_ACCEPTED,
             responses={200: {"model": PrintOut, "description": "Already asked for: the same "
                                                                "render"}})
def request_print(collage_id: str, body: PrintRequest, session: SessionDep,
                  storage: StorageDep, settings: SettingsDep, queue: QueueDep,
                  me: CurrentUser) -> JSONResponse:
    """Queue a print render of the finished collage (a job in the concurrent-jobs quota);
    one render per size, format, DPI and quality: asking again answers the existing one
    (200)."""
    spec = prints.make_spec(size=body.size, length=body.length, unit=body.unit, dpi=body.dpi,
                            format=body.format, quality=body.quality)
    render, queued = prints.request_print(session, me, settings, storage, collage_id, spec)
    session.commit()
    if queued:
        prints.enqueue(queue, render)
    out = PrintOut.of(render).model_dump(mode="json")
    return JSONResponse(out, status_code=202 if queued else 200)


@router.get("/collages/{collage_id}/prints", response_model=PrintList)
def list_prints(collage_id: str, session: SessionDep, storage: StorageDep,
                settings: SettingsDep, me: CurrentUser) -> PrintList:
    """The collage's print renders and their states, and the sizes one may ask for."""
    job, rows = prints.list_prints(session, me, collage_id)
    if job.state != CollageState.SUCCEEDED:
        return PrintList(items=[PrintOut.of(r) for r in rows], sizes=[])
    return PrintList(items=[PrintOut.of(r) for r in rows],
                     sizes=prints.allowed_sizes(settings, prints.plan_size(storage, job)),
                     sharp_size=prints.sharp_size(session, storage, job))


@router.get("/collages/{collage_id}/prints/{size}.png", response_class=Response,
            responses={200: {"content": {"image/png": {}}}})
def print_file(collage_id: str, size: PrintSize, session: SessionDep, storage: StorageDep,
               me: CurrentUser):
    """The finished plain PNG render of ``size`` (never starts one: 409 while it runs,
    404 if not asked)."""
    render = prints.finished_print(session, me, collage_id, size)
    return stored_image(storage, render.result_key, f"collage-{collage_id}-{size}",
                        download=True)


@router.get("/collages/{collage_id}/prints/{print_id}/file", response_class=Response,
            responses={200: {"content": {"image/*": {}}}})
def render_file(collage_id: str, print_id: str, session: SessionDep, storage: StorageDep,
                me: CurrentUser):
    """Any finished print render's file (PNG, JPEG or TIFF), as a download."""
    render = prints.finished_render(session, me, collage_id, print_id)
    name = f"collage-{collage_id}-{render.size}" + (f"-{render.dpi}dpi" if render.dpi else "")
    return stored_image(storage, render.result_key, name, download=True)


@router.get("/collages/{collage_id}/zoom.dzi", response_class=Response,
            responses={200: {"content": {"application/xml": {}}}})
def zoom_descriptor(collage_id: str, session: SessionDep, storage: StorageDep,
                    me: CurrentUser, size: PyramidSize = None):
    """The Deep Zoom descriptor of the collage's pyramid of ``size`` px (default: the
    largest finished one); 404 if none was made, 409 while it is being made."""
    render = prints.finished_zoom(session, me, collage_id, size)
    return xml_bytes(pyramids.descriptor(storage, render.result_key), "zoom",
                     etag=render.result_key, cache=None if size else REVALIDATE)


@router.get("/collages/{collage_id}/zoom_files/{level}/{col}_{row}.jpg",
            response_class=Response, responses={200: {"content": {"image/jpeg": {}}}})
def zoom_tile(collage_id: str, level: TileIndex, col: TileIndex, row: TileIndex,
              session: SessionDep, storage: StorageDep, me: CurrentUser,
              size: PyramidSize = None):
    """One JPEG tile of the pyramid (``level`` 0 is one pixel; the deepest is the print's
    own pixels)."""
    render = prints.finished_zoom(session, me, collage_id, size)
    data = pyramids.tile(storage, render.result_key, level, col, row)
    return image_bytes(data, f"zoom-{level}-{col}-{row}",
                       etag=f"{render.result_key}/{level}/{col}_{row}",
                       cache=None if size else REVALIDATE)
