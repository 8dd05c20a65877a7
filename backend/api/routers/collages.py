from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Annotated, Any

from fastapi import (
    APIRouter,
    Depends,
    File,
    Form,
    Query,
    Request,
    Response,
    UploadFile,
    status,
)
from fastapi.responses import JSONResponse
from pydantic import ValidationError, WithJsonSchema

from backend.api import urls
from backend.api.deps import (
    CurrentUser,
    Offset,
    PlainText,
    QueueDep,
    SessionDep,
    SettingsDep,
    StorageDep,
)
from backend.api.images import label_png
from backend.api.routers import prints as print_routes
from backend.api.routers.files import png_bytes, stored_image, stored_json
from backend.api.schemas.collages import (
    PARAMS_DESCRIPTION,
    CollageCreate,
    CollageOut,
    CollagePage,
    PresetName,
    RerunRequest,
    TargetOut,
    TargetPage,
)
from backend.api.schemas.errors import ERROR_RESPONSES
from backend.db.models import CollagePass, CollageState
from backend.services import access, collage_deletion, collages, targets, uploads
from backend.services.access import Action
from backend.services.errors import Conflict, InvalidInput, NotFound

router = APIRouter(tags=["collages"], responses=ERROR_RESPONSES,
                   dependencies=[PlainText])
router.include_router(print_routes.router)  # prints and the deep-zoom pyramid

#: The JSON body beside the multipart form FastAPI describes from
#: :func:`_create_request`'s parameters (one operation, two content types).
_CREATE_BODY = {
    "requestBody": {
        "content": {
            "application/json": {"schema": CollageCreate.model_json_schema()},
            "multipart/form-data": {"schema": {"required": ["library_id"]}},
        },
        "required": True,
    }
}
_FIELDS = CollageCreate.model_fields


@dataclass(frozen=True, slots=True)
class CreateRequest:
    """What ``POST /collages`` asks for: the fields, and the target's upload if any."""

    body: CollageCreate
    upload: UploadFile | None


#: Form fields' text, documented as the JSON fields' types: FastAPI hands the text over
#: unchanged and :class:`CollageCreate` validates it, as it validates a JSON body.
Text = Annotated[str | None, WithJsonSchema({"type": "string"})]
Seed = Annotated[str | None, WithJsonSchema({"type": "integer"})]
#: The optional upload as a plain binary string: Swagger UI shows a file picker for
#: that, not for the ``anyOf [binary, null]`` FastAPI writes for ``UploadFile | None``.
Upload = Annotated[UploadFile | None, WithJsonSchema({"type": "string", "format": "binary"})]


def _invalid(exc: ValidationError) -> InvalidInput:
    """The first error of a :class:`CollageCreate`, naming its field (422 ``invalid``)."""
    first = exc.errors()[0]
    field = ".".join(str(p) for p in first["loc"]) or "body"
    return InvalidInput(f"{field}: {first['msg']}", code="invalid", details={"field": field})


def _form_fields(params: str, **form: str | None) -> dict[str, Any]:
    """The form's fields as :class:`CollageCreate` reads them: ``params`` parsed as JSON,
    the fields left out (or empty) absent."""
    try:
        parsed = json.loads(params)
    except json.JSONDecodeError as exc:
        raise InvalidInput(f"params: not valid JSON ({exc})", code="invalid",
                           details={"field": "params"}) from None
    return {"params": parsed, **{name: value for name, value in form.items() if value is not None}}


