"""Print-size renders of a finished collage's plan (ALGORITHM.md section 8)."""

from __future__ import annotations

import io
import json
from datetime import UTC, datetime

import numpy as np

from backend.db.models import Collage, CollageState, PrintJob
from backend.storage import CorruptObject, StorageUnavailable
from worker.context import WorkerContext
from worker.engine.io import ImageDecodeError, encode_png, read_image
from worker.engine.render import render
from worker.engine.store import Library


def render_print(context: WorkerContext, print_id: str) -> str:
    """Render the print job's collage at its size into storage (idempotent)."""
    with context.sessions() as session:
        job = session.get(PrintJob, print_id)
        if job is None or job.state == CollageState.SUCCEEDED:
            return "nothing to do"
        collage = session.get(Collage, job.collage_id)
        job.state = CollageState.RUNNING
        session.commit()
        plan_key, layers_key, library_id, size = (collage.plan_key, collage.layers_key,
                                                  collage.library_id, job.size)
    storage = context.storage
    try:
        plan = json.loads(storage.read_bytes(plan_key))
        with np.load(io.BytesIO(storage.read_bytes(layers_key))) as layers:
            labels = layers["labels"].astype(np.int32)
            correction = layers["correction"].astype(np.float32)
            strength = layers["strength"].astype(np.float32)
        library = Library.open(context.settings.stores_dir / library_id)

        def load_photo(tile, shape):
            index = library.index_of(tile["photo"]["sha256"])
            source = library.source_path(index)
            if source is not None:
                try:
                    return read_image(source, min_long_side=max(shape))
                except (ImageDecodeError, OSError):
                    pass
            return library.preview(index)

        image = render(plan, labels, correction, strength, load_photo, size=size)
        key = storage.put_bytes(encode_png(image), suffix=".png")
        state, values = CollageState.SUCCEEDED, {"result_key": key, "error": None}
    except (OSError, KeyError, ValueError, StorageUnavailable, CorruptObject) as exc:
        state, values = CollageState.FAILED, {"error": f"the print render failed: {exc}"}
    with context.sessions() as session:
        job = session.get(PrintJob, print_id)
        if job is not None:
            job.state = state
            job.finished_at = datetime.now(UTC)
            for name, value in values.items():
                setattr(job, name, value)
            session.commit()
    return state.value
