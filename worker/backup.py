"""Backup and restore of one installation: its database plus its data directory.

A backup is a folder holding ``database.sqlite`` (SQLite's online backup API: a
consistent copy while the service runs) or ``database.pgdump`` (``pg_dump
--format=custom`` of the configured schema), ``data.tar`` (the stored objects and
the library indexes) and ``manifest.json``. The database is dumped first:
stored objects are immutable and content-addressed, so every object a dumped row
names is already on disk when the files are archived (anything newer is an
orphan that ``photocollage check --delete-orphans`` removes). Each library index
is archived under its writer's lock, so it is never caught half-written. Work
folders, upload scratch space, the broker's queue and caches are left out; they
are rebuilt. ``restore`` puts both back into an empty installation and refuses
to overwrite a used one.
"""

from __future__ import annotations

import fcntl
import json
import os
import shutil
import sqlite3
import subprocess
import tarfile
from contextlib import contextmanager
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import sqlalchemy as sa
from sqlalchemy.engine import make_url

from backend.db.session import create_engine_for
from backend.settings import Settings
from worker.engine.store import LOCK

MANIFEST = "manifest.json"
DATA_TAR = "data.tar"
SQLITE_DUMP = "database.sqlite"
PG_DUMP = "database.pgdump"
#: Folders of the data directory that a backup holds (the rest is rebuilt).
KEPT = ("objects", "stores")


class BackupError(Exception):
    """A backup or restore that cannot go ahead; the message says why."""


def backup(settings: Settings, folder: Path) -> dict[str, Any]:
    """Write a backup of the installation ``settings`` describes to the new or
    empty ``folder``; return its manifest."""
    folder = Path(folder)
    if folder.exists() and any(folder.iterdir()):
        msg = f"{folder} is not empty: back up into a new folder"
        raise BackupError(msg)
    folder.mkdir(parents=True, exist_ok=True)
    url = make_url(settings.resolved_database_url)
    if url.get_backend_name() == "sqlite":
        database = SQLITE_DUMP
        _sqlite_backup(Path(url.database), folder / database)
    elif url.get_backend_name() == "postgresql":
        database = PG_DUMP
        _run(["pg_dump", "--format=custom", "--no-owner", *_pg_arguments(url),
              "--file", str(folder / database)], _pg_env(url))
    else:
        msg = f"cannot back up a {url.get_backend_name()} database"
        raise BackupError(msg)
    files = _archive_data(settings.data_dir, folder / DATA_TAR)
    manifest = {"created_at": datetime.now(UTC).isoformat(), "database": database,
                "data": DATA_TAR, "files": files, "rows": _row_counts(settings)}
    (folder / MANIFEST).write_text(json.dumps(manifest, indent=2))
    return manifest


def restore(settings: Settings, folder: Path) -> dict[str, Any]:
    """Put the backup in ``folder`` into the empty installation ``settings``
    describes (no tables, no stored objects); return the backup's manifest."""
    folder = Path(folder)
    try:
        manifest = json.loads((folder / MANIFEST).read_text())
    except (OSError, ValueError) as exc:
        msg = f"{folder} is not a Photocollage backup ({exc})"
        raise BackupError(msg) from None
    used = [name for name in KEPT if (settings.data_dir / name).exists()
            and any((settings.data_dir / name).iterdir())]
    if used or _has_tables(settings):
        msg = ("restore goes into an empty installation: "
               f"{', '.join(used) or 'the database'} already holds data")
        raise BackupError(msg)
    url = make_url(settings.resolved_database_url)
    if manifest["database"] == SQLITE_DUMP:
        if url.get_backend_name() != "sqlite":
            raise BackupError("this backup holds a SQLite database; configure SQLite")
        target = Path(url.database)
        target.parent.mkdir(parents=True, exist_ok=True)
        _sqlite_backup(folder / SQLITE_DUMP, target)
    else:
        if url.get_backend_name() != "postgresql":
            raise BackupError("this backup holds a PostgreSQL dump; configure PostgreSQL")
        _run(["pg_restore", "--no-owner", "--clean", "--if-exists", "--exit-on-error", "--dbname",
              _libpq_url(url), str(folder / PG_DUMP)], _pg_env(url))
    settings.data_dir.mkdir(parents=True, exist_ok=True)
    with tarfile.open(folder / DATA_TAR) as archive:
        archive.extractall(settings.data_dir, filter="data")  # no links out, no absolute paths
    return manifest


def _sqlite_backup(source: Path, target: Path) -> None:
    """A consistent copy of a live SQLite database (its online backup API)."""
    if not source.is_file():
        msg = f"no SQLite database at {source}"
        raise BackupError(msg)
    src, dst = sqlite3.connect(source), sqlite3.connect(target)
    try:
        src.backup(dst)
    finally:
        src.close()
        dst.close()


def _archive_data(data_dir: Path, tar_path: Path) -> int:
    """Archive the kept folders of ``data_dir``; the number of files archived."""
    with tarfile.open(tar_path, "w") as archive:
        for name in KEPT:
            root = data_dir / name
            if not root.is_dir():
                continue
            for child in sorted(root.iterdir()):
                if name == "stores" and child.is_dir():
                    with _store_lock(child):
                        archive.add(child, arcname=f"{name}/{child.name}")
                elif child.name != ".tmp":  # writes in progress
                    archive.add(child, arcname=f"{name}/{child.name}")
        return sum(1 for member in archive.getmembers() if member.isfile())


@contextmanager
def _store_lock(store: Path):
    """Hold a library index's writer lock (indexing waits while it is archived)."""
    fd = os.open(store / LOCK, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)


def _row_counts(settings: Settings) -> dict[str, int]:
    engine = create_engine_for(settings.resolved_database_url)
    try:
        with engine.connect() as connection:
            return {table: connection.scalar(sa.text(f"SELECT count(*) FROM {table}"))
                    for table in ("users", "libraries", "photos", "collages")}
    finally:
        engine.dispose()


def _has_tables(settings: Settings) -> bool:
    engine = create_engine_for(settings.resolved_database_url)
    try:
        with engine.connect() as connection:
            return bool([t for t in sa.inspect(connection).get_table_names()
                         if t != "alembic_version"])
    except sa.exc.OperationalError:
        return False  # a SQLite file that does not exist yet
    finally:
        engine.dispose()


def _search_path(url: sa.URL) -> str | None:
    """The schema a ``?options=-csearch_path=NAME`` URL selects."""
    options = url.query.get("options", "")
    if isinstance(options, tuple):
        options = " ".join(options)
    for part in options.split():
        if part.startswith("-csearch_path="):
            return part.split("=", 1)[1]
    return None


def _libpq_url(url: sa.URL) -> str:
    plain = url.set(drivername="postgresql").difference_update_query(["options"])
    return plain.render_as_string(hide_password=False)


def _pg_arguments(url: sa.URL) -> list[str]:
    schema = _search_path(url)
    return ["--dbname", _libpq_url(url), *(["--schema", schema] if schema else [])]


def _pg_env(url: sa.URL) -> dict[str, str]:
    env = dict(os.environ)
    if url.password:
        env["PGPASSWORD"] = url.password
    return env


def _run(command: list[str], env: dict[str, str]) -> None:
    if shutil.which(command[0]) is None:
        msg = f"{command[0]} is not installed (Debian: postgresql-client)"
        raise BackupError(msg)
    done = subprocess.run(command, env=env, capture_output=True, text=True)
    if done.returncode != 0:
        msg = f"{command[0]} failed: {done.stderr.strip()}"
        raise BackupError(msg)
