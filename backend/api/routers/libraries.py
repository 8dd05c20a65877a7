from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, File, Query, Response, UploadFile, status

from backend.api.deps import (
    CurrentUser,
    Offset,
    PlainText,
    QueueDep,
    SessionDep,
    SettingsDep,
    StorageDep,
)
from backend.api.routers.files import stored_image
from backend.api.schemas.errors import ERROR_RESPONSES
from backend.api.schemas.libraries import (
    FileResultOut,
    ImageOut,
    ImagePage,
    LibraryCreate,
    LibraryOut,
    LibraryPage,
    LibraryUpdate,
    ShareCreate,
    UploadOut,
)
from backend.db.models import PhotoState
from backend.services import access, libraries, shares, uploads
from backend.services.access import Action
from backend.services.errors import NotFound

router = APIRouter(prefix="/libraries", tags=["libraries"],
                   responses=ERROR_RESPONSES,
                   dependencies=[PlainText])


def _out(session, principal, library) -> LibraryOut:
    return LibraryOut.of(library, libraries.state_counts(session, library.id),
                         libraries.describe(session, principal, library))


@router.post("", status_code=status.HTTP_201_CREATED, response_model=LibraryOut)
def create_library(body: LibraryCreate, session: SessionDep, me: CurrentUser) -> LibraryOut:
    """Create a library of photos, mine or a team's (``team_id``)."""
    library = libraries.create(session, me, body.name, body.team_id)
    session.commit()
    return _out(session, me, library)


@router.get("", response_model=LibraryPage)
def list_libraries(session: SessionDep, me: CurrentUser,
                   offset: Offset = 0,
                   limit: Annotated[int, Query(ge=1, le=200)] = 50,
                   team_id: str | None = None) -> LibraryPage:
    """The libraries I can use (mine, my teams', shared with them), paged."""
    page = libraries.list_libraries(session, me, offset=offset, limit=limit, team_id=team_id)
    return LibraryPage(items=[_out(session, me, lib) for lib in page.items], total=page.total,
                       offset=offset, limit=limit)


@router.get("/{library_id}", response_model=LibraryOut)
def get_library(library_id: str, session: SessionDep, me: CurrentUser) -> LibraryOut:
    """A library, with its photo counts per index state."""
    return _out(session, me, access.library(session, me, library_id, Action.READ))


@router.patch("/{library_id}", response_model=LibraryOut)
def rename_library(library_id: str, body: LibraryUpdate, session: SessionDep,
                   me: CurrentUser) -> LibraryOut:
    """Rename a library."""
    library = libraries.rename(session, me, library_id, body.name)
    session.commit()
    return _out(session, me, library)


@router.delete("/{library_id}", status_code=status.HTTP_204_NO_CONTENT)
def delete_library(library_id: str, session: SessionDep, storage: StorageDep,
                   settings: SettingsDep, me: CurrentUser) -> Response:
    """Delete a library, its photos and the collages made from it."""
    libraries.delete(session, me, storage, settings, library_id)
    session.commit()
    return Response(status_code=status.HTTP_204_NO_CONTENT)


@router.post("/{library_id}/images", response_model=UploadOut,
             responses={200: {"description": "Per file: accepted, duplicate or rejected"}})
def upload_images(library_id: str, session: SessionDep, storage: StorageDep,
                  settings: SettingsDep, queue: QueueDep, me: CurrentUser,
                  files: Annotated[list[UploadFile], File(description="Images and/or .zip "
                                                                      "archives")]) -> UploadOut:
    """Upload photos and/or .zip archives (multipart ``files``); indexing is queued.

    Answered per file: ``accepted``, ``duplicate`` or ``rejected`` with the reason."""
    library = access.library(session, me, library_id, Action.WRITE)
    results = uploads.add_uploads(session, storage, settings, library,
                                  [(f.filename or "unnamed", f.file) for f in files],
                                  user_id=me.user_id)
    session.commit()
    accepted = sum(r.status == "accepted" for r in results)
    if accepted:
        libraries.queue_index(queue, library.id)
    return UploadOut(files=[FileResultOut(name=r.name, status=r.status, reason=r.reason,
                                          image_id=r.image_id) for r in results],
                     accepted=accepted,
                     duplicates=sum(r.status == "duplicate" for r in results),
                     rejected=sum(r.status == "rejected" for r in results))