async def _create_request(
    request: Request,
    target: Annotated[Upload, File(
        description="The target image (or name one as `target_id`).")] = None,
    library_id: Annotated[Text, Form(
        description=_FIELDS["library_id"].description)] = None,
    target_id: Annotated[Text, Form(description=_FIELDS["target_id"].description)] = None,
    preset: Annotated[PresetName, Form(description=_FIELDS["preset"].description)] = "balanced",
    params: Annotated[str, Form(description="A JSON object. " + PARAMS_DESCRIPTION)] = "{}",
    seed: Annotated[Seed, Form(description=_FIELDS["seed"].description)] = None,
) -> CreateRequest:
    """The request's fields: FastAPI reads a multipart form into the parameters; any
    other body is JSON. Both are validated as :class:`CollageCreate` (422 naming the
    field)."""
    kind = request.headers.get("content-type", "")
    if kind.startswith("multipart/form-data"):
        fields = _form_fields(library_id=library_id, target_id=target_id, preset=preset,
                              params=params, seed=seed)
        upload = target
    elif kind.startswith("application/x-www-form-urlencoded"):  # read by FastAPI already
        raise InvalidInput("the body must be JSON or a multipart form", code="invalid")
    else:
        try:
            fields, upload = json.loads(await request.body()), None
        except (json.JSONDecodeError, UnicodeDecodeError):
            raise InvalidInput("the body must be JSON or a multipart form",
                               code="invalid") from None
    try:
        return CreateRequest(CollageCreate.model_validate(fields), upload)
    except ValidationError as exc:
        raise _invalid(exc) from None


@router.post("/collages", status_code=status.HTTP_202_ACCEPTED, response_model=CollageOut,
             openapi_extra=_CREATE_BODY)
def create_collage(me: CurrentUser,  # first: who asks is known before the body is read
                   create: Annotated[CreateRequest, Depends(_create_request)],
                   session: SessionDep, storage: StorageDep, settings: SettingsDep,
                   queue: QueueDep) -> JSONResponse:
    """Start a collage: a target (uploaded as ``target`` or ``target_id``) and a library.

    JSON or a multipart form; ``preset`` and ``params`` set the engine's parameters
    (``GET /params/schema``). Answers ``202`` with the queued job and its ``Location``;
    follow it with ``GET /collages/{collage_id}/events``."""
    body, upload = create.body, create.upload
    if upload is not None:
        target = targets.add_target(session, storage, settings,
                                    uploads.client_file_name(upload.filename, "target"),
                                    upload.file, owner_id=me.user_id)
    elif body.target_id is not None:
        target = access.target(session, me, body.target_id, Action.READ)
    else:
        raise InvalidInput("give a target: upload one as 'target' or name an earlier one as "
                           "'target_id'", code="target_required", details={"field": "target"})
    request = collages.JobRequest(library_id=body.library_id, params=body.params,
                                  preset=body.preset, seed=body.seed, target_id=target.id)
    job = collages.create_collage(session, me, settings, request, target)
    session.commit()
    collages.enqueue(queue, job)
    out = CollageOut.of(job)
    return JSONResponse(out.model_dump(mode="json"), status_code=202,
                        headers={"Location": out.urls["self"]})


@router.get("/collages", response_model=CollagePage)
def list_collages(session: SessionDep, me: CurrentUser,
                  offset: Offset = 0,
                  limit: Annotated[int, Query(ge=1, le=200)] = 50,
                  library_id: str | None = None,
                  workspace: Annotated[str | None, Query(
                      description="`personal` (mine, made outside any team) or a team id "
                                  "(made in that team)")] = None,
                  q: Annotated[str | None, Query(max_length=200, description="Text in the "
                                                 "target's or the library's name")] = None,
                  ) -> CollagePage:
    """My collages and my teams', newest first, paged (optionally of one library,
    workspace, or with a text in the target's or library's name)."""
    rows, total = collages.list_collages(session, me, offset=offset, limit=limit,
                                     library_id=library_id, workspace=workspace, text=q)
    return CollagePage(items=[CollageOut.of(r) for r in rows], total=total, offset=offset,
                       limit=limit)


@router.get("/collages/{collage_id}", response_model=CollageOut)
def get_collage(collage_id: str, session: SessionDep, me: CurrentUser) -> CollageOut:
    """A collage job: state, stage and percent, parameters, metrics, passes, URLs."""
    return CollageOut.of(access.collage(session, me, collage_id, Action.READ))


