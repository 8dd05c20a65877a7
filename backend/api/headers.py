"""Security headers on every response (plain ASGI, so streams and files pass untouched).

The app's Content-Security-Policy allows only its own origin: scripts from files
(no inline script, no ``eval``), styles from files (no inline ``style=""`` or
``<style>``), images also from ``data:`` (the favicon) and ``blob:`` (a target's
preview, a print render to save). One inline ``<style>`` is allowed by its hash: the
rule the vendored OpenSeadragon (the deep-zoom viewer, ``frontend/vendor/openseadragon``)
inserts (no focus outline on touch screens), :data:`OPENSEADRAGON_STYLE`. A response that
brings its own policy keeps it: stored files (``backend.api.routers.files.FILE_CSP``) and
the API docs pages.
"""

from __future__ import annotations

from starlette.datastructures import MutableHeaders
from starlette.types import ASGIApp, Message, Receive, Scope, Send

#: The hash of the one ``<style>`` OpenSeadragon 6.1.1 inserts (its ``textContent``,
#: ``@media (hover: none) { .openseadragon-canvas:focus { outline: none !important; } }``
#: with its own spacing); a new version of the viewer may need a new hash.
OPENSEADRAGON_STYLE = "'sha256-9xTiqzfwFaL2SGb1rmr8gysEwVVjIvqWAgmZgqFqpEE='"

APP_CSP = "; ".join((
    "default-src 'self'",
    "script-src 'self'",
    f"style-src 'self' {OPENSEADRAGON_STYLE}",
    "img-src 'self' data: blob:",
    "object-src 'none'",
    "base-uri 'none'",
    "frame-ancestors 'none'",
    "form-action 'self'",
))

#: Set on every response that does not set the header itself.
DEFAULT_HEADERS: tuple[tuple[str, str], ...] = (
    ("Content-Security-Policy", APP_CSP),
    ("X-Content-Type-Options", "nosniff"),
    ("X-Frame-Options", "DENY"),
    ("Referrer-Policy", "same-origin"),
    ("Cross-Origin-Opener-Policy", "same-origin"),
)


class SecurityHeaders:
    """Adds :data:`DEFAULT_HEADERS` to each HTTP response's start message."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return

        async def send_with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                headers = MutableHeaders(scope=message)
                for name, value in DEFAULT_HEADERS:
                    headers.setdefault(name, value)
            await send(message)

        await self.app(scope, receive, send_with_headers)
