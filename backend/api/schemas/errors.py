"""The error envelope every route answers with, declared once for the OpenAPI schema."""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, Field


class ErrorDetail(BaseModel):
    code: str = Field(description="A stable machine-readable name, e.g. 'library_not_found'.")
    message: str = Field(description="What went wrong, for people.")
    details: dict[str, Any] = Field(default_factory=dict,
                                    description="E.g. the field or parameter at fault.")


class ErrorOut(BaseModel):
    """``{"error": {"code", "message", "details"}}`` (see ``backend/api/errors.py``)."""

    error: ErrorDetail


#: Besides its own answers, any route may refuse a request (401 not signed in, 403, 404,
#: 409, 413, 422, 429 with Retry-After), find the database down (503 with Retry-After) or
#: the storage full or unwritable (507).
ERROR_RESPONSES: dict[int | str, dict[str, Any]] = {
    "4XX": {"model": ErrorOut, "description": "Refused: the error says why"},
    503: {"model": ErrorOut, "description": "The database is not answering: retry after "
                                            "Retry-After seconds"},
    507: {"model": ErrorOut, "description": "The storage is full or cannot be written"},
}
