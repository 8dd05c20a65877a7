"""One delivery of a print render (ALGORITHM.md section 8): claim it with the job
lease, render the plan in horizontal strips, store the file (or the deep-zoom
pyramid), finish.

Memory is bounded whatever the size: the renderer holds one strip (float32 while it
is blended, then uint8) and the photos of the tiles that reach into it (uint8). A
plain PNG is compressed strip by strip as it comes into a file in the work directory;
a JPEG, a TIFF, a PNG with its DPI and the pyramid are written by libvips from a raw
render on disk (:mod:`worker.print_files`). The whole print is never in memory.
"""

from __future__ import annotations

import io
import json
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from datetime import timedelta
from pathlib import Path

import numpy as np

from backend.db.models import CollageState, PrintJob
from backend.services import job_lease, prints
from backend.storage import CorruptObject, StorageUnavailable
from worker import print_files
from worker.context import WorkerContext
from worker.engine.render import original_photos, render_png
from worker.engine.store import Library, StoreError
from worker.fanout import worker_name
from worker.reporting import Heartbeat, JobLost

#: zlib level of print PNGs (photographic content gains little from higher levels).
PNG_LEVEL = 6
#: A tile's photo enlarged more than this prints soft (the print says how many are).
SHARP_UPSCALE = prints.SHARP_UPSCALE


@dataclass(frozen=True, slots=True)
class PrintWork:
    """What one attempt renders: the print's id and attempt, its size, the collage's files."""

    print_id: str
    attempt: int
    size: int
    plan_key: str
    layers_key: str
    library_id: str
    output: print_files.Output


def render_print(context: WorkerContext, print_id: str) -> str:
    """Render the print job at its size into storage; what happened, as a word.

    Raises :class:`job_lease.Busy` while another live worker holds the print."""
    lease = timedelta(seconds=context.settings.job_lease_seconds)
    with context.sessions() as session:
        job = job_lease.claim_print(session, print_id, lease=lease, worker=worker_name())
        if job is None:
            return "nothing to do"
        collage = job.collage
        work = PrintWork(print_id, job.attempts, job.size, collage.plan_key,
                         collage.layers_key, collage.library_id,
                         print_files.Output(job.format, job.dpi, job.quality or 90))
    heartbeat = Heartbeat(context, print_id, work.attempt,
                          job_lease.heartbeat_interval(lease), model=PrintJob)
    heartbeat.start()
    try:
        key, upscale, upscaled = render_to_storage(context, work, heartbeat)
        state, values = CollageState.SUCCEEDED, {"result_key": key, "progress": 1.0,
                                                 "upscale": upscale,
                                                 "upscaled_tiles": upscaled}
    except JobLost:
        return "lost"
    except (OSError, KeyError, ValueError, StorageUnavailable, CorruptObject, StoreError) as exc:
        state, values = CollageState.FAILED, {"error": f"the print render failed: {exc}"}
    finally:
        heartbeat.stop()
    with context.sessions() as session:
        finished = job_lease.finish(session, print_id, work.attempt, state, model=PrintJob,
                                    **values)
        session.commit()
    return state.value if finished else "lost"


def render_to_storage(context: WorkerContext, work: PrintWork,
                      heartbeat: Heartbeat) -> tuple[str, float, int]:
    """Render ``work`` into the work directory and store it: its storage key, the largest
    factor a tile's original is enlarged by, and how many tiles are enlarged more than
    :data:`SHARP_UPSCALE` times."""
    storage = context.storage
    plan = json.loads(storage.read_bytes(work.plan_key))
    with np.load(io.BytesIO(storage.read_bytes(work.layers_key))) as layers:
        labels = layers["labels"].astype(np.int32)
        correction = layers["correction"].astype(np.float32)
        strength = layers["strength"].astype(np.float32)
    library = Library.open(context.settings.stores_dir / work.library_id)
    upscale, upscaled = enlargement(plan, library, work.size)
    load_photo = original_photos(library)
    on_rows = _progress(context, work, heartbeat)
    context.settings.work_dir.mkdir(parents=True, exist_ok=True)
    if work.output == print_files.Output("png"):
        with tempfile.NamedTemporaryFile(dir=context.settings.work_dir, prefix="print-",
                                         suffix=".png") as out:
            render_png(out, plan, labels, correction, strength, load_photo, size=work.size,
                       on_rows=on_rows, compress_level=PNG_LEVEL)
            out.flush()
            return storage.put_file(out.name, suffix=".png"), upscale, upscaled
    with tempfile.TemporaryDirectory(dir=context.settings.work_dir, prefix="print-") as tmp:
        # the rows are 90% of the work; libvips writes the file or pyramid after them
        out = print_files.render_file(Path(tmp), plan, labels, correction, strength,
                                      load_photo, size=work.size, output=work.output,
                                      on_rows=lambda done, total: on_rows(9 * done, 10 * total))
        key = storage.put_file(out, suffix=print_files.SUFFIXES[work.output.format])
        return key, upscale, upscaled


def enlargement(plan: dict, library: Library, size: int) -> tuple[float, int]:
    """How much a print of long side ``size`` enlarges its tiles' photos: the largest
    factor (print pixels per pixel of the original) and the number of tiles whose photo
    is enlarged more than :data:`SHARP_UPSCALE` times (``library.sizes`` holds the
    originals' (height, width))."""
    factor = size / max(int(v) for v in plan["size"])
    worst, count = 0.0, 0
    for tile in plan["tiles"]:
        original = library.sizes[library.index_of(tile["photo"]["sha256"])]
        scale = max(tile["size"][0] * factor / max(int(original[0]), 1),
                    tile["size"][1] * factor / max(int(original[1]), 1))
        worst = max(worst, scale)
        count += scale > SHARP_UPSCALE
    return round(worst, 2), count


def _progress(context: WorkerContext, work: PrintWork,
              heartbeat: Heartbeat) -> Callable[[int, int], None]:
    """``on_rows`` for the renderer: writes the print's progress (renewing its lease);
    raises :class:`JobLost` as soon as another attempt owns the print."""

    def on_rows(done: int, total: int) -> None:
        if heartbeat.lost.is_set():
            raise JobLost(work.print_id)
        with context.sessions() as session:
            owned = job_lease.update_progress(session, work.print_id, work.attempt,
                                              model=PrintJob, progress=done / total)
            session.commit()
        if not owned:
            raise JobLost(work.print_id)

    return on_rows
