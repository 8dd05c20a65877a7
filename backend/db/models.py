"""SQLAlchemy 2.0 models: libraries, photos, collage jobs, their passes and job events.

Portable across SQLite and PostgreSQL: ids are UUID strings (``String(36)``) except
the integer ids of passes and events, JSON columns use :class:`sqlalchemy.JSON`,
states are short strings with a CHECK constraint, and every timestamp is a
timezone-aware UTC ``datetime`` (see :class:`UTCDateTime`).

JSON columns are not mutation-tracked: assign a new value (``job.params = {...}``)
instead of changing the stored dict in place.
"""

from __future__ import annotations

import enum
import uuid
from datetime import UTC, datetime
from typing import Any

import sqlalchemy as sa
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column, relationship

#: Deterministic constraint names, so that migrations (and SQLite batch mode) can refer to them.
NAMING_CONVENTION = {
    "ix": "ix_%(column_0_label)s",
    "uq": "uq_%(table_name)s_%(column_0_N_name)s",
    "ck": "ck_%(table_name)s_%(constraint_name)s",
    "fk": "fk_%(table_name)s_%(column_0_name)s_%(referred_table_name)s",
    "pk": "pk_%(table_name)s",
}


def utcnow() -> datetime:
    return datetime.now(UTC)


def new_id() -> str:
    return str(uuid.uuid4())


class UTCDateTime(sa.TypeDecorator[datetime]):
    """A timezone-aware datetime stored as UTC; naive datetimes are refused.

    PostgreSQL keeps it in ``timestamp with time zone``; SQLite has no time zones,
    so the UTC value is stored as is and marked UTC again when read.
    """

    impl = sa.DateTime(timezone=True)
    cache_ok = True

    def process_bind_param(self, value: datetime | None, dialect: sa.Dialect) -> datetime | None:
        if value is None:
            return None
        if value.tzinfo is None or value.utcoffset() is None:
            msg = f"naive datetime {value.isoformat()} given; use a timezone-aware datetime"
            raise ValueError(msg)
        value = value.astimezone(UTC)
        return value.replace(tzinfo=None) if dialect.name == "sqlite" else value

    def process_result_value(self, value: datetime | None, dialect: sa.Dialect) -> datetime | None:
        if value is None:
            return None
        if value.tzinfo is None:
            return value.replace(tzinfo=UTC)
        return value.astimezone(UTC)


class PhotoState(enum.StrEnum):
    PENDING = "pending"
    INDEXED = "indexed"
    REJECTED = "rejected"


class CollageState(enum.StrEnum):
    QUEUED = "queued"
    RUNNING = "running"
    SUCCEEDED = "succeeded"
    FAILED = "failed"
    CANCELLED = "cancelled"

    @property
    def finished(self) -> bool:
        return self in _FINISHED


_FINISHED = frozenset({CollageState.SUCCEEDED, CollageState.FAILED, CollageState.CANCELLED})


def _state_type(states: type[enum.StrEnum], name: str) -> sa.Enum:
    """A VARCHAR(16) holding the enum's values, checked by a named CHECK constraint."""
    return sa.Enum(
        states,
        name=name,
        native_enum=False,
        create_constraint=True,
        length=16,
        validate_strings=True,
        values_callable=lambda members: [member.value for member in members],
    )


class Base(DeclarativeBase):
    metadata = sa.MetaData(naming_convention=NAMING_CONVENTION)
    type_annotation_map = {
        datetime: UTCDateTime(),
        dict[str, Any]: sa.JSON(),
    }


class Role(enum.StrEnum):
    OWNER = "owner"
    EDITOR = "editor"
    VIEWER = "viewer"


