from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any, Literal

from pydantic import BaseModel, Field, WithJsonSchema

from backend import events
from backend.api.schemas.base import RequestModel
from backend.api.urls import job_urls, pass_urls, print_urls, target_url
from backend.db.models import Collage, CollagePass, CollageState, PrintJob, Target
from worker.engine.params import PRESETS

#: A preset's name: an enum of the engine's presets in the schema. Validated by the service
#: (``422 invalid_preset`` naming the parameter), so the schema is the only place it is listed.
PresetName = Annotated[str, WithJsonSchema({"type": "string", "enum": list(PRESETS)})]
PARAMS_DESCRIPTION = ("Engine parameters by name, over the preset's values: "
                      "`GET /params/schema` lists every one with its default, range and "
                      "explanation, and each preset's values.")


class CollageCreate(RequestModel):
    """JSON form of ``POST /collages`` (the multipart form has the same fields,
    ``params`` as a JSON string, plus an optional ``target`` file)."""

    library_id: str = Field(description="The library whose photos make the collage.")
    target_id: str | None = Field(None, description="A target uploaded before "
                                  "(`POST /targets`); or upload one as the form's `target`.")
    preset: PresetName = Field("balanced", description="Where the parameters start: few large "
                               "tiles (`discernible`) to many small ones (`accurate`).")
    params: dict[str, Any] = Field(default_factory=dict, description=PARAMS_DESCRIPTION)
    seed: int | None = Field(None, description="Same seed, same collage (default: a new one).")


class RerunRequest(RequestModel):
    params: dict[str, Any] = Field(default_factory=dict, description="Changes to the job's "
                                   "parameters. " + PARAMS_DESCRIPTION)
    preset: PresetName | None = Field(None, description="Start from this preset instead of "
                                      "the job's own parameters.")
    seed: int | None = None
    new_seed: bool = Field(False, description="Draw a new seed instead of keeping the job's.")


class TargetOut(BaseModel):
    id: str
    name: str
    width: int
    height: int
    created_at: datetime
    url: str

    @classmethod
    def of(cls, target: Target) -> TargetOut:
        return cls(id=target.id, name=target.name, width=target.width, height=target.height,
                   created_at=target.created_at, url=target_url(target.id))


class TargetPage(BaseModel):
    items: list[TargetOut]
    total: int
    offset: int
    limit: int


class PassOut(BaseModel):
    """A published pass, in the shape of its ``pass`` event: its metrics, its tile counts
    and its images."""

    level: int
    metrics: dict[str, Any]
    tiles: int | None = None
    refined: int | None = None
    next_active: int | None = None
    urls: dict[str, str]

    @classmethod
    def of(cls, row: CollagePass) -> PassOut:
        """The pass of ``row``, whose ``metrics`` column holds the pass's record
        (``{"level", "tiles", "refined", "next_active", "metrics"}``)."""
        record = events.PassRecord.model_validate({"level": row.level, **(row.metrics or {})})
        return cls(level=row.level, metrics=record.metrics, tiles=record.tiles,
                   refined=record.refined, next_active=record.next_active,
                   urls=pass_urls(row.collage_id, row.level, active=bool(row.active_key)))


