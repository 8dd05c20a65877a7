"""The base of every request body model."""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, field_validator


def contains_nul(value: Any) -> bool:
    """Whether a string in ``value`` (at any depth of dicts and lists, keys too) holds NUL."""
    if isinstance(value, str):
        return "\x00" in value
    if isinstance(value, dict):
        return any(contains_nul(key) or contains_nul(item) for key, item in value.items())
    if isinstance(value, list | tuple):
        return any(contains_nul(item) for item in value)
    return False


class RequestModel(BaseModel):
    """A request body. No text in it may hold a NUL character: PostgreSQL cannot store
    one, and no name, id or e-mail address has one (422 naming the field)."""

    @field_validator("*", mode="after")
    @classmethod
    def _no_nul(cls, value: Any) -> Any:
        if contains_nul(value):
            msg = "must not contain NUL characters"
            raise ValueError(msg)
        return value
