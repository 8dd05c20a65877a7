"""The time left of a running collage (backend.services.eta), with numbers."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta

import pytest
from sqlalchemy.orm import Session

from backend.db.models import Collage, CollageState, Library
from backend.services.eta import (
    Now,
    PassTime,
    Rates,
    estimate,
    planned_active,
    planned_work,
    rates_from,
    recent_rates,
)
from tests.unit.backend.services.people import person

# 0.1 s per unit of work matched, 0.02 s laid, 1 s of rest a pass, 3 s to finish
RATES = Rates(matching=0.1, compositing=0.02, pass_rest=1.0, finish=3.0)
# the work of three passes (a unit: one tile of side 1 px)
ACTIVE = [10, 12, 62]


def test_the_planned_tiles_are_all_of_the_first_level_then_a_fraction() -> None:
    assert planned_active([10, 50, 250], 0.25) == [10, 12, 62]
    assert planned_active([13, 65, 325], 0.15) == [13, 9, 48]


def test_a_tiles_work_is_its_side() -> None:
    # a 1000 x 640 px collage: level 0's 10 tiles are 64,000 px (253 px a side), level 1's
    # 50 are 12,800 px (113 px), level 2's 250 are 2,560 px (50.6 px)
    work = planned_work([10, 12, 62], [10, 50, 250], 640_000)
    assert work == pytest.approx([10 * 252.98, 12 * 113.14, 62 * 50.596], rel=1e-4)


def test_before_the_first_pass_every_pass_and_the_finish_are_left() -> None:
    # (10 + 12 + 62) units x 0.12 s + 3 passes x 1 s + 3 s
    assert estimate(ACTIVE, Now("features"), RATES) == pytest.approx(84 * 0.12 + 3 + 3)
    assert estimate(ACTIVE, Now("tiling", 0, elapsed=5.0), RATES) == pytest.approx(16.08)


def test_nothing_known_is_none() -> None:
    assert estimate(ACTIVE, Now("features"), None) is None
    assert rates_from([], None) is None


def test_matching_trusts_its_own_pace_as_it_goes() -> None:
    # pass 2 (12 tiles of 1 unit) has matched 6 in 3 s: 0.5 s a tile, 5x the rate
    now = Now("matching", 1, elapsed=3.0, done=6, total=12)
    planned = max(0.1 * 12 - 3.0, 0.0)  # 0: the rate says it should be done
    paced = 3.0 / 6 * 6  # 3 s more at its own pace
    this_pass = 0.5 * planned + 0.5 * paced + 0.02 * 12 + 1.0
    later = 62 * 0.12 + 1.0
    assert estimate(ACTIVE, now, RATES) == pytest.approx(this_pass + later + 3.0)
    # nothing matched yet: the rate alone
    start = Now("matching", 1, elapsed=0.2, done=0, total=12)
    assert estimate(ACTIVE, start, RATES) == pytest.approx(1.0 + 0.24 + 1.0 + later + 3.0)


def test_compositing_tiling_and_the_finish_count_down_and_never_go_below_zero() -> None:
    later = 62 * 0.12 + 1.0
    assert estimate(ACTIVE, Now("compositing", 1, elapsed=0.1), RATES) == pytest.approx(
        0.14 + 1.0 + later + 3.0)
    # the next level's tiling is the rest of pass 2 (level 1)
    assert estimate(ACTIVE, Now("tiling", 2, elapsed=0.25), RATES) == pytest.approx(
        0.75 + later + 3.0)
    assert estimate(ACTIVE, Now("passed", 1), RATES) == pytest.approx(later + 3.0)
    assert estimate(ACTIVE, Now("postprocess", elapsed=1.0), RATES) == pytest.approx(2.0)
    assert estimate(ACTIVE, Now("metrics", elapsed=9.0), RATES) == 0.0
    assert estimate(ACTIVE, Now("compositing", 2, elapsed=60.0), RATES) == pytest.approx(4.0)


def test_a_pass_with_no_tiles_to_refine_ends_the_passes() -> None:
    # pass 2 refines none: neither it nor pass 3 runs
    assert estimate([10, 0, 62], Now("passed", 0), RATES) == pytest.approx(3.0)


def test_measured_passes_replace_the_prior_but_for_the_finish() -> None:
    passes = [PassTime(work=10, matching=2.0, compositing=0.5, rest=1.5),
              PassTime(work=12, matching=2.4, compositing=0.6, rest=2.5)]
    rates = rates_from(passes, RATES)
    assert rates == Rates(matching=pytest.approx(0.2), compositing=pytest.approx(0.05),
                          pass_rest=2.0, finish=3.0)
    # pass 3 left: 62 units x 0.25 s + 2 s, then 3 s
    assert estimate(ACTIVE, Now("passed", 1), rates) == pytest.approx(15.5 + 2.0 + 3.0)
    # without a prior the finish is guessed as long as a pass's rest
    assert rates_from(passes, None).finish == 2.0


def _finished_job(session: Session, library: Library, minutes_ago: int,
                  rates: dict | None) -> None:
    session.add(Collage(library_id=library.id, state=CollageState.SUCCEEDED, params={},
                        target_key="k", created_by=library.owner_id,
                        finished_at=datetime.now(UTC) - timedelta(minutes=minutes_ago),
                        timings={"matching": 1.0, **({"rates": rates} if rates else {})}))


def _record(per_tile: float) -> dict[str, float]:
    return {"matching_per_work": per_tile, "compositing_per_work": per_tile / 10,
            "pass_rest_per_megapixel": 2.0, "finish_per_megapixel": 4.0}


def test_the_prior_is_the_median_of_recent_collages_of_the_library_first(session) -> None:
    owner = person(session, "ann")
    mine, other = Library(name="Mine", owner_id=owner.user_id), Library(
        name="Other", owner_id=owner.user_id)
    session.add_all([mine, other])
    session.flush()
    assert recent_rates(session, 1.0, library_id=mine.id) is None
    for i, per_tile in enumerate((0.1, 0.3, 0.2)):
        _finished_job(session, other, i, _record(per_tile))
    _finished_job(session, other, 9, None)  # an older collage kept no rates
    session.flush()
    # none of this library: all libraries' medians, the whole-image parts at 0.5 Mpx
    assert recent_rates(session, 0.5, library_id=mine.id) == Rates(
        matching=0.2, compositing=pytest.approx(0.02), pass_rest=1.0, finish=2.0)
    _finished_job(session, mine, 5, _record(1.0))
    session.flush()
    assert recent_rates(session, 0.5, library_id=mine.id).matching == 1.0
    assert recent_rates(session, 0.5, library_id=mine.id, limit=1) is not None
    assert recent_rates(session, 0.5).matching == pytest.approx(0.25)  # 0.1, 0.2, 0.3, 1.0


def test_a_record_round_trips_at_the_same_size() -> None:
    assert Rates.of_record(RATES.record(2.0), 2.0) == RATES


def test_the_job_clock_measures_its_passes_and_counts_down() -> None:
    from backend.services.eta import JobClock

    now = [0.0]
    clock = JobClock(lambda: now[0])
    clock.expect([10, 50], 0.2, (100, 100), prior=None)
    assert clock.active == [10, 10]
    steps = [("features", None, 1.0), ("tiling", 0, 1.0), ("matching", 0, 4.0),
             ("compositing", 0, 2.0)]
    for stage, level, seconds in steps:
        clock.enter(stage, level)
        assert clock.seconds_left() is None  # nothing measured, no recent collages
        now[0] += seconds
    clock.passed(0, n_active=10, n_tiles=10, next_active=3)
    assert clock.active == [10, 3]  # what the pass found to refine, not the plan
    now[0] += 1.0
    clock.enter("tiling", 1)
    first_work = 10 * (10_000 / 10) ** 0.5
    assert clock.pass_times[0].matching == pytest.approx(4.0)
    assert clock.pass_times[0].compositing == pytest.approx(2.0)
    assert clock.pass_times[0].work == pytest.approx(first_work)
    left = clock.seconds_left()
    assert left is not None and left > 0
    now[0] += 0.5
    assert clock.seconds_left() < left  # counts down within a stage
    clock.enter("matching", 1)
    now[0] += 1.0
    clock.enter("compositing", 1)
    now[0] += 0.5
    clock.passed(1, n_active=3, n_tiles=50, next_active=0)
    now[0] += 0.2
    clock.enter("postprocess", None)
    now[0] += 2.0
    clock.finished()
    assert clock.finish_seconds == pytest.approx(2.0)
    record = clock.record()
    work = first_work + 3 * (10_000 / 50) ** 0.5
    assert record["matching_per_work"] == pytest.approx(5.0 / work)
    assert record["compositing_per_work"] == pytest.approx(2.5 / work)
    assert record["finish_per_megapixel"] == pytest.approx(2.0 / 0.01)
