"""Fair queueing: a delivery runs the fairest queued job, round-robin between teams,
whatever order the broker hands the messages out in. On SQLite and PostgreSQL."""

from __future__ import annotations

from collections.abc import Iterator
from datetime import timedelta
from itertools import count

import pytest
import sqlalchemy as sa

from backend.db.migrate import upgrade
from backend.db.models import Collage, CollageState, Library, PrintJob, Team, User
from backend.db.session import create_engine_for, session_factory
from backend.services import job_lease
from tests.at_once import at_once

TEAMS = "ABCD"
PER_TEAM = 5


@pytest.fixture(params=["sqlite", pytest.param("postgres", marks=pytest.mark.postgres)])
def sessions(request, tmp_path) -> Iterator[object]:
    if request.param == "sqlite":
        url = f"sqlite:///{tmp_path / 'db.sqlite'}"
        yield from _sessions(url)
    else:
        from tests.integration.conftest import throwaway_schema

        with throwaway_schema(request.getfixturevalue("database_url")) as url:
            yield from _sessions(url)


def _sessions(url: str) -> Iterator[object]:
    upgrade(url)
    engine = create_engine_for(url)
    yield session_factory(engine)
    engine.dispose()


def queue_jobs(sessions, spaces: str = TEAMS, per_space: int = PER_TEAM) -> dict[str, str]:
    """``per_space`` queued jobs per team, all of team A's first, then B's, ...;
    a lower-case letter is a person's own library. Returns job id -> letter."""
    letter_of = {}
    start = job_lease.now() - timedelta(hours=1)
    tick = count()
    with sessions() as session:
        for letter in spaces:
            if letter.islower():
                user = User(email=f"{letter}@example.com", name=letter, password_hash="x")
                session.add(user)
                session.flush()
                library = Library(name=letter, owner_id=user.id)
            else:
                team = Team(name=letter)
                session.add(team)
                session.flush()
                library = Library(name=letter, team_id=team.id)
            session.add(library)
            session.flush()
            for _ in range(per_space):
                job = Collage(library_id=library.id, params={}, target_key="t" * 64 + ".png",
                              created_at=start + timedelta(seconds=next(tick)),
                              enqueued_at=start)
                session.add(job)
                session.flush()
                letter_of[job.id] = letter
        session.commit()
    return letter_of


def finish(sessions, job: Collage) -> None:
    with sessions() as session:
        assert job_lease.finish(session, job.id, job.attempts, CollageState.SUCCEEDED)
        session.commit()


def fifo(letter_of: dict[str, str]) -> list[str]:
    return list(letter_of)  # the order the jobs were created in = the broker's order


def test_two_workers_serve_four_teams_in_turn(sessions) -> None:
    """20 jobs, A's five first: with 2 workers the start order is A B C D A B C D ..."""
    letter_of = queue_jobs(sessions)
    messages = fifo(letter_of)
    started, running = [], []
    for message in messages:
        if len(running) == 2:  # both workers busy: the older job finishes first
            finish(sessions, running.pop(0))
        with sessions() as session:
            job = job_lease.claim(session, message, worker="w")
        assert job is not None
        started.append(letter_of[job.id])
        running.append(job)
    assert "".join(started) == TEAMS * PER_TEAM
    with sessions() as session:
        assert session.scalar(sa.select(sa.func.count()).where(
            Collage.state == CollageState.QUEUED)) == 0


def test_a_team_with_a_running_job_waits_for_the_others(sessions) -> None:
    """Team A already has a job running: B and C go before A's second, even though A's
    were queued first; a person's own library is a space of its own."""
    letter_of = queue_jobs(sessions, "ABa", 2)
    first = fifo(letter_of)[0]
    with sessions() as session:
        held = job_lease.claim(session, first, worker="w1")
    assert letter_of[held.id] == "A"
    order = []
    for _ in range(3):
        with sessions() as session:
            job = job_lease.claim(session, first, worker="w2")
        order.append(letter_of[job.id])
        finish(sessions, job)
    assert order == ["B", "a", "B"]  # then B again: its last start is older than a's


def test_every_message_runs_one_job_and_surplus_ones_do_nothing(sessions) -> None:
    letter_of = queue_jobs(sessions, "AB", 2)
    ran = []
    for message in fifo(letter_of):
        with sessions() as session:
            job = job_lease.claim(session, message, worker="w")
        ran.append(job.id)
        finish(sessions, job)
    assert sorted(ran) == sorted(letter_of)
    with sessions() as session:  # a duplicate delivery of a finished job: nothing to do
        assert job_lease.claim(session, ran[0], worker="w") is None


