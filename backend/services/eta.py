"""How long a running collage still needs: from what this job measured so far, else from
what recent collages took.

A pass costs a time per unit of *work* of its active tiles (the tiles it matches and
lays: matching, then compositing) and a rest that does not depend on them (the next
level's tiling, the error map, the pass's measures and images); after the last pass the
colour correction and the final measures take one more stretch (``finish``). A tile's
work is its side (the square root of its level's mean tile area, in pixels): measured on
the three passes of 1536 px collages, matching and compositing a tile both cost about
its side (a level has 5x smaller tiles, each 2.2x cheaper), not a constant nor its area.
The tiles each pass will match are known before it starts (the first pass matches every
tile, a later one at most ``refine_fraction`` of its level's tiles, exactly its number
once the pass before it ended), so the time left is the sum over what is left of that
work, at the rates measured in this job's finished passes (per unit of work and per
pass), or, before the first pass ended, at the medians of recent collages (whose rates
are kept in their ``timings``). While a pass matches, its own pace so far takes over
from the rate as more of it is done.

:func:`estimate` is pure (numbers in, seconds out); :class:`JobClock` keeps one running
job's measures as its stages and passes come; :func:`recent_rates` reads the history.
"""

from __future__ import annotations

import math
import statistics
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import sqlalchemy as sa
from sqlalchemy.orm import Session

from backend.db.models import Collage, CollageState

#: Recent succeeded collages whose rates make the prior.
HISTORY = 20
#: The key of a finished job's ``timings`` that holds its rates (see :meth:`Rates.record`).
RATES_KEY = "rates"


@dataclass(frozen=True)
class Rates:
    """Seconds per unit of work (a tile's side, in pixels) of ``matching`` and of
    ``compositing``, seconds of the ``pass_rest`` of each pass and of the ``finish`` (the
    last two for this job's size)."""

    matching: float
    compositing: float
    pass_rest: float
    finish: float

    def record(self, megapixels: float) -> dict[str, float]:
        """What a finished job keeps in its timings: the rates of the tiles' work as they
        are, the rest scaled to one megapixel (they are whole-image work)."""
        mp = max(megapixels, 1e-6)
        return {"matching_per_work": self.matching, "compositing_per_work": self.compositing,
                "pass_rest_per_megapixel": self.pass_rest / mp,
                "finish_per_megapixel": self.finish / mp}

    @classmethod
    def of_record(cls, record: dict[str, float], megapixels: float) -> Rates:
        return cls(record["matching_per_work"], record["compositing_per_work"],
                   record["pass_rest_per_megapixel"] * megapixels,
                   record["finish_per_megapixel"] * megapixels)


@dataclass(frozen=True)
class PassTime:
    """One finished pass as measured: the ``work`` of its active tiles (see
    :func:`planned_work`) and seconds of each part."""

    work: float
    matching: float
    compositing: float
    rest: float


@dataclass(frozen=True)
class Now:
    """Where the job is: its ``stage`` (``features``, ``tiling``, ``matching``,
    ``compositing``, ``postprocess`` or ``metrics``), the pass (``level``) it belongs to,
    seconds ``elapsed`` in it and, while matching, the tiles ``done`` of ``total``.

    ``tiling`` of level 0 comes before the first pass; ``tiling`` of level k > 0 is the
    rest of pass k - 1. ``between`` (after a pass is published, before the next one
    starts) is the stage ``passed`` of the pass that ended."""

    stage: str
    level: int | None = None
    elapsed: float = 0.0
    done: int = 0
    total: int = 0


def planned_active(tile_counts: Sequence[int], refine_fraction: float) -> list[int]:
    """The tiles each pass is expected to match: all of the first level, then at most
    ``floor(refine_fraction * K)`` of a level of K tiles (``refine.select_active``)."""
    return [int(n) if k == 0 else int(math.floor(refine_fraction * n + 1e-9))
            for k, n in enumerate(tile_counts)]


def planned_work(active: Sequence[int], tile_counts: Sequence[int],
                 pixels: float) -> list[float]:
    """The work of each pass: its ``active`` tiles times their side, the square root of
    the mean tile area of its level (``pixels`` / the level's count)."""
    return [a * math.sqrt(pixels / max(n, 1)) for a, n in zip(active, tile_counts, strict=True)]


