"""Service settings from the environment (prefix ``PHOTOCOLLAGE_``), read once.

Nothing connects at import time: ``get_settings()`` builds the settings on
first use and caches them; the app factory and the worker create clients from
them in their own start-up.
"""

from __future__ import annotations

import ipaddress
from functools import lru_cache
from pathlib import Path
from typing import Annotated

from pydantic import Field, field_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict

Network = ipaddress.IPv4Network | ipaddress.IPv6Network


class Settings(BaseSettings):
    """Embedded defaults (SQLite, a local data folder) unless configured otherwise."""

    model_config = SettingsConfigDict(env_prefix="PHOTOCOLLAGE_", env_file=".env", extra="ignore")

    data_dir: Path = Field(Path("data"), description="Originals, indexes, passes and results.")
    database_url: str = Field("", description="SQLAlchemy URL; empty = SQLite in data_dir.")
    broker_url: str = Field("", description="Celery broker; empty = SQLite in data_dir.")
    host: str = "127.0.0.1"
    port: int = Field(8000, ge=1, le=65535)
    max_pixels: int = Field(100_000_000, ge=1, description="Decompression-bomb guard per photo.")
    max_upload_bytes: int = Field(2 * 2**30, ge=1, description="One uploaded file or archive.")
    max_image_bytes: int = Field(200 * 2**20, ge=1, description="One photo, also inside a zip.")
    max_images_per_library: int = Field(100_000, ge=1)
    max_target_pixels: int = Field(100_000_000, ge=1, description="Pixels of a target image.")
    max_concurrent_jobs: int = Field(20, ge=1, description="Queued plus running collage jobs.")
    max_print_size: int = Field(16_000, ge=256, description="Long side of a print render (px).")
    max_prints_per_collage: int = Field(16, ge=1, description="Print renders (every size, "
                                        "format and DPI, pyramids included) one collage may "
                                        "have.")
    zoom_size: int = Field(8_000, ge=0, description="Long side (px) of the deep-zoom pyramid "
                           "made automatically when a collage succeeds (0 = none; larger "
                           "ones on request, up to max_print_size).")
    worker_concurrency: int = Field(2, ge=1, description="Worker processes of `serve`.")
    worker_nice: int = Field(10, ge=0, le=19, description="Niceness of the Celery workers "
                             "`serve` and `worker` start: collage work yields the CPU to the "
                             "API on a shared machine (0 = same priority).")
    match_chunks: int = Field(12, ge=1, description="Pieces a matching pass is split into.")
    visibility_timeout: int = Field(6 * 3600, ge=60, description="Seconds before redelivery.")
    job_lease_seconds: float = Field(20.0, ge=2.0, description="A running job whose worker "
                                     "has not renewed its heartbeat for this long is orphaned.")
    signup: str = Field("open", pattern="^(open|invite)$", description="Later sign-ups: open or "
                        "invite-only (the first account, the administrator, is always allowed).")
    session_days: int = Field(14, ge=1, description="A web log-in lasts this long.")
    secure_cookies: bool = Field(False, description="Mark cookies Secure (behind HTTPS).")
    login_attempts_per_account: int = Field(5, ge=1, description="Failed log-ins per account "
                                            "per window before 429.")
    login_attempts_per_address: int = Field(20, ge=1)
    login_window_seconds: int = Field(900, ge=1)
    trusted_proxies: Annotated[tuple[Network, ...], NoDecode] = Field(
        (), description="Addresses or networks (CIDR) of the reverse proxies whose "
        "X-Forwarded-For names the client (comma-separated; empty = trust none: the "
        "address of the connection is the client's).")
    quota_storage_bytes: int = Field(50 * 2**30, ge=0, description="Default per team/person.")
    quota_photos: int = Field(100_000, ge=0, description="Default per team/person.")
    quota_jobs: int = Field(4, ge=1, description="Concurrent jobs per team/person (default).")
    reconcile_seconds: float = Field(30.0, ge=0.0, description="How often the API re-sends "
                                     "the tasks of jobs no worker holds (0 = never).")
    requeue_after_seconds: float = Field(300.0, ge=1.0, description="A queued job sent this "
                                         "long ago is sent again (a broker that lost it).")
    sample_library: bool = Field(True, description="Create 'Sample photos' on first start.")
    api_workers: int = Field(1, ge=1, le=64, description="HTTP processes of `photocollage "
                             "api` (one core each; every one has its own threads and pool).")
    api_threads: int = Field(32, ge=5, le=1000, description="Threads serving requests in "
                             "one API process; 4 fewer requests hold a database session at "
                             "once, the others wait without a thread.")
    shutdown_grace_seconds: float = Field(5.0, ge=0.0, description="On SIGTERM/Ctrl-C, how "
                                          "long open requests and event streams may go on "
                                          "before they are closed (clients reconnect).")

    @field_validator("trusted_proxies", mode="before")
    @classmethod
    def _networks(cls, value: object) -> object:
        """``"10.0.0.1, 192.168.0.0/16"`` (or a list) -> networks; a bad entry is named."""
        items = value.split(",") if isinstance(value, str) else value
        if not isinstance(items, list | tuple):
            return value
        networks = []
        for item in items:
            text = str(item).strip()
            if not text:
                continue
            try:
                networks.append(ipaddress.ip_network(text, strict=False))
            except ValueError:
                msg = f"{text!r} is not an IP address or network (e.g. 10.0.0.1 or 10.0.0.0/8)"
                raise ValueError(msg) from None
        return tuple(networks)

    @property
    def resolved_database_url(self) -> str:
        return self.database_url or f"sqlite:///{(self.data_dir / 'photocollage.db').resolve()}"

    @property
    def resolved_broker_url(self) -> str:
        return self.broker_url or f"sqla+sqlite:///{(self.data_dir / 'broker.db').resolve()}"

    @property
    def storage_dir(self) -> Path:
        return self.data_dir / "objects"

    @property
    def stores_dir(self) -> Path:
        """One engine index (photo store) per library."""
        return self.data_dir / "stores"

    @property
    def work_dir(self) -> Path:
        """Scratch space of running jobs (matching chunks shared between workers)."""
        return self.data_dir / "work"


@lru_cache
def get_settings() -> Settings:
    return Settings()