class User(Base):
    """An account. ``email`` is stored lower-cased; the password only as an argon2 hash."""

    __tablename__ = "users"

    id: Mapped[str] = mapped_column(sa.String(36), primary_key=True, default=new_id)
    email: Mapped[str] = mapped_column(sa.String(320), unique=True)
    name: Mapped[str] = mapped_column(sa.String(200))
    password_hash: Mapped[str] = mapped_column(sa.String(255))
    is_admin: Mapped[bool] = mapped_column(default=False, server_default=sa.false())
    #: True on the install's first account (its administrator), NULL on every other:
    #: the unique constraint lets exactly one of concurrent first sign-ups have it.
    first_account: Mapped[bool | None] = mapped_column(unique=True)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    last_login_at: Mapped[datetime | None]


class AuthSession(Base):
    """A web log-in: the cookie holds a random secret, the row only its SHA-256."""

    __tablename__ = "auth_sessions"

    id: Mapped[str] = mapped_column(sa.String(64), primary_key=True)  # sha256 of the secret
    user_id: Mapped[str] = mapped_column(sa.ForeignKey("users.id", ondelete="CASCADE"))
    csrf_token: Mapped[str] = mapped_column(sa.String(64))
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    expires_at: Mapped[datetime]

    __table_args__ = (sa.Index("ix_auth_sessions_user_id", "user_id"),)


class ApiToken(Base):
    """A token for scripts (``Authorization: Bearer``), stored only as its SHA-256."""

    __tablename__ = "api_tokens"

    id: Mapped[str] = mapped_column(sa.String(36), primary_key=True, default=new_id)
    user_id: Mapped[str] = mapped_column(sa.ForeignKey("users.id", ondelete="CASCADE"))
    name: Mapped[str] = mapped_column(sa.String(200))
    token_hash: Mapped[str] = mapped_column(sa.String(64), unique=True)
    prefix: Mapped[str] = mapped_column(sa.String(16))
    read_only: Mapped[bool] = mapped_column(default=False, server_default=sa.false())
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    expires_at: Mapped[datetime | None]
    revoked_at: Mapped[datetime | None]
    last_used_at: Mapped[datetime | None]

    __table_args__ = (sa.Index("ix_api_tokens_user_id", "user_id"),)


class Team(Base):
    __tablename__ = "teams"

    id: Mapped[str] = mapped_column(sa.String(36), primary_key=True, default=new_id)
    name: Mapped[str] = mapped_column(sa.String(200))
    #: Quotas; ``None`` = the install's default (settings).
    max_storage_bytes: Mapped[int | None] = mapped_column(sa.BigInteger)
    max_photos: Mapped[int | None]
    max_concurrent_jobs: Mapped[int | None]
    created_at: Mapped[datetime] = mapped_column(default=utcnow)

    members: Mapped[list[Membership]] = relationship(
        back_populates="team", cascade="all, delete-orphan", passive_deletes=True
    )


class Membership(Base):
    __tablename__ = "memberships"

    team_id: Mapped[str] = mapped_column(
        sa.ForeignKey("teams.id", ondelete="CASCADE"), primary_key=True
    )
    user_id: Mapped[str] = mapped_column(
        sa.ForeignKey("users.id", ondelete="CASCADE"), primary_key=True
    )
    role: Mapped[Role] = mapped_column(_state_type(Role, "role"))
    created_at: Mapped[datetime] = mapped_column(default=utcnow)

    team: Mapped[Team] = relationship(back_populates="members")
    user: Mapped[User] = relationship()

    __table_args__ = (sa.Index("ix_memberships_user_id", "user_id"),)


class Invite(Base):
    """An invitation to a team: a link (its secret stored as its SHA-256) or, with
    ``email``, one addressed to whoever holds (or signs up with) that address, who
    accepts or declines it when signed in."""

    __tablename__ = "invites"

    id: Mapped[str] = mapped_column(sa.String(36), primary_key=True, default=new_id)
    team_id: Mapped[str] = mapped_column(sa.ForeignKey("teams.id", ondelete="CASCADE"))
    token_hash: Mapped[str] = mapped_column(sa.String(64), unique=True)
    role: Mapped[Role] = mapped_column(_state_type(Role, "role"))
    created_by: Mapped[str | None] = mapped_column(
        sa.ForeignKey("users.id", ondelete="SET NULL")
    )
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    expires_at: Mapped[datetime]
    accepted_at: Mapped[datetime | None]
    #: Lower-cased; ``None`` for a link invite.
    email: Mapped[str | None] = mapped_column(sa.String(320))

    __table_args__ = (sa.Index("ix_invites_email", "email"),)