@router.post("/collages/{collage_id}/cancel", response_model=CollageOut)
def cancel_collage(collage_id: str, session: SessionDep, me: CurrentUser) -> CollageOut:
    """Cancel a queued or running collage (it stops at its next progress point)."""
    job = collages.cancel(session, me, collage_id)
    session.commit()
    return CollageOut.of(job)


@router.delete("/collages/{collage_id}", status_code=status.HTTP_204_NO_CONTENT)
def delete_collage(collage_id: str, session: SessionDep, storage: StorageDep,
                   me: CurrentUser) -> Response:
    """Delete a queued or finished collage, its passes and print renders (409 while it runs:
    cancel it first)."""
    collage_deletion.delete_collage(session, me, storage, collage_id)
    session.commit()
    return Response(status_code=status.HTTP_204_NO_CONTENT)


@router.get("/collages/{collage_id}/target", response_class=Response,
            responses={200: {"content": {"image/*": {}}}})
def collage_target(collage_id: str, session: SessionDep, storage: StorageDep,
                   me: CurrentUser):
    """The target the collage was made from (its own copy: kept if the target is deleted)."""
    job = access.collage(session, me, collage_id, Action.READ)
    return stored_image(storage, job.target_key, f"collage-{job.id}-target")


@router.post("/collages/{collage_id}/rerun", status_code=status.HTTP_202_ACCEPTED,
             response_model=CollageOut)
def rerun_collage(collage_id: str, body: RerunRequest, session: SessionDep,
                  settings: SettingsDep, queue: QueueDep, me: CurrentUser) -> CollageOut:
    """Run the collage again with changed ``params`` (same target, library, seed)."""
    job = collages.rerun(session, me, settings, collage_id, body.params, preset=body.preset,
                     seed=body.seed, keep_seed=not body.new_seed)
    session.commit()
    collages.enqueue(queue, job)
    return CollageOut.of(job)


_PASS_FILES = {"collage": "image_key", "error": "error_map_key", "tiles": "active_key"}


@router.get("/collages/{collage_id}/passes/{level}/{kind}.png", response_class=Response,
            responses={200: {"content": {"image/png": {}}}})
def pass_image(collage_id: str, level: int, kind: str, session: SessionDep,
               storage: StorageDep, me: CurrentUser):
    """A published pass's PNG: ``collage``, ``error`` (its error map) or ``tiles``."""
    job = access.collage(session, me, collage_id, Action.READ)
    if kind not in _PASS_FILES:
        raise NotFound(f"no pass image {kind!r}: one of collage, error, tiles",
                       code="not_found")
    row = next((p for p in job.passes if p.level == level), None)
    key = getattr(row, _PASS_FILES[kind]) if isinstance(row, CollagePass) else None
    if key is None:
        raise NotFound(f"pass {level} has no {kind} image (yet)", code="pass_not_found")
    return stored_image(storage, key, f"collage-{job.id}-pass-{level}-{kind}")


def _finished(job) -> None:
    if job.state != CollageState.SUCCEEDED:
        raise Conflict(f"the collage is {job.state.value}, not finished",
                       code="not_ready", details={"state": job.state.value})


@router.get("/collages/{collage_id}/result.png", response_class=Response,
            responses={200: {"content": {"image/png": {}}}})
def result_image(collage_id: str, session: SessionDep, storage: StorageDep, me: CurrentUser):
    """The finished collage, as a PNG download (409 until it succeeded)."""
    job = access.collage(session, me, collage_id, Action.READ)
    _finished(job)
    return stored_image(storage, job.result_key, f"collage-{job.id}", download=True)


@router.get("/collages/{collage_id}/animation.gif", response_class=Response,
            responses={200: {"content": {"image/gif": {}}}})