@router.get("/{library_id}/images", response_model=ImagePage)
def list_images(library_id: str, session: SessionDep, me: CurrentUser,
                offset: Offset = 0,
                limit: Annotated[int, Query(ge=1, le=500)] = 100,
                state: PhotoState | None = None) -> ImagePage:
    """The library's photos, paged, with their index state and URLs."""
    page = libraries.list_photos(session, me, library_id, offset=offset, limit=limit,
                                 state=state)
    return ImagePage(items=[ImageOut.of(p) for p in page.items], total=page.total,
                     offset=offset, limit=limit)


@router.get("/{library_id}/images/{image_id}", response_model=ImageOut)
def get_image(library_id: str, image_id: str, session: SessionDep,
              me: CurrentUser) -> ImageOut:
    """One photo: its index state (and why it was rejected), size and URLs."""
    return ImageOut.of(access.photo(session, me, library_id, image_id, Action.READ))


@router.delete("/{library_id}/images/{image_id}", status_code=status.HTTP_204_NO_CONTENT)
def delete_image(library_id: str, image_id: str, session: SessionDep, storage: StorageDep,
                 queue: QueueDep, me: CurrentUser) -> Response:
    """Delete a photo from the library."""
    libraries.delete_photo(session, me, storage, library_id, image_id)
    session.commit()
    libraries.queue_index(queue, library_id)
    return Response(status_code=status.HTTP_204_NO_CONTENT)


@router.get("/{library_id}/images/{image_id}/thumbnail.jpg", response_class=Response,
            responses={200: {"content": {"image/jpeg": {}}}})
def image_thumbnail(library_id: str, image_id: str, session: SessionDep, storage: StorageDep,
                    me: CurrentUser):
    """A photo's JPEG thumbnail (made when it is indexed)."""
    photo = access.photo(session, me, library_id, image_id, Action.READ)
    if photo.thumbnail_key is None:
        raise NotFound("the thumbnail is made when the photo is indexed",
                       code="thumbnail_not_ready")
    return stored_image(storage, photo.thumbnail_key, f"thumbnail-{photo.id}")


@router.get("/{library_id}/images/{image_id}/original", response_class=Response,
            responses={200: {"content": {"image/*": {}}}})
def image_original(library_id: str, image_id: str, session: SessionDep, storage: StorageDep,
                   me: CurrentUser):
    """A photo's original file, as uploaded."""
    photo = access.photo(session, me, library_id, image_id, Action.READ)
    return stored_image(storage, photo.original_key, photo.original_name)


@router.post("/{library_id}/shares", status_code=status.HTTP_201_CREATED,
             response_model=LibraryOut)
def share_library(library_id: str, body: ShareCreate, session: SessionDep,
                  me: CurrentUser) -> LibraryOut:
    """Share with a team: at once if I am an owner or editor of it, else an offer that
    its owners accept (``shared_with`` tells ``active`` or ``pending``)."""
    library = access.library(session, me, library_id, Action.SHARE)
    shares.offer(session, me, library, body.team_id)
    session.commit()
    return _out(session, me, library)


@router.delete("/{library_id}/shares/{team_id}", status_code=status.HTTP_204_NO_CONTENT)
def unshare_library(library_id: str, team_id: str, session: SessionDep,
                    me: CurrentUser) -> Response:
    """Stop sharing (the library's managers), or decline or remove a share into my team
    (the receiving team's owners)."""
    shares.remove(session, me, library_id, team_id)
    session.commit()
    return Response(status_code=status.HTTP_204_NO_CONTENT)
