"""The API's URLs of what a collage shows: the one place they are built. Workers store
ids; what the API sends (a job, its passes, its events, its plan) gets its URLs here."""

from __future__ import annotations

from typing import Any

from backend import events
from backend.db.models import JobEvent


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
