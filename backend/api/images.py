"""Images the API draws for the browser from stored job data (not stored themselves)."""

from __future__ import annotations

import io

import numpy as np
from PIL import Image

from backend.storage import Storage


def label_png(storage: Storage, layers_key: str) -> bytes:
    """A job's label map as an 8-bit RGB PNG (tile index = R + 256 G) for canvases."""
    with storage.open(layers_key) as handle:
        labels = np.load(io.BytesIO(handle.read()))["labels"].astype(np.int64)
    rgb = np.zeros((*labels.shape, 3), np.uint8)
    rgb[..., 0] = labels & 0xFF
    rgb[..., 1] = (labels >> 8) & 0xFF
    out = io.BytesIO()
    Image.fromarray(rgb).save(out, "PNG", compress_level=6)
    return out.getvalue()
