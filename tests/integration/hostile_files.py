"""Files a hostile uploader sends (issue 13, finding 1): a real JPEG whose comment segment
holds a script, and markup dressed up as a JPEG.

The script leaves a marker wherever it runs (the document's title, a global, the origin's
``localStorage``), so a test can tell whether a browser ran it.
"""

from __future__ import annotations

import io

from PIL import Image

from tests.conftest import synthetic_photo

MARKER = "xss-ran"
SCRIPT = (f"<script>document.title='{MARKER}';window.xssRan=true;"
          f"try{{localStorage.setItem('xss','{MARKER}')}}catch(e){{}}</script>")


def script_jpeg(seed: int = 13, size: tuple[int, int] = (96, 128)) -> bytes:
    """A valid JPEG (it decodes) whose COM segment is an HTML page with :data:`SCRIPT`:
    served as ``text/html``, a browser runs it."""
    buffer = io.BytesIO()
    comment = f"<html><head><title>x</title></head><body>{SCRIPT}</body></html>".encode()
    Image.fromarray(synthetic_photo(*size, seed=seed)).save(buffer, "JPEG", quality=90,
                                                            comment=comment)
    return buffer.getvalue()


SVG = (b'<?xml version="1.0"?><svg xmlns="http://www.w3.org/2000/svg" width="10" '
       b'height="10"><script>document.title="' + MARKER.encode() + b'"</script>'
       b'<rect width="10" height="10"/></svg>')
HTML = b"<!doctype html><html><body>" + SCRIPT.encode() + b"</body></html>"
#: Markup renamed ``.jpg`` (and sent as ``image/jpeg``): must be refused at upload.
DISGUISED = {"svg": SVG, "html": HTML}