class CollageOut(BaseModel):
    id: str
    state: CollageState
    library_id: str
    library_name: str | None = Field(None, description="The library's name.")
    target_id: str | None = Field(description="None once the target was deleted (the "
                                  "collage keeps its copy: ``urls.target``).")
    target_name: str | None = Field(None, description="The target's file name.")
    created_by: str | None = Field(None, description="Who made it (None once they are gone).")
    team_id: str | None = Field(None, description="The team it was made in (its members see "
                                "it; its owners and editors may cancel and delete it).")
    parent_id: str | None
    preset: str
    params: dict[str, Any]
    seed: int | None
    stage: str | None
    pass_index: int | None = Field(None, description="The pass running (1-based).")
    passes_planned: int
    percent: float
    error: str | None
    metrics: dict[str, Any] | None
    timings: dict[str, Any] | None
    attempts: int
    worker: str | None = Field(None, description="host:pid running the job's current attempt.")
    created_at: datetime
    started_at: datetime | None
    finished_at: datetime | None
    passes: list[PassOut]
    urls: dict[str, str]

    @classmethod
    def of(cls, job: Collage) -> CollageOut:
        passes = [PassOut.of(p) for p in job.passes]
        return cls(id=job.id, state=job.state, library_id=job.library_id,
                   library_name=job.library.name if job.library else None,
                   target_name=job.target.name if job.target else None,
                   created_by=job.created_by, team_id=job.team_id,
                   target_id=job.target_id, parent_id=job.parent_id, preset=job.preset,
                   params=job.params, seed=job.seed, stage=job.stage,
                   pass_index=None if job.level is None else job.level + 1,
                   passes_planned=job.levels, percent=round(100.0 * job.progress, 1),
                   error=job.error, metrics=job.metrics, timings=job.timings,
                   attempts=job.attempts, worker=job.worker, created_at=job.created_at,
                   started_at=job.started_at, finished_at=job.finished_at, passes=passes,
                   urls=job_urls(job))


class CollagePage(BaseModel):
    items: list[CollageOut]
    total: int
    offset: int
    limit: int


class PrintRequest(RequestModel):
    """A print render: a pixel ``size``, or a physical ``length`` in ``unit`` at ``dpi``;
    a PNG, JPEG (``quality``) or TIFF file with the DPI written, or the deep-zoom pyramid
    (``dzi``) the result page's viewer reads."""

    size: int | None = Field(None, description="Long side in px: 4000, 8000, 12000, 16000 "
                             "(up to the install's limit) or the plan's own size.")
    length: float | None = Field(None, gt=0, le=10_000, description="Or the long side as a "
                                 "physical length in ``unit`` (printed at ``dpi``).")
    unit: Literal["cm", "in"] = "cm"
    dpi: Literal[150, 300] | None = Field(None, description="Pixels per inch written into "
                                          "the file; needed with ``length``.")
    format: Literal["png", "jpeg", "tiff", "dzi"] = "png"
    quality: int | None = Field(None, ge=1, le=100, description="JPEG quality (default 90).")


class PrintOut(BaseModel):
    id: str
    collage_id: str
    size: int
    format: str
    dpi: int = Field(description="Pixels per inch written into the file (0: none).")
    quality: int = Field(description="JPEG quality (0 for the other formats).")
    state: CollageState
    percent: float
    error: str | None
    attempts: int
    upscale: float | None = Field(description="Once rendered: the largest factor a tile's "
                                  "original photo is enlarged by.")
    upscaled_tiles: int | None = Field(description="Once rendered: how many tiles' photos "
                                       "are enlarged more than 2x (they print soft).")
    created_at: datetime
    started_at: datetime | None
    finished_at: datetime | None
    urls: dict[str, str] = Field(description="``file``: the file, once the render succeeded "
                                             "(``zoom``: the pyramid's DZI, for ``dzi``).")

    @classmethod
    def of(cls, render: PrintJob) -> PrintOut:
        return cls(id=render.id, collage_id=render.collage_id, size=render.size,
                   format=render.format, dpi=render.dpi, quality=render.quality,
                   state=render.state, percent=round(100.0 * render.progress, 1),
                   error=render.error, attempts=render.attempts, upscale=render.upscale,
                   upscaled_tiles=render.upscaled_tiles,
                   created_at=render.created_at, started_at=render.started_at,
                   finished_at=render.finished_at, urls=print_urls(render))


class PrintList(BaseModel):
    items: list[PrintOut]
    sizes: list[int] = Field(description="The sizes one may ask for (long side, px).")
    sharp_size: int | None = Field(None, description="The largest long side (px) at which "
                                   "no tile's original photo is enlarged more than 2x.")
