from __future__ import annotations

from datetime import datetime
from typing import Any, Literal

from pydantic import BaseModel, Field

from backend.api.schemas.base import RequestModel
from backend.api.urls import library_urls, photo_urls
from backend.db.models import Library, Photo, PhotoState


class LibraryCreate(RequestModel):
    name: str = Field(min_length=1, max_length=200)
    team_id: str | None = Field(None, description="A team library (editors); none = yours.")


class ShareCreate(RequestModel):
    team_id: str


class LibraryUpdate(RequestModel):
    name: str = Field(min_length=1, max_length=200)


class LibraryOut(BaseModel):
    id: str
    name: str
    photo_count: int
    states: dict[str, int]
    created_at: datetime
    updated_at: datetime
    owner: dict[str, Any]
    shared_with: list[dict[str, Any]]
    permissions: dict[str, bool]
    urls: dict[str, str]

    @classmethod
    def of(cls, library: Library, states: dict[str, int], about: dict[str, Any]) -> LibraryOut:
        return cls(id=library.id, name=library.name, photo_count=library.photo_count,
                   states=states, created_at=library.created_at, **about,
                   updated_at=library.updated_at,
                   urls=library_urls(library.id))


class LibraryPage(BaseModel):
    items: list[LibraryOut]
    total: int
    offset: int
    limit: int


class ImageOut(BaseModel):
    id: str
    name: str
    state: PhotoState
    reason: str | None
    width: int | None
    height: int | None
    size_bytes: int
    sha256: str
    created_at: datetime
    thumbnail_url: str | None
    original_url: str

    @classmethod
    def of(cls, photo: Photo) -> ImageOut:
        urls = photo_urls(photo.library_id, photo.id)
        return cls(id=photo.id, name=photo.original_name, state=photo.state,
                   reason=photo.reason, width=photo.width, height=photo.height,
                   size_bytes=photo.size_bytes, sha256=photo.sha256,
                   created_at=photo.created_at,
                   thumbnail_url=urls["thumbnail"] if photo.thumbnail_key else None,
                   original_url=urls["original"])


class ImagePage(BaseModel):
    items: list[ImageOut]
    total: int
    offset: int
    limit: int


class FileResultOut(BaseModel):
    name: str
    status: Literal["accepted", "duplicate", "rejected"]
    reason: str | None = None
    image_id: str | None = None


class UploadOut(BaseModel):
    files: list[FileResultOut]
    accepted: int
    duplicates: int
    rejected: int