def rates_from(passes: Sequence[PassTime], prior: Rates | None) -> Rates | None:
    """This job's rates from its finished ``passes`` (per unit over all their work, the
    rest a median), the ``prior`` for what they cannot tell (the finish; everything before
    the first pass ended). None when there is neither."""
    work = sum(p.work for p in passes)
    if not passes or work <= 0:
        return prior
    rest = statistics.median(p.rest for p in passes)
    return Rates(matching=sum(p.matching for p in passes) / work,
                 compositing=sum(p.compositing for p in passes) / work,
                 pass_rest=rest, finish=prior.finish if prior is not None else rest)


def estimate(work: Sequence[float], now: Now, rates: Rates | None) -> float | None:
    """Seconds left for a job whose pass k has ``work[k]`` to do (see
    :func:`planned_work`; a pass with none is not run, nor any after it), standing at
    ``now``, at ``rates`` (None: unknown yet). Never negative; a stage that overran its
    estimate counts as about to end."""
    if rates is None:
        return None
    levels = len(work)
    per_work = rates.matching + rates.compositing

    def whole(k: int) -> float:
        return per_work * work[k] + rates.pass_rest

    def runs(k: int) -> bool:
        return k < levels and all(work[j] > 0 for j in range(k + 1))

    stage, level, elapsed = now.stage, now.level or 0, now.elapsed
    if stage in ("postprocess", "metrics"):
        return max(rates.finish - elapsed, 0.0)
    if stage in ("features", "starting", "indexing") or (stage == "tiling" and level == 0):
        first = 0
        left = 0.0
    elif stage == "matching":
        expected = rates.matching * work[level]
        planned = max(expected - elapsed, 0.0)
        if now.done > 0 and now.total > 0:
            share = min(now.done / now.total, 1.0)  # how far its own pace can be trusted
            paced = elapsed / now.done * max(now.total - now.done, 0)
            planned = (1.0 - share) * planned + share * paced
        left = planned + rates.compositing * work[level] + rates.pass_rest
        first = level + 1
    elif stage == "compositing":
        left = max(rates.compositing * work[level] - elapsed, 0.0) + rates.pass_rest
        first = level + 1
    elif stage == "tiling":  # the rest of the pass before
        left = max(rates.pass_rest - elapsed, 0.0)
        first = level
    elif stage == "passed":
        left, first = 0.0, level + 1
    else:
        msg = f"unknown stage {stage!r}"
        raise ValueError(msg)
    left += sum(whole(k) for k in range(first, levels) if runs(k))
    return left + rates.finish


