from __future__ import annotations

from pathlib import Path

from backend.queue import MATCH_CHUNK
from worker.context import context
from worker.fanout import compute_chunk
from worker.tasks.base import task


@task(MATCH_CHUNK)
def match_chunk(self, pass_dir: str, index: int) -> str | None:
    """Match one chunk of a running pass, unless someone already has."""
    root = context().settings.work_dir.resolve()
    path = Path(pass_dir).resolve()
    if not path.is_relative_to(root):
        msg = f"pass folder {pass_dir!r} is outside the work directory"
        raise ValueError(msg)
    return compute_chunk(path, int(index))
