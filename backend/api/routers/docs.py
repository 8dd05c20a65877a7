"""The API's documentation pages, ``/docs`` (Swagger UI) and ``/redoc`` (ReDoc), served
from our own origin and working offline.

The Swagger UI and ReDoc bundles come from the ``fastapi-offline`` package (its
``static/`` folder; nothing is fetched from a CDN). FastAPI's own pages start them
with an inline script, which the app's Content-Security-Policy forbids, so these
pages are ours: each loads the bundle and a small init file from
``backend/api/docs_assets/``, reading its settings from ``data-`` attributes.

``/docs`` runs under the app's policy unchanged. ``/redoc`` needs three things more,
and its policy adds only those (:func:`redoc_policy`): the ``<style>`` elements
ReDoc's styled-components add carry a nonce made per request; the one stylesheet its
bundle injects before any nonce is known (perfect-scrollbar's) is allowed by its
hash; its search index runs in a worker made from a ``blob:`` URL. Scripts stay
``'self'`` only. The bundle's one outside address (the footer's Redocly logo) is
replaced by a transparent pixel when we serve it, so the page asks nothing of
another origin.
"""

from __future__ import annotations

import html
import secrets
from functools import cache
from importlib.resources import files
from pathlib import Path

from fastapi import APIRouter, Request
from fastapi.responses import HTMLResponse, Response

from backend.api.headers import APP_CSP
from backend.services.errors import NotFound

_VENDOR = Path(str(files("fastapi_offline") / "static"))
_OURS = Path(__file__).resolve().parent.parent / "docs_assets"
ASSETS: dict[str, Path] = {
    "swagger-ui-bundle.js": _VENDOR / "swagger-ui-bundle.js",
    "swagger-ui.css": _VENDOR / "swagger-ui.css",
    "redoc.standalone.js": _VENDOR / "redoc.standalone.js",
    "favicon.png": _VENDOR / "favicon.png",
    "swagger-init.js": _OURS / "swagger-init.js",
    "redoc-init.js": _OURS / "redoc-init.js",
}
_MEDIA = {".js": "text/javascript", ".css": "text/css", ".png": "image/png"}
_ASSET_CACHE = "public, max-age=86400"

#: The inline stylesheets ReDoc's bundle (fastapi-offline 1.7.7) inserts without a nonce:
#: perfect-scrollbar's CSS, and the same <style> while still empty. A new bundle whose
#: CSS differs shows up as a CSP violation in tests/browser/test_security.py.
REDOC_STYLE_HASHES = ("'sha256-QMIg+bpjm3JdElJ388KYke01izlUW0UoNOeKjpMxdgc='",
                      "'sha256-47DEQpj8HBSa+/TImW+5JCeuQeRkm5NMpJWZG3hSuFU='")
_REDOC_LOGO = b"https://cdn.redoc.ly/redoc/logo-mini.svg"
_PIXEL = b"data:image/gif;base64,R0lGODlhAQABAIAAAAAAAP///yH5BAEAAAAALAAAAAABAAEAAAIBRAA7"

router = APIRouter(include_in_schema=False)

_PAGE = """<!doctype html>
<html lang="en">
<head>
  <meta charset="utf-8">
  <meta name="viewport" content="width=device-width, initial-scale=1">
  <title>{title}</title>
  <link rel="icon" href="/docs/assets/favicon.png">
{head}</head>
<body>
  {body}
  <script src="/docs/assets/{bundle}"></script>
  <script src="/docs/assets/{init}"></script>
</body>
</html>
"""


def _page(title: str, head: str, body: str, bundle: str, init: str) -> str:
    return _PAGE.format(title=html.escape(title), head=head, body=body, bundle=bundle,
                        init=init)


@router.get("/docs")
def swagger_ui(request: Request) -> HTMLResponse:
    """Swagger UI for ``/openapi.json``."""
    app = request.app
    page = _page(f"{app.title} - Swagger UI",
                 '  <link rel="stylesheet" href="/docs/assets/swagger-ui.css">\n',
                 f'<div id="swagger-ui" data-openapi-url="{html.escape(app.openapi_url)}">'
                 "</div>", "swagger-ui-bundle.js", "swagger-init.js")
    return HTMLResponse(page)


@router.get("/redoc")
def redoc(request: Request) -> HTMLResponse:
    """ReDoc for ``/openapi.json``; its injected styles carry this response's nonce."""
    app = request.app
    nonce = secrets.token_urlsafe(18)
    page = _page(f"{app.title} - ReDoc", "",
                 f'<div id="redoc" data-spec-url="{html.escape(app.openapi_url)}" '
                 f'data-nonce="{nonce}"></div>', "redoc.standalone.js", "redoc-init.js")
    return HTMLResponse(page, headers={"Content-Security-Policy": redoc_policy(nonce)})


def redoc_policy(nonce: str) -> str:
    """The app's policy plus what ReDoc needs: styles by ``nonce`` and by hash, a
    ``blob:`` worker."""
    styles = " ".join(("'self'", f"'nonce-{nonce}'", *REDOC_STYLE_HASHES))
    policy = APP_CSP.replace("style-src 'self'", f"style-src {styles}")
    return f"{policy}; worker-src blob:"


@cache
def _asset(name: str) -> bytes:
    data = ASSETS[name].read_bytes()
    return data.replace(_REDOC_LOGO, _PIXEL) if name == "redoc.standalone.js" else data


@router.get("/docs/assets/{name}")
def docs_asset(name: str) -> Response:
    """One of the documentation pages' files (:data:`ASSETS`), by name."""
    if name not in ASSETS:
        raise NotFound(f"no documentation asset {name!r}", code="not_found")
    return Response(_asset(name), media_type=_MEDIA[ASSETS[name].suffix],
                    headers={"Cache-Control": _ASSET_CACHE})
