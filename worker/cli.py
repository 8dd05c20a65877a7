"""The ``photocollage`` command: the engine's commands plus the service's.

``serve`` is the embedded default (one process tree, SQLite, no server to
install); ``api``, ``worker`` and ``migrate`` are the pieces of a scaled-out
deployment (``docker-compose.yml``), configured by ``PHOTOCOLLAGE_*``.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from datetime import timedelta
from pathlib import Path

from worker.engine import cli as engine_cli
from worker.engine.cli import EXIT_FAILED, EXIT_OK, Subcommand

log = logging.getLogger("photocollage")

SAMPLE_LIBRARY = "Sample photos"


def _service_arguments(parser: argparse.ArgumentParser, *, http: bool = True) -> None:
    if http:
        parser.add_argument("--host", help="address to listen on (default 127.0.0.1; "
                            "PHOTOCOLLAGE_HOST)")
        parser.add_argument("--port", type=int, help="port (default 8000; PHOTOCOLLAGE_PORT)")
    parser.add_argument("--data-dir", type=Path, metavar="DIR",
                        help="originals, indexes, results and the SQLite files (default ./data; "
                        "PHOTOCOLLAGE_DATA_DIR)")


def _settings_from(args: argparse.Namespace):
    """The settings: ``PHOTOCOLLAGE_*`` with the command line's options over them, the
    data folder made and absolute (the processes this one starts get them through
    :func:`_environment`)."""
    from backend.settings import Settings

    given = {option: value for option in ("host", "port", "data_dir")
             if (value := getattr(args, option, None)) is not None}
    settings = Settings(**given)
    settings.data_dir.mkdir(parents=True, exist_ok=True)
    return Settings(**{**given, "data_dir": settings.data_dir.resolve()})


def _environment(settings) -> dict[str, str]:
    """The environment of a process this one starts (a worker, the API's processes):
    this one's, with the settings the command line may have changed."""
    return {**os.environ, "PHOTOCOLLAGE_HOST": settings.host,
            "PHOTOCOLLAGE_PORT": str(settings.port),
            "PHOTOCOLLAGE_DATA_DIR": str(settings.data_dir)}


def _migrate(settings) -> None:
    """The database's migrations, then (with the SQL broker of the embedded default)
    every queue made before an API or a worker uses one (:meth:`TaskQueue.declare`)."""
    from backend.db.migrate import upgrade
    from backend.queue import TaskQueue

    upgrade(settings.resolved_database_url)
    if settings.resolved_broker_url.startswith("sqla+"):
        queue = TaskQueue(settings)
        try:
            queue.declare()
        finally:
            queue.close()


def create_sample_library(settings) -> str | None:
    """On a fresh install: the "Sample photos" library from the photos shipped in
    ``worker/sample`` (queued for indexing), and the sample targets ("Sample: ...",
    the default one created last so that it is the newest)."""
    from backend.db.session import create_engine_for, session_factory
    from backend.queue import TaskQueue
    from backend.services import libraries, targets, uploads
    from backend.storage import LocalStorage
    from worker import sample

    photos = sample.photos()
    if not settings.sample_library or not photos:
        return None
    engine = create_engine_for(settings.resolved_database_url)
    queue = TaskQueue(settings)
    try:
        with session_factory(engine)() as session:
            if libraries.any_library(session):
                return None
            storage = LocalStorage(settings.storage_dir)
            library = libraries.create(session, None, SAMPLE_LIBRARY)  # the first account adopts it
            with contextlib.ExitStack() as stack:
                handles = [(photo.name, stack.enter_context(photo.open("rb")))
                           for photo in photos]
                uploads.add_uploads(session, storage, settings, library, handles)
            for target in reversed(sample.targets()):  # the web page lists the newest first
                with target.open("rb") as handle:
                    targets.add_target(session, storage, settings, sample.target_name(target),
                                       handle)
            session.commit()
            libraries.queue_index(queue, library.id)
            return library.id
    finally:
        queue.close()
        engine.dispose()


def requeue_orphans(settings) -> int:
    """At start: send again every job the database says is queued or running but no live
    worker holds, and the indexing of pending photos (``job_lease.reconcile`` with no grace)."""
    from backend.db.session import create_engine_for, session_factory
    from backend.queue import TaskQueue
    from backend.services import job_lease

    engine = create_engine_for(settings.resolved_database_url)
    queue = TaskQueue(settings)
    try:
        with session_factory(engine)() as session:
            return len(job_lease.reconcile(session, queue,
                                      lease=timedelta(seconds=settings.job_lease_seconds),
                                      requeue_after=timedelta(0)))
    finally:
        queue.close()
        engine.dispose()


def worker_command(settings, *, concurrency: int | None = None,
                   name: str | None = None) -> list[str]:
    from backend.queue import ALL_QUEUES

    # niced: collage work yields the CPU to the API on a shared machine (nice 0 = off)
    nice_path = shutil.which("nice") if settings.worker_nice else None
    nice = [nice_path, "-n", str(settings.worker_nice)] if nice_path else []
    return [*nice, sys.executable, "-m", "celery", "-A", "worker.celery_app", "worker",
            "-Q", ",".join(ALL_QUEUES), "-c", str(concurrency or settings.worker_concurrency),
            "--loglevel", "INFO", "-n", name or f"worker-{os.getpid()}@%h",
            "--without-gossip", "--without-mingle"]


def _die_with_parent() -> None:
    """In the child: be killed when the thread that started it ends (Linux), so that a
    ``serve`` that dies leaves no worker behind; what it held is re-enqueued at the
    next start (late acks, :func:`requeue_orphans`)."""
    if sys.platform.startswith("linux"):
        import ctypes

        pr_set_pdeathsig = 1
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(pr_set_pdeathsig, signal.SIGKILL)


class _Supervisor(threading.Thread):
    """Runs the Celery worker; starts it again if it dies (not when stopping)."""

    def __init__(self, command: list[str], settings) -> None:
        super().__init__(name="worker-supervisor", daemon=True)
        self.command, self.settings = command, settings
        self.process: subprocess.Popen | None = None
        self.stopping = threading.Event()
        self.restarts = 0

    def run(self) -> None:
        while not self.stopping.is_set():
            # same process group: Ctrl-C in a terminal reaches the worker too (warm
            # shutdown), and the worker dies with this process (PDEATHSIG on Linux)
            self.process = subprocess.Popen(self.command, preexec_fn=_die_with_parent,
                                            env=_environment(self.settings))
            code = self.process.wait()
            if self.stopping.is_set() or code == 0:
                return
            self.restarts += 1
            print(f"photocollage serve: the worker exited ({code}); starting it again",
                  file=sys.stderr)
            time.sleep(1.0)
            # once the dead worker's leases have expired
            delay = self.settings.job_lease_seconds + 2.0
            threading.Timer(delay, requeue_orphans, args=(self.settings,)).start()

    def stop(self, timeout: float = 60.0) -> None:
        self.stopping.set()
        process = self.process
        if process is None or process.poll() is not None:
            return
        process.send_signal(signal.SIGTERM)  # warm shutdown: running tasks finish
        try:
            process.wait(timeout)
        except subprocess.TimeoutExpired:
            process.send_signal(signal.SIGQUIT)  # cold: unacked tasks go back to the queue
            try:
                process.wait(10)
            except subprocess.TimeoutExpired:
                process.kill()


def _serve(args: argparse.Namespace) -> int:
    import uvicorn

    from backend.main import create_app

    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(message)s")
    settings = _settings_from(args)
    try:
        _migrate(settings)
    except Exception as exc:  # a database we cannot migrate: say so, do not start
        print(f"photocollage serve: cannot prepare the database: {exc}", file=sys.stderr)
        return EXIT_FAILED
    sample = create_sample_library(settings)
    if sample:
        print(f"created the library {SAMPLE_LIBRARY!r} ({sample}); indexing it")
    requeue_orphans(settings)
    supervisor = _Supervisor(worker_command(settings, name=f"embedded-{os.getpid()}@%h"),
                             settings)
    supervisor.start()
    config = uvicorn.Config(create_app(settings), host=settings.host, port=settings.port,
                            log_level="info", lifespan="on", proxy_headers=False,
                            server_header=False,
                            timeout_graceful_shutdown=settings.shutdown_grace_seconds)
    server = uvicorn.Server(config)
    print(f"Photocollage is running at http://{settings.host}:{settings.port}/ "
          f"(API docs at /docs; data in {settings.data_dir}); Ctrl-C stops it", flush=True)
    try:
        server.run()
    except KeyboardInterrupt:  # uvicorn re-raises the Ctrl-C it handled
        pass
    finally:
        print("photocollage serve: stopping the worker (running tasks finish)", flush=True)
        supervisor.stop()
    print("photocollage serve: stopped", flush=True)
    return EXIT_OK


def _api(args: argparse.Namespace) -> int:
    import uvicorn

    settings = _settings_from(args)
    # uvicorn's processes make the app from the environment (create_app()): it is theirs
    os.environ.update(_environment(settings))
    # an open event stream would hold a graceful shutdown forever: close it after
    # the grace, its client resumes from Last-Event-ID on another (or the next) API.
    # No proxy_headers: uvicorn would believe X-Forwarded-For from 127.0.0.1; the app
    # believes it only from PHOTOCOLLAGE_TRUSTED_PROXIES (backend/api/client_address.py)
    uvicorn.run("backend.main:create_app", factory=True, host=settings.host,
                port=settings.port, proxy_headers=False, workers=settings.api_workers,
                server_header=False,  # no "server: uvicorn" banner
                timeout_graceful_shutdown=settings.shutdown_grace_seconds)
    return EXIT_OK


def _worker_arguments(parser: argparse.ArgumentParser) -> None:
    _service_arguments(parser, http=False)
    parser.add_argument("--concurrency", type=int, help="processes (default 2)")


def _worker(args: argparse.Namespace) -> int:
    settings = _settings_from(args)
    command = worker_command(settings, concurrency=args.concurrency)
    os.execve(command[0], command, _environment(settings))
    return EXIT_FAILED  # pragma: no cover - execv does not return


def _migrate_command(args: argparse.Namespace) -> int:
    settings = _settings_from(args)
    _migrate(settings)
    print(f"database at the newest revision ({settings.resolved_database_url.split('@')[-1]})")
    return EXIT_OK


def _check_arguments(parser: argparse.ArgumentParser) -> None:
    _service_arguments(parser, http=False)
    parser.add_argument("--no-verify", action="store_true",
                        help="do not re-hash every stored object (faster)")
    parser.add_argument("--delete-orphans", action="store_true",
                        help="remove stored objects that no database row refers to")


def _check(args: argparse.Namespace) -> int:
    from worker.context import context_for
    from worker.maintenance import check, delete_orphans

    context = context_for(_settings_from(args))
    report = check(context, verify=not args.no_verify)
    print(f"{report.objects} stored objects")
    for pid, name, key in report.missing_originals:
        print(f"missing original: photo {pid} ({name}), object {key}")
    for key in report.missing_objects:
        print(f"missing object: {key} (a collage or thumbnail refers to it)")
    for key in report.damaged:
        print(f"damaged object (content does not match its hash): {key}")
    for library_id in report.missing_indexes:
        print(f"missing index of library {library_id}: run `photocollage reindex`")
    for key in report.orphaned:
        print(f"orphaned object: {key}")
    if args.delete_orphans and report.orphaned:
        print(f"deleted {delete_orphans(context, report)} orphaned object(s)")
        report.orphaned = []
    print("everything is consistent" if report.ok else "problems found")
    return EXIT_OK if report.ok else EXIT_FAILED


def _reindex_arguments(parser: argparse.ArgumentParser) -> None:
    _service_arguments(parser, http=False)
    parser.add_argument("library", nargs="*", help="library ids (default: every library)")


def _reindex(args: argparse.Namespace) -> int:
    from worker.context import context_for
    from worker.maintenance import reindex

    for library_id, totals in reindex(context_for(_settings_from(args)),
                                      args.library or None).items():
        print(f"library {library_id}: {totals['indexed']} photos indexed, "
              f"{totals['rejected']} rejected")
    return EXIT_OK


def _backup_arguments(parser: argparse.ArgumentParser) -> None:
    _service_arguments(parser, http=False)
    parser.add_argument("folder", type=Path, help="the backup folder (new or empty / to read)")


def _backup(args: argparse.Namespace) -> int:
    from worker.backup import BackupError, backup

    settings = _settings_from(args)
    try:
        manifest = backup(settings, args.folder)
    except BackupError as exc:
        print(f"photocollage backup: {exc}", file=sys.stderr)
        return EXIT_FAILED
    rows = ", ".join(f"{n} {t}" for t, n in manifest["rows"].items())
    print(f"backed up {rows} and {manifest['files']} stored files to {args.folder}")
    return EXIT_OK


def _restore(args: argparse.Namespace) -> int:
    from worker.backup import BackupError, restore

    settings = _settings_from(args)
    try:
        manifest = restore(settings, args.folder)
    except BackupError as exc:
        print(f"photocollage restore: {exc}", file=sys.stderr)
        return EXIT_FAILED
    _migrate(settings)  # a backup from an older release: bring its schema up to date
    print(f"restored the backup of {manifest['created_at']} from {args.folder}")
    return EXIT_OK


def service_commands() -> dict[str, Subcommand]:
    """The service's subcommands by name, in ``--help`` order (after the engine's)."""
    return {
        "serve": Subcommand("run the web service on its embedded default (SQLite, one "
                            "worker)", _service_arguments, _serve),
        "api": Subcommand("run the HTTP API only (scaled out: configure PHOTOCOLLAGE_*)",
                          _service_arguments, _api),
        "worker": Subcommand("run a Celery worker for indexing and collage jobs",
                             _worker_arguments, _worker),
        "migrate": Subcommand("apply the database migrations and exit",
                              lambda p: _service_arguments(p, http=False), _migrate_command),
        "check": Subcommand("compare stored files with the database: orphaned files, missing "
                            "or damaged originals, missing indexes", _check_arguments, _check),
        "reindex": Subcommand("rebuild the index of every library from the original photos",
                              _reindex_arguments, _reindex),
        "backup": Subcommand("copy the database and the stored files into a folder (safe "
                             "while the service runs)", _backup_arguments, _backup),
        "restore": Subcommand("put a backup into an empty installation (then run migrate)",
                              _backup_arguments, _restore),
    }


def commands() -> dict[str, Subcommand]:
    """Every ``photocollage`` subcommand: the engine's, then the service's."""
    return {**engine_cli.engine_commands(), **service_commands()}


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``photocollage`` console script; returns the exit code."""
    return engine_cli.main(argv, commands())


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
