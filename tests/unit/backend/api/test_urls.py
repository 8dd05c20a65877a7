"""The API's URLs (backend.api.urls): what it adds to the events and plans workers store."""

from __future__ import annotations

from backend.api import urls
from backend.db.models import JobEvent


def _row(type_: str, **payload) -> JobEvent:
    return JobEvent(collage_id="c1", type=type_, payload=payload)


def test_a_pass_event_gets_its_images_and_the_tiles_but_after_the_last_pass() -> None:
    first = urls.event_payload(_row("pass", level=0, levels=2, urls={}))
    assert first["type"] == "pass"
    assert first["urls"] == {"collage": "/collages/c1/passes/0/collage.png",
                             "error": "/collages/c1/passes/0/error.png",
                             "tiles": "/collages/c1/passes/0/tiles.png"}
    last = urls.event_payload(_row("pass", level=1, levels=2))  # stored before: no urls key
    assert set(last["urls"]) == {"collage", "error"}


def test_done_gets_the_collages_files_and_other_events_stay_as_stored() -> None:
    done = urls.event_payload(_row("done", metrics={"accuracy": 1.0}, urls={}))
    assert done["urls"] == urls.collage_urls("c1") and done["metrics"] == {"accuracy": 1.0}
    assert done["urls"]["result"] == "/collages/c1/result.png"
    failed = urls.event_payload(_row("failed", reason="no"))
    assert failed == {"type": "failed", "reason": "no"}


def test_the_plan_gets_each_known_photos_thumbnail_and_original() -> None:
    plan = {"library_id": "L", "tiles": [{"photo": {"sha256": "a", "id": "p1", "name": "x"}},
                                         {"photo": {"sha256": "b", "id": None, "name": "y"}}]}
    shown = urls.plan_with_urls(plan)
    assert shown["tiles"][0]["photo"] == {"sha256": "a", "id": "p1", "name": "x",
                                          "thumbnail": "/libraries/L/images/p1/thumbnail.jpg",
                                          "original": "/libraries/L/images/p1/original"}
    assert shown["tiles"][1]["photo"] == plan["tiles"][1]["photo"]
    assert "thumbnail" not in plan["tiles"][0]["photo"]  # the stored plan is not changed
