"""The scaled-out commands of docker-compose.yml, run directly (Docker does not run here):
``photocollage migrate`` then ``photocollage api`` on the local PostgreSQL and Redis."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import httpx
import pytest
import yaml

from tests.integration.workers import free_port, wait_for
from worker.cli import commands
from worker.engine.cli import build_parser

REPO = Path(__file__).resolve().parents[2]


def test_compose_declares_the_services_and_their_commands_exist() -> None:
    compose = yaml.safe_load((REPO / "docker-compose.yml").read_text())
    services = compose["services"]
    assert {"redis", "postgres", "migrate", "api", "worker"} <= set(services)
    parser = build_parser(commands())
    for name in ("migrate", "api", "worker"):
        args = parser.parse_args(services[name]["command"])
        assert args.command == name
    env = services["api"]["environment"]
    assert env["PHOTOCOLLAGE_BROKER_URL"].startswith("redis://")
    assert env["PHOTOCOLLAGE_DATABASE_URL"].startswith("postgresql")


@pytest.mark.postgres
@pytest.mark.redis
def test_migrate_then_api_on_postgres_and_redis(tmp_path: Path, pg_schema_url: str,
                                                redis_url: str) -> None:
    env = {k: v for k, v in os.environ.items() if not k.startswith("PHOTOCOLLAGE_")}
    env.update(PHOTOCOLLAGE_DATABASE_URL=pg_schema_url, PHOTOCOLLAGE_BROKER_URL=redis_url,
               PHOTOCOLLAGE_DATA_DIR=str(tmp_path / "data"))
    migrated = subprocess.run([sys.executable, "-m", "worker.cli", "migrate"], env=env,
                              capture_output=True, text=True, timeout=120)
    assert migrated.returncode == 0, migrated.stderr
    port = free_port()
    api = subprocess.Popen([sys.executable, "-m", "worker.cli", "api", "--port", str(port)],
                           env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=10) as client:
            def healthy():
                try:
                    return client.get("/health").status_code == 200
                except httpx.TransportError:
                    return False

            wait_for(healthy, timeout=60, what="the API")
            signed = client.post("/auth/signup", json={"email": "ops@example.com",
                                                       "password": "correct horse battery"})
            assert signed.status_code == 201
            created = client.post("/libraries", json={"name": "Shared"},
                                  headers={"X-CSRF-Token": signed.json()["csrf_token"]})
            assert created.status_code == 201
            assert client.get("/libraries").json()["total"] == 1
    finally:
        api.terminate()
        api.wait(30)