class LibraryShare(Base):
    """A library shared read-only with another team: an offer until ``accepted_at``.

    A manager of the library who is an owner or editor of the receiving team shares at
    once; anyone else's share waits for one of the receiving team's owners to accept it.
    """

    __tablename__ = "library_shares"

    library_id: Mapped[str] = mapped_column(
        sa.ForeignKey("libraries.id", ondelete="CASCADE"), primary_key=True
    )
    team_id: Mapped[str] = mapped_column(
        sa.ForeignKey("teams.id", ondelete="CASCADE"), primary_key=True
    )
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    offered_by: Mapped[str | None] = mapped_column(
        sa.ForeignKey("users.id", ondelete="SET NULL")
    )
    #: ``None`` while the share is an offer the receiving team has not accepted.
    accepted_at: Mapped[datetime | None]

    __table_args__ = (sa.Index("ix_library_shares_team_id", "team_id"),)


class LoginFailure(Base):
    """A failed log-in, for rate limiting per account and per address."""

    __tablename__ = "login_failures"

    id: Mapped[int] = mapped_column(primary_key=True)
    email: Mapped[str] = mapped_column(sa.String(320))
    address: Mapped[str] = mapped_column(sa.String(64))
    created_at: Mapped[datetime] = mapped_column(default=utcnow)

    __table_args__ = (
        sa.Index("ix_login_failures_email_created_at", "email", "created_at"),
        sa.Index("ix_login_failures_address_created_at", "address", "created_at"),
    )


class AuditEntry(Base):
    """Who did what: uploads, deletions, shares, role changes."""

    __tablename__ = "audit_log"

    id: Mapped[int] = mapped_column(primary_key=True)
    team_id: Mapped[str | None] = mapped_column(sa.ForeignKey("teams.id", ondelete="CASCADE"))
    user_id: Mapped[str | None] = mapped_column(sa.ForeignKey("users.id", ondelete="SET NULL"))
    action: Mapped[str] = mapped_column(sa.String(64))
    subject_type: Mapped[str] = mapped_column(sa.String(32))
    subject_id: Mapped[str | None] = mapped_column(sa.String(64))
    details: Mapped[dict[str, Any]] = mapped_column(default=dict)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)

    user: Mapped[User | None] = relationship()

    __table_args__ = (sa.Index("ix_audit_log_team_id_id", "team_id", "id"),)


class Library(Base):
    """A photo library, owned by a person (``owner_id``) or a team (``team_id``)."""

    __tablename__ = "libraries"

    id: Mapped[str] = mapped_column(sa.String(36), primary_key=True, default=new_id)
    name: Mapped[str] = mapped_column(sa.String(200))
    owner_id: Mapped[str | None] = mapped_column(sa.ForeignKey("users.id", ondelete="CASCADE"))
    team_id: Mapped[str | None] = mapped_column(sa.ForeignKey("teams.id", ondelete="CASCADE"))
    photo_count: Mapped[int] = mapped_column(default=0, server_default=sa.text("0"))
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    updated_at: Mapped[datetime] = mapped_column(default=utcnow, onupdate=utcnow)

    photos: Mapped[list[Photo]] = relationship(
        back_populates="library", cascade="all, delete-orphan", passive_deletes=True
    )
    collages: Mapped[list[Collage]] = relationship(
        back_populates="library", cascade="all, delete-orphan", passive_deletes=True
    )

    __table_args__ = (
        sa.Index("ix_libraries_created_at", "created_at"),
        sa.Index("ix_libraries_owner_id", "owner_id"),
        sa.Index("ix_libraries_team_id", "team_id"),
    )