class JobClock:
    """The time left of one running job, fed its stages and passes as they happen.

    :meth:`expect` tells it the job's plan (its levels' tile counts) and the ``prior``
    rates of recent collages; :meth:`enter` each stage as it starts, :meth:`passed` each
    pass as it is published and :meth:`finished` the end. :meth:`seconds_left` is the
    estimate as it stands, :meth:`record` the job's own rates for the next jobs.
    ``monotonic`` is the clock (``time.monotonic``; a test passes its own).
    """

    def __init__(self, monotonic: Callable[[], float] = time.monotonic) -> None:
        self._monotonic = monotonic
        self.active: list[int] = []  # the tiles each pass matches (planned, then as done)
        self.tile_counts: list[int] = []
        self.prior: Rates | None = None
        self.megapixels = 0.0
        self.pass_times: list[PassTime] = []
        self._stage: tuple[str, int | None, float] = ("starting", None, monotonic())
        self._parts: dict[str, float] = {}  # seconds of the running pass's parts so far
        self.finish_seconds: float | None = None

    def expect(self, tile_counts: Sequence[int], refine_fraction: float,
               shape: tuple[int, int], prior: Rates | None) -> None:
        """The job's plan: its levels' tile counts at its working ``shape``."""
        self.tile_counts = list(tile_counts)
        self.active = planned_active(tile_counts, refine_fraction)
        self.megapixels = shape[0] * shape[1] / 1e6
        self.prior = prior

    def enter(self, stage: str, level: int | None) -> None:
        """A new stage starts now: the one before is added to its pass's parts (the rest
        of a pass runs from its compositing's end to the next pass's start)."""
        now = self._monotonic()
        before, before_level, since = self._stage
        seconds = now - since
        if before in ("matching", "compositing"):
            self._parts[before] = self._parts.get(before, 0.0) + seconds
        elif (before == "tiling" and before_level) or before == "passed":
            self._parts["rest"] = self._parts.get("rest", 0.0) + seconds
        elif before in ("postprocess", "metrics"):
            self._parts["finish"] = self._parts.get("finish", 0.0) + seconds
        if before == "passed":  # the pass before is measured
            self.pass_times.append(self._pass_time())
            self._parts = {}
        self._stage = (stage, level, now)

    def passed(self, level: int, n_active: int, n_tiles: int, next_active: int) -> None:
        """Pass ``level`` is published: what it did (``n_active`` of ``n_tiles``), not what
        was planned, and the ``next_active`` tiles the next pass will match."""
        self.enter("passed", level)
        if level < len(self.active):
            self.active[level] = n_active
            self.tile_counts[level] = n_tiles
            self._parts["work"] = planned_work([n_active], [n_tiles], self.megapixels * 1e6)[0]
        if level + 1 < len(self.active):
            self.active[level + 1] = next_active

    def finished(self) -> None:
        """The job's result is in: the finish (post-processing, measures) is measured."""
        stage, _level, since = self._stage
        if stage in ("postprocess", "metrics"):
            self.finish_seconds = self._monotonic() - since + self._parts.get("finish", 0.0)

    def _pass_time(self, more_rest: float = 0.0) -> PassTime:
        return PassTime(work=self._parts.get("work", 0.0),
                        matching=self._parts.get("matching", 0.0),
                        compositing=self._parts.get("compositing", 0.0),
                        rest=self._parts.get("rest", 0.0) + more_rest)

    def seconds_left(self, done: int = 0, total: int = 0) -> float | None:
        """About how long the job still needs, as it stands (None: not known yet);
        ``done`` of ``total`` tiles while matching."""
        if not self.active:
            return None
        stage, level, since = self._stage
        elapsed = self._monotonic() - since
        if stage == "metrics":  # the finish began with the post-processing
            elapsed += self._parts.get("finish", 0.0)
        now = Now(stage, level, elapsed, done, total)
        # a pass just published counts as measured (its rest so far)
        passes = ([*self.pass_times, self._pass_time(elapsed)] if stage == "passed"
                  else self.pass_times)
        work = planned_work(self.active, self.tile_counts, self.megapixels * 1e6)
        left = estimate(work, now, rates_from(passes, self.prior))
        return None if left is None else round(left, 1)

    def record(self) -> dict[str, float] | None:
        """This job's rates (its passes and finish), kept in its timings for the next."""
        rates = rates_from(self.pass_times, None)
        if rates is None or self.finish_seconds is None:
            return None
        measured = Rates(rates.matching, rates.compositing, rates.pass_rest,
                         self.finish_seconds)
        return measured.record(self.megapixels)


def recent_rates(session: Session, megapixels: float, *, library_id: str | None = None,
                 limit: int = HISTORY) -> Rates | None:
    """The medians of the rates of the ``limit`` most recent succeeded collages that kept
    them (of ``library_id`` if it has any: matching's pace depends on the library), for a
    job of ``megapixels``; None when none did."""
    def rows(where) -> list[dict[str, float]]:
        query = (sa.select(Collage.timings).where(Collage.state == CollageState.SUCCEEDED,
                                                  Collage.timings.is_not(None), *where)
                 .order_by(Collage.finished_at.desc()).limit(limit * 3))
        found = []
        for timings in session.scalars(query):
            record = timings.get(RATES_KEY) if isinstance(timings, dict) else None
            if isinstance(record, dict) and _complete(record):
                found.append(record)
        return found[:limit]

    records = (rows([Collage.library_id == library_id]) if library_id is not None else [])
    records = records or rows([])
    if not records:
        return None
    median = {name: statistics.median(r[name] for r in records) for name in _FIELDS}
    return Rates.of_record(median, megapixels)


_FIELDS = ("matching_per_work", "compositing_per_work", "pass_rest_per_megapixel",
           "finish_per_megapixel")


def _complete(record: dict) -> bool:
    return all(isinstance(record.get(name), int | float) and record[name] >= 0
               for name in _FIELDS)
