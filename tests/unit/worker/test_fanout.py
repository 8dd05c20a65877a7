"""worker.fanout: a pass's matching shared out as chunks, on a real store and broker."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import numpy as np
import pytest
import skimage.data

from worker import fanout
from worker.context import WorkerContext
from worker.engine import pipeline
from worker.engine.params import make_params
from worker.engine.store import Library

# 9 tiles at level 0 and 13 refined at level 1: three chunks each
PARAMS = {"size": 256, "levels": 2, "initial_tiles": 40.0, "refine_fraction": 0.3}


@pytest.fixture(scope="module")
def target() -> np.ndarray:
    return skimage.data.astronaut()[::3, ::3].astype(np.float32) / 255.0


def _collage(store: Path, target: np.ndarray, runner=None) -> pipeline.Finished:
    return pipeline.run(target, Library.open(store), make_params(PARAMS), rng=3, runner=runner)


def _another_worker_claims(monkeypatch: pytest.MonkeyPatch, chunk: str) -> list[Path]:
    """The first claim of ``chunk`` (e.g. ``"pass0/chunk0"``) is won by another worker:
    its claim file appears as that worker would write it, and this one loses the race."""
    taken: list[Path] = []
    real_claim = fanout._claim

    def claim(path: Path) -> bool:
        if not taken and str(path).endswith(f"{chunk}.claim"):
            path.write_text("elsewhere:1")
            taken.append(path)
            return False
        return real_claim(path)

    monkeypatch.setattr(fanout, "_claim", claim)
    return taken


def test_a_pass_in_chunks_is_the_collage_made_in_one_process(
        sample_store: Path, target: np.ndarray, tmp_path: Path, context: WorkerContext) -> None:
    workdir = tmp_path / "work"
    runner = fanout.SharedRunner(workdir, str(sample_store), context.queue, chunks=3)
    try:
        shared = _collage(sample_store, target, runner)
    finally:
        runner.close()
    alone = _collage(sample_store, target)
    np.testing.assert_array_equal(shared.labels, alone.labels)
    np.testing.assert_array_equal(shared.result, alone.result)
    assert shared.plan["tiles"] == alone.plan["tiles"]
    # no other worker ran: every chunk of both passes was computed here, after being
    # offered on the broker (one match_chunk task per chunk)
    assert runner.passes == 2
    assert set(runner.computed_by) == {fanout.worker_name()}
    offered = sqlite3.connect(context.settings.broker_url.split("///", 1)[1]).execute(
        "select count(*) from kombu_message").fetchone()[0]
    assert offered == sum(runner.computed_by.values()) >= 4
    assert not workdir.exists()  # close() leaves nothing behind


def test_a_chunk_whose_claimer_died_is_computed_by_the_jobs_worker(
        sample_store: Path, target: np.ndarray, tmp_path: Path,
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(fanout, "CLAIM_TIMEOUT", 0.3)
    taken = _another_worker_claims(monkeypatch, "pass0/chunk0")
    runner = fanout.SharedRunner(tmp_path / "work", str(sample_store), None, chunks=2)
    try:
        shared = _collage(sample_store, target, runner)
    finally:
        runner.close()
    assert taken, "the other worker never claimed the chunk"
    np.testing.assert_array_equal(shared.labels, _collage(sample_store, target).labels)
    assert set(runner.computed_by) == {fanout.worker_name()}  # nobody else wrote a result


def test_a_cancelled_job_stops_waiting_for_another_workers_chunk(
        sample_store: Path, target: np.ndarray, tmp_path: Path,
        monkeypatch: pytest.MonkeyPatch) -> None:
    _another_worker_claims(monkeypatch, "pass0/chunk0")
    runner = fanout.SharedRunner(tmp_path / "work", str(sample_store), None, chunks=2,
                                 cancelled=lambda: True)
    try:
        with pytest.raises(fanout.PassAbandoned, match="pass0"):
            _collage(sample_store, target, runner)
    finally:
        runner.close()