class Photo(Base):
    """One original in a library; ``sha256`` is its content hash, unique per library."""

    __tablename__ = "photos"

    id: Mapped[str] = mapped_column(sa.String(36), primary_key=True, default=new_id)
    library_id: Mapped[str] = mapped_column(
        sa.ForeignKey("libraries.id", ondelete="CASCADE")
    )
    sha256: Mapped[str] = mapped_column(sa.String(64))
    #: Storage key of the original bytes (content-addressed, shared by equal uploads).
    original_key: Mapped[str] = mapped_column(sa.String(255))
    original_name: Mapped[str] = mapped_column(sa.String(255))
    size_bytes: Mapped[int] = mapped_column(sa.BigInteger)
    #: Known once the photo has been decoded (``None`` while pending).
    width: Mapped[int | None]
    height: Mapped[int | None]
    state: Mapped[PhotoState] = mapped_column(
        _state_type(PhotoState, "state"), default=PhotoState.PENDING
    )
    #: Why it was rejected (a message a person can act on).
    reason: Mapped[str | None] = mapped_column(sa.Text)
    #: A 256 px JPEG made by the indexer (``None`` while pending).
    thumbnail_key: Mapped[str | None] = mapped_column(sa.String(255))
    created_at: Mapped[datetime] = mapped_column(default=utcnow)

    library: Mapped[Library] = relationship(back_populates="photos")

    __table_args__ = (
        sa.UniqueConstraint("library_id", "sha256"),
        sa.Index("ix_photos_library_id_created_at", "library_id", "created_at"),
        sa.Index("ix_photos_library_id_state", "library_id", "state"),
    )


class Target(Base):
    """An uploaded target image, kept so that later jobs can reuse it by id."""

    __tablename__ = "targets"

    id: Mapped[str] = mapped_column(sa.String(36), primary_key=True, default=new_id)
    sha256: Mapped[str] = mapped_column(sa.String(64))
    key: Mapped[str] = mapped_column(sa.String(255))
    name: Mapped[str] = mapped_column(sa.String(255))
    owner_id: Mapped[str | None] = mapped_column(sa.ForeignKey("users.id", ondelete="CASCADE"))
    width: Mapped[int]
    height: Mapped[int]
    created_at: Mapped[datetime] = mapped_column(default=utcnow)

    __table_args__ = (sa.Index("ix_targets_sha256", "sha256"),)