def passes_animation(collage_id: str, session: SessionDep, storage: StorageDep,
                     me: CurrentUser):
    """The finished collage's passes as an animated GIF."""
    job = access.collage(session, me, collage_id, Action.READ)
    _finished(job)
    if job.animation_key is None:
        raise NotFound("this collage has no animation", code="not_found")
    return stored_image(storage, job.animation_key, f"collage-{job.id}-passes", download=True)


@router.get("/collages/{collage_id}/labels.png", response_class=Response,
            responses={200: {"content": {"image/png": {}}}})
def label_map(collage_id: str, session: SessionDep, storage: StorageDep, me: CurrentUser):
    """Which tile of the plan owns each pixel, for the browser: tile = R + 256 G."""
    job = access.collage(session, me, collage_id, Action.READ)
    _finished(job)
    data = label_png(storage, job.layers_key)
    return png_bytes(data, f"collage-{job.id}-labels")


@router.get("/collages/{collage_id}/plan")
def collage_plan(collage_id: str, session: SessionDep, storage: StorageDep, me: CurrentUser):
    """The finished collage's plan (JSON): each tile, its photo and thumbnail URL."""
    job = access.collage(session, me, collage_id, Action.READ)
    _finished(job)
    return stored_json(storage, job.plan_key, f"collage-{job.id}-plan", urls.plan_with_urls)


@router.post("/targets", status_code=status.HTTP_201_CREATED, response_model=TargetOut,
             tags=["targets"],
             responses={200: {"model": TargetOut, "description": "The same image was "
                                                                 "uploaded before: that target"}})
def upload_target(file: Annotated[UploadFile, File(description="The target image")],
                  session: SessionDep, storage: StorageDep,
                  settings: SettingsDep, me: CurrentUser) -> JSONResponse:
    """Upload a target image, to make collages of it (``target_id``); the same bytes again
    answer the earlier target (200)."""
    target, new = targets.store_target(session, storage, settings,
                                       uploads.client_file_name(file.filename, "target"),
                                       file.file, owner_id=me.user_id)
    session.commit()
    return JSONResponse(TargetOut.of(target).model_dump(mode="json"),
                        status_code=201 if new else 200)


@router.get("/targets", response_model=TargetPage, tags=["targets"])
def list_targets(session: SessionDep, me: CurrentUser,
                 offset: Offset = 0,
                 limit: Annotated[int, Query(ge=1, le=200)] = 50) -> TargetPage:
    """My targets, newest first, paged."""
    rows, total = targets.list_targets(session, me, offset=offset, limit=limit)
    return TargetPage(items=[TargetOut.of(t) for t in rows], total=total, offset=offset,
                      limit=limit)


@router.get("/targets/{target_id}", response_model=TargetOut, tags=["targets"])
def get_target(target_id: str, session: SessionDep, me: CurrentUser) -> TargetOut:
    """A target: name, size, image URL."""
    return TargetOut.of(access.target(session, me, target_id, Action.READ))


@router.delete("/targets/{target_id}", status_code=status.HTTP_204_NO_CONTENT,
               tags=["targets"])
def delete_target(target_id: str, session: SessionDep, storage: StorageDep,
                  me: CurrentUser) -> Response:
    """Delete a target I uploaded; the collages made from it keep showing their copy."""
    targets.delete_target(session, me, storage, target_id)
    session.commit()
    return Response(status_code=status.HTTP_204_NO_CONTENT)


@router.get("/targets/{target_id}/image", response_class=Response, tags=["targets"],
            responses={200: {"content": {"image/*": {}}}})
def target_image(target_id: str, session: SessionDep, storage: StorageDep, me: CurrentUser):
    """A target's image file."""
    target = access.target(session, me, target_id, Action.READ)
    return stored_image(storage, target.key, target.name)


@router.get("/params/schema", tags=["params"])
def params_schema() -> dict[str, Any]:
    """Every engine parameter (default, range, explanation, group) and the presets.

    Its names are what ``params`` of ``POST /collages`` and of a rerun accept;
    ``x-presets`` holds each preset's values."""
    return collages.parameter_schema()
