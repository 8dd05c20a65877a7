"""The API's URLs: the one place they are built. Workers store
ids; what the API sends (a job, its passes, its events, its plan) gets its URLs here."""

from __future__ import annotations

from typing import Any

from backend import events
from backend.db.models import Collage, CollageState, JobEvent, PrintJob


def job_urls(job: Collage) -> dict[str, str]:
    """A collage job's: itself, its events, cancel, rerun and its own copy of the target;
    once it succeeded, its files (:func:`collage_urls`), prints and label map."""
    base = f"/collages/{job.id}"
    urls = {"self": base, "events": f"{base}/events", "cancel": f"{base}/cancel",
            "rerun": f"{base}/rerun", "target": f"{base}/target"}
    if job.state == CollageState.SUCCEEDED:
        urls |= collage_urls(job.id) | {"prints": f"{base}/prints",
                                        "labels": f"{base}/labels.png"}
    return urls


def print_urls(render: PrintJob) -> dict[str, str]:
    """A print render's list and, once it succeeded, its file (or the pyramid's DZI)."""
    base = f"/collages/{render.collage_id}/prints"
    urls = {"prints": base}
    if render.state == CollageState.SUCCEEDED:
        if render.format == "dzi":
            urls["zoom"] = f"/collages/{render.collage_id}/zoom.dzi?size={render.size}"
        elif render.format == "png" and not render.dpi:
            urls["file"] = f"{base}/{render.size}.png"
        else:
            urls["file"] = f"{base}/{render.id}/file"
    return urls


def target_url(target_id: str) -> str:
    """A target's image."""
    return f"/targets/{target_id}/image"


def library_urls(library_id: str) -> dict[str, str]:
    """A library and its photos."""
    return {"self": f"/libraries/{library_id}", "images": f"/libraries/{library_id}/images"}


def invite_url(token: str) -> str:
    """The web page that accepts an invitation."""
    return f"/#/invite/{token}"


def collage_urls(collage_id: str) -> dict[str, str]:
    """A succeeded collage's files."""
    base = f"/collages/{collage_id}"
    return {"result": f"{base}/result.png", "plan": f"{base}/plan", "job": base,
            "animation": f"{base}/animation.gif", "passes_zip": f"{base}/passes.zip"}


def pass_urls(collage_id: str, level: int, *, active: bool) -> dict[str, str]:
    """A pass's images (``tiles`` when the pass has the next pass's tiles outlined)."""
    base = f"/collages/{collage_id}/passes/{level}"
    urls = {"collage": f"{base}/collage.png", "error": f"{base}/error.png"}
    if active:
        urls["tiles"] = f"{base}/tiles.png"
    return urls


def photo_urls(library_id: str, photo_id: str) -> dict[str, str]:
    """A library photo's thumbnail and original."""
    base = f"/libraries/{library_id}/images/{photo_id}"
    return {"thumbnail": f"{base}/thumbnail.jpg", "original": f"{base}/original"}


def event_payload(row: JobEvent) -> dict[str, Any]:
    """The event as the client sees it: :func:`events.as_dict` with its URLs (a pass has
    its next pass's tiles outlined but after the last pass)."""
    data = events.as_dict(row)
    if row.type == "pass":
        active = data["level"] + 1 < data["levels"]
        data["urls"] = pass_urls(row.collage_id, data["level"], active=active)
    elif row.type == "done":
        data["urls"] = collage_urls(row.collage_id)
    return data


def plan_with_urls(plan: dict[str, Any]) -> dict[str, Any]:
    """The stored plan with each known photo's thumbnail and original URLs."""
    library_id = plan.get("library_id")
    tiles = []
    for tile in plan["tiles"]:
        photo = tile["photo"]
        if photo.get("id") is not None and library_id is not None:
            photo = {**photo, **photo_urls(library_id, photo["id"])}
        tiles.append({**tile, "photo": photo})
    return {**plan, "tiles": tiles}