def test_a_dead_workers_job_is_taken_over_before_queued_ones(sessions) -> None:
    letter_of = queue_jobs(sessions, "AB", 1)
    a, b = fifo(letter_of)
    with sessions() as session:
        held = job_lease.claim(session, a, worker="dead")
    with sessions() as session:  # A's worker is alive: B's message runs B
        assert job_lease.claim(session, b, worker="w").id == b
    with sessions() as session:  # A's message again, nothing queued, A held: retry later
        with pytest.raises(job_lease.Busy):
            job_lease.claim(session, a, worker="w")
        session.execute(sa.update(Collage).where(Collage.id == held.id).values(
            heartbeat_at=job_lease.now() - timedelta(minutes=5)))
        session.commit()
    with sessions() as session:  # its lease ran out: taken over, attempt 2
        job = job_lease.claim(session, b, worker="w2")
        assert (job.id, job.attempts, job.worker) == (a, 2, "w2")


def test_deliveries_at_once_each_take_a_different_job(sessions) -> None:
    """Five deliveries at the same moment, four queued jobs: each job is taken once, at
    attempt 1 (none is taken from the delivery that has just claimed it)."""
    letter_of = queue_jobs(sessions, "AB", 2)
    messages = fifo(letter_of)

    def deliver(i: int) -> str | None:
        with sessions() as session:
            try:
                job = job_lease.claim(session, messages[i % len(messages)], worker=f"w{i}")
            except job_lease.Busy:
                return None
            return job.id if job else None

    taken = [job_id for job_id in at_once(5, deliver) if job_id]
    assert sorted(taken) == sorted(letter_of)
    with sessions() as session:
        assert set(session.scalars(sa.select(Collage.attempts))) == {1}


def test_a_cancelled_job_whose_worker_died_ends_cancelled(sessions) -> None:
    letter_of = queue_jobs(sessions, "A", 1)
    (a,) = fifo(letter_of)
    with sessions() as session:
        job_lease.claim(session, a, worker="dead")
        session.execute(sa.update(Collage).where(Collage.id == a).values(
            cancel_requested=True, heartbeat_at=job_lease.now() - timedelta(minutes=5)))
        session.commit()
    with sessions() as session:
        assert job_lease.claim(session, a, worker="w") is None
        assert session.get(Collage, a).state == CollageState.CANCELLED


def test_a_print_render_is_held_with_the_same_lease(sessions) -> None:
    (collage,) = queue_jobs(sessions, "A", 1)
    with sessions() as session:
        render = PrintJob(collage_id=collage, size=4000, enqueued_at=job_lease.now())
        session.add(render)
        session.commit()
        print_id = render.id
    with sessions() as session:
        held = job_lease.claim_print(session, print_id, worker="dead")
        assert (held.state, held.attempts, held.worker) == (CollageState.RUNNING, 1, "dead")
    with sessions() as session:  # its worker is alive: another delivery waits
        with pytest.raises(job_lease.Busy):
            job_lease.claim_print(session, print_id, worker="w")
        assert job_lease.heartbeat(session, print_id, 1, model=PrintJob)
        session.execute(sa.update(PrintJob).where(PrintJob.id == print_id).values(
            heartbeat_at=job_lease.now() - timedelta(minutes=5)))
        session.commit()
    with sessions() as session:  # the lease ran out: taken over, attempt 2
        taken = job_lease.claim_print(session, print_id, worker="w2")
        assert (taken.attempts, taken.worker) == (2, "w2")
        # the first attempt no longer owns it: it can neither report nor finish
        assert not job_lease.heartbeat(session, print_id, 1, model=PrintJob)
        assert not job_lease.update_progress(session, print_id, 1, model=PrintJob,
                                             progress=0.5)
        assert not job_lease.finish(session, print_id, 1, CollageState.SUCCEEDED,
                                    model=PrintJob)
        assert job_lease.update_progress(session, print_id, 2, model=PrintJob, progress=0.5)
        assert job_lease.finish(session, print_id, 2, CollageState.SUCCEEDED, model=PrintJob,
                                result_key="k" * 64 + ".png")
        session.commit()
    with sessions() as session:  # finished: a late delivery does nothing
        assert job_lease.claim_print(session, print_id, worker="w3") is None
        row = session.get(PrintJob, print_id)
        assert (row.state, row.attempts, row.progress) == (CollageState.SUCCEEDED, 2, 0.5)
