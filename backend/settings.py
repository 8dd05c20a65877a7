"""Service settings from the environment (prefix ``PHOTOCOLLAGE_``), read once.

Nothing connects at import time: ``get_settings()`` builds the settings on
first use and caches them; the app factory and the worker create clients from
them in their own start-up.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict


class Settings(BaseSettings):
    """Embedded defaults (SQLite, a local data folder) unless configured otherwise."""

    model_config = SettingsConfigDict(env_prefix="PHOTOCOLLAGE_", env_file=".env", extra="ignore")

    data_dir: Path = Field(Path("data"), description="Originals, indexes, passes and results.")
    database_url: str = Field("", description="SQLAlchemy URL; empty = SQLite in data_dir.")
    broker_url: str = Field("", description="Celery broker; empty = SQLite in data_dir.")
    host: str = "127.0.0.1"
    port: int = Field(8000, ge=1, le=65535)
    max_pixels: int = Field(100_000_000, ge=1, description="Decompression-bomb guard per photo.")

    @property
    def resolved_database_url(self) -> str:
        return self.database_url or f"sqlite:///{(self.data_dir / 'photocollage.db').resolve()}"

    @property
    def resolved_broker_url(self) -> str:
        return self.broker_url or f"sqla+sqlite:///{(self.data_dir / 'broker.db').resolve()}"


@lru_cache
def get_settings() -> Settings:
    return Settings()