class Collage(Base):
    """A collage job. This row, not the event stream, is the truth about the job's state."""

    __tablename__ = "collages"

    id: Mapped[str] = mapped_column(sa.String(36), primary_key=True, default=new_id)
    library_id: Mapped[str] = mapped_column(
        sa.ForeignKey("libraries.id", ondelete="CASCADE")
    )
    state: Mapped[CollageState] = mapped_column(
        _state_type(CollageState, "state"), default=CollageState.QUEUED
    )
    #: Validated engine parameters (``worker.engine.params`` as JSON).
    params: Mapped[dict[str, Any]]
    seed: Mapped[int | None] = mapped_column(sa.BigInteger)
    target_key: Mapped[str] = mapped_column(sa.String(255))
    target_id: Mapped[str | None] = mapped_column(
        sa.ForeignKey("targets.id", ondelete="SET NULL")
    )
    created_by: Mapped[str | None] = mapped_column(
        sa.ForeignKey("users.id", ondelete="SET NULL")
    )
    #: The team whose members see the collage (besides its creator): the team the
    #: creator used the library as a member of (its own team, or one it is shared with);
    #: ``None`` = only the creator (and administrators).
    team_id: Mapped[str | None] = mapped_column(
        sa.ForeignKey("teams.id", ondelete="SET NULL")
    )
    #: The job this one was rerun from, if any.
    parent_id: Mapped[str | None] = mapped_column(sa.String(36))
    preset: Mapped[str] = mapped_column(
        sa.String(32), default="balanced", server_default="balanced"
    )
    result_key: Mapped[str | None] = mapped_column(sa.String(255))
    #: The collage plan (``collage.json``) once the job succeeded.
    plan_key: Mapped[str | None] = mapped_column(sa.String(255))
    #: What a print render needs: ``.npz`` of labels, correction and strength.
    layers_key: Mapped[str | None] = mapped_column(sa.String(255))
    #: An animated GIF of the passes and the result, for sharing.
    animation_key: Mapped[str | None] = mapped_column(sa.String(255))
    error: Mapped[str | None] = mapped_column(sa.Text)
    #: 0.0 .. 1.0 over the whole job.
    progress: Mapped[float] = mapped_column(default=0.0, server_default=sa.text("0"))
    stage: Mapped[str | None] = mapped_column(sa.String(64))
    #: Refinement passes planned (``params.levels``) and the one running (0-based).
    levels: Mapped[int] = mapped_column(default=1, server_default=sa.text("1"))
    level: Mapped[int | None]
    metrics: Mapped[dict[str, Any] | None] = mapped_column(sa.JSON())
    timings: Mapped[dict[str, Any] | None] = mapped_column(sa.JSON())
    #: Set by ``POST /collages/{id}/cancel``; the worker stops at its next progress point.
    cancel_requested: Mapped[bool] = mapped_column(default=False, server_default=sa.false())
    #: Deliveries of the job's task (a redelivered job restarts from its seed).
    attempts: Mapped[int] = mapped_column(default=0, server_default=sa.text("0"))
    #: Renewed every few seconds by the worker running the job; a stale one means
    #: no live worker holds it (a redelivered or re-enqueued task may take it over).
    heartbeat_at: Mapped[datetime | None]
    #: When its task was last sent to the broker (the reconciler sends it again if the
    #: broker lost it).
    enqueued_at: Mapped[datetime | None]
    #: ``host:pid`` of the process running the current attempt.
    worker: Mapped[str | None] = mapped_column(sa.String(255))
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    started_at: Mapped[datetime | None]
    finished_at: Mapped[datetime | None]

    library: Mapped[Library] = relationship(back_populates="collages")
    #: The target row (None once it is deleted; the collage keeps ``target_key``).
    target: Mapped[Target | None] = relationship()
    prints: Mapped[list[PrintJob]] = relationship(
        back_populates="collage", cascade="all, delete-orphan", passive_deletes=True
    )
    passes: Mapped[list[CollagePass]] = relationship(
        back_populates="collage",
        cascade="all, delete-orphan",
        passive_deletes=True,
        order_by="CollagePass.level",
    )

    __table_args__ = (
        sa.Index("ix_collages_library_id_created_at", "library_id", "created_at"),
        sa.Index("ix_collages_state_created_at", "state", "created_at"),
        sa.Index("ix_collages_team_id", "team_id"),
    )


class CollagePass(Base):
    """One refinement pass of a job: its collage image, error map and active tiles."""

    __tablename__ = "collage_passes"

    id: Mapped[int] = mapped_column(primary_key=True)
    collage_id: Mapped[str] = mapped_column(
        sa.ForeignKey("collages.id", ondelete="CASCADE")
    )
    level: Mapped[int]
    image_key: Mapped[str] = mapped_column(sa.String(255))
    error_map_key: Mapped[str] = mapped_column(sa.String(255))
    active_key: Mapped[str | None] = mapped_column(sa.String(255))
    metrics: Mapped[dict[str, Any]] = mapped_column(default=dict)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)

    collage: Mapped[Collage] = relationship(back_populates="passes")

    # The unique constraint's index serves "passes of a job by level".
    __table_args__ = (sa.UniqueConstraint("collage_id", "level"),)


