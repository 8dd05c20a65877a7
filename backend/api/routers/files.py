"""Serving stored objects: typed by what they are, never by what their name says.

Every stored image (an uploaded target or original, a thumbnail, a pass image, a
result, an animation, a print render) is served with the media type of the format
its header parses as (:func:`backend.services.images.sniff_format`), only among the
image types Photocollage accepts; anything else is ``application/octet-stream`` and
an attachment. The file name offered is the sanitised stem of the stored name with
the extension of the real format (``cat.html`` holding a JPEG is ``cat.jpg``).
Opened by itself, a stored file gets a policy of its own (:data:`FILE_CSP`): no
script, no plugin, a sandbox. Objects are immutable, so they are cached for good.
"""

from __future__ import annotations

import hashlib
import io
import json
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any
from urllib.parse import quote

from fastapi.responses import FileResponse, Response

from backend.services.images import MEDIA_TYPES, sniff_format
from backend.storage import Storage

IMMUTABLE = "private, max-age=31536000, immutable"

#: The policy of a stored file opened by itself (it replaces the app's, see
#: ``backend.api.headers``): nothing loads but the image, scripts never run (``sandbox``
#: without ``allow-scripts``, which also gives the document an opaque origin). Inline
#: styles are the browser's own image viewer's (it centres and scales the image).
FILE_CSP = ("default-src 'none'; img-src 'self'; style-src 'unsafe-inline'; "
            "frame-ancestors 'none'; sandbox")

_UNSAFE = re.compile(r"[^\w.-]+")
_MAX_STEM = 100


def safe_filename(name: str | None, extension: str, default: str = "file") -> str:
    """``name``'s stem made safe for a ``Content-Disposition`` and a downloads folder
    (letters, digits, ``_.-``; no leading dot; at most 100 characters), with
    ``extension`` (the real format's, e.g. ``.jpg``) instead of its own."""
    base = (name or "").replace("\\", "/").rsplit("/", 1)[-1]
    stem = base.rsplit(".", 1)[0] if "." in base.lstrip(".") else base
    stem = _UNSAFE.sub("_", stem).strip("._")[:_MAX_STEM] or default
    return f"{stem}{extension}"


def content_disposition(kind: str, filename: str) -> str:
    """``inline`` or ``attachment`` with ``filename`` (RFC 6266: ``filename*`` if it is
    not plain ASCII)."""
    quoted = quote(filename)
    if quoted == filename:
        return f'{kind}; filename="{filename}"'
    return f"{kind}; filename*=utf-8''{quoted}"


def file_headers(kind: str, filename: str, key: str | None = None, *,
                 cache: str | None = None) -> dict[str, str]:
    """Disposition, caching and policy headers of a stored (immutable) object
    (``cache``: another ``Cache-Control`` for an answer that may change)."""
    headers = {"Content-Disposition": content_disposition(kind, filename),
               "Cache-Control": cache or IMMUTABLE, "Content-Security-Policy": FILE_CSP}
    if key is not None:
        headers["ETag"] = f'"{key[3:67]}"'
    return headers


def _tag(identity: str) -> dict[str, str]:
    return {"ETag": f'"{hashlib.sha256(identity.encode()).hexdigest()[:32]}"'}


def _existing(storage: Storage, key: str) -> Path:
    path = storage.path(key)
    if not path.exists():
        raise FileNotFoundError(key)
    return path


def stored_image(storage: Storage, key: str, name: str, *,
                 download: bool = False) -> FileResponse:
    """The image at ``key`` as the type its header says, offered as ``name`` (with the
    real extension): inline, or as an attachment if ``download``. A stored object that is
    not an accepted image is sent as ``application/octet-stream``, always an attachment.
    Raises FileNotFoundError if the object is gone."""
    path = _existing(storage, key)
    kind = sniff_format(path)
    if kind is None:
        media, extension, disposition = "application/octet-stream", ".bin", "attachment"
    else:
        media, extension = MEDIA_TYPES[kind]
        disposition = "attachment" if download else "inline"
    return FileResponse(path, media_type=media, headers=file_headers(
        disposition, safe_filename(name, extension), key))


def stored_json(storage: Storage, key: str, name: str,
                shown: Callable[[Any], Any] = lambda document: document) -> Response:
    """A JSON document the service wrote (a plan) as the API shows it (``shown``: e.g.
    with its URLs), as an attachment named ``name``.json."""
    document = shown(json.loads(_existing(storage, key).read_bytes()))
    return Response(json.dumps(document).encode(), media_type="application/json",
                    headers=file_headers("attachment", safe_filename(name, ".json"), key))


def png_bytes(data: bytes, name: str) -> Response:
    """A PNG the service just encoded, inline, named ``name``.png."""
    return Response(data, media_type="image/png",
                    headers=file_headers("inline", safe_filename(name, ".png")))


def image_bytes(data: bytes, name: str, *, etag: str, cache: str | None = None) -> Response:
    """Image bytes read from a stored object (a tile of a stored pyramid), inline as the
    type their header parses as, like :func:`stored_image` (anything else goes out as
    ``application/octet-stream``, an attachment); ``etag`` names what they are."""
    kind = sniff_format(io.BytesIO(data))  # type: ignore[arg-type]  # Pillow reads files too
    if kind is None:
        media, extension, disposition = "application/octet-stream", ".bin", "attachment"
    else:
        (media, extension), disposition = MEDIA_TYPES[kind], "inline"
    headers = file_headers(disposition, safe_filename(name, extension), cache=cache)
    return Response(data, media_type=media, headers={**headers, **_tag(etag)})


def xml_bytes(data: bytes, name: str, *, etag: str, cache: str | None = None) -> Response:
    """An XML document the service wrote (a pyramid's DZI descriptor), inline."""
    headers = file_headers("inline", safe_filename(name, ".xml"), cache=cache)
    return Response(data, media_type="application/xml", headers={**headers, **_tag(etag)})
