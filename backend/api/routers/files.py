"""Serving stored objects (with caching headers: objects are immutable)."""

from __future__ import annotations

from fastapi.responses import FileResponse

from backend.storage import Storage

IMMUTABLE = "private, max-age=31536000, immutable"


def stored_file(storage: Storage, key: str, media_type: str,
                filename: str | None = None) -> FileResponse:
    """The object at ``key`` (raises FileNotFoundError if it is gone)."""
    path = storage.path(key)
    if not path.exists():
        raise FileNotFoundError(key)
    return FileResponse(path, media_type=media_type, filename=filename,
                        headers={"Cache-Control": IMMUTABLE, "ETag": f'"{key[3:67]}"'})