class PrintJob(Base):
    """A print-size render of a finished collage's plan: a job like a collage (it
    counts in the concurrent-jobs quota and a worker holds it with the same lease)."""

    __tablename__ = "print_jobs"

    id: Mapped[str] = mapped_column(sa.String(36), primary_key=True, default=new_id)
    collage_id: Mapped[str] = mapped_column(
        sa.ForeignKey("collages.id", ondelete="CASCADE")
    )
    size: Mapped[int]
    #: What is made: ``png``, ``jpeg``, ``tiff`` (a file to download) or ``dzi`` (the
    #: deep-zoom tile pyramid, a zip of the Deep Zoom layout, for the viewer).
    format: Mapped[str] = mapped_column(sa.String(8), default="png",
                                        server_default=sa.text("'png'"))
    #: Pixels per inch written into the file (0: none stated).
    dpi: Mapped[int] = mapped_column(default=0, server_default=sa.text("0"))
    #: JPEG quality (1-100; 0 for the other formats).
    quality: Mapped[int] = mapped_column(default=0, server_default=sa.text("0"))
    state: Mapped[CollageState] = mapped_column(
        _state_type(CollageState, "state"), default=CollageState.QUEUED
    )
    #: The file (or the pyramid's zip), once rendered.
    result_key: Mapped[str | None] = mapped_column(sa.String(255))
    error: Mapped[str | None] = mapped_column(sa.Text)
    #: Once rendered: the largest factor a tile's original photo is enlarged by in this
    #: print, and how many tiles are enlarged more than 2x (they print soft).
    upscale: Mapped[float | None]
    upscaled_tiles: Mapped[int | None]
    #: Who asked for it (the last one to queue it).
    created_by: Mapped[str | None] = mapped_column(
        sa.ForeignKey("users.id", ondelete="SET NULL")
    )
    #: 0.0 .. 1.0: the rows of the print rendered so far.
    progress: Mapped[float] = mapped_column(default=0.0, server_default=sa.text("0"))
    #: The lease, as on :class:`Collage`: deliveries, renewal, last send, holder.
    attempts: Mapped[int] = mapped_column(default=0, server_default=sa.text("0"))
    heartbeat_at: Mapped[datetime | None]
    enqueued_at: Mapped[datetime | None]
    worker: Mapped[str | None] = mapped_column(sa.String(255))
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    started_at: Mapped[datetime | None]
    finished_at: Mapped[datetime | None]

    collage: Mapped[Collage] = relationship(back_populates="prints")

    __table_args__ = (
        sa.UniqueConstraint("collage_id", "size", "format", "dpi", "quality"),
        sa.Index("ix_print_jobs_state", "state"),
    )


class JobEvent(Base):
    """A persisted job event; ``id`` is the SSE event id (increasing, never reused)."""

    __tablename__ = "job_events"

    id: Mapped[int] = mapped_column(primary_key=True)
    collage_id: Mapped[str] = mapped_column(
        sa.ForeignKey("collages.id", ondelete="CASCADE")
    )
    type: Mapped[str] = mapped_column(sa.String(32))
    payload: Mapped[dict[str, Any]] = mapped_column(default=dict)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)

    # Tailing a stream: WHERE collage_id = ? AND id > ? ORDER BY id.
    # sqlite_autoincrement: SQLite must not reuse the ids of deleted rows.
    __table_args__ = (
        sa.Index("ix_job_events_collage_id_id", "collage_id", "id"),
        {"sqlite_autoincrement": True},
    )


#: Every column that holds a storage key (an object is removed once none refers to it).
KEY_COLUMNS = (
    Photo.original_key, Photo.thumbnail_key, Target.key, Collage.target_key, Collage.result_key,
    Collage.plan_key, Collage.layers_key, Collage.animation_key, CollagePass.image_key,
    CollagePass.error_map_key, CollagePass.active_key, PrintJob.result_key,
)
