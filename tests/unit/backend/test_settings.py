from __future__ import annotations

from pathlib import Path

import pytest

from backend.settings import Settings


def test_embedded_defaults_use_sqlite_in_the_data_dir(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.delenv("PHOTOCOLLAGE_DATABASE_URL", raising=False)
    monkeypatch.delenv("PHOTOCOLLAGE_BROKER_URL", raising=False)
    settings = Settings(data_dir=tmp_path)
    assert settings.resolved_database_url == f"sqlite:///{tmp_path.resolve()}/photocollage.db"
    assert settings.resolved_broker_url.startswith("sqla+sqlite:///")


def test_environment_overrides(monkeypatch) -> None:
    monkeypatch.setenv("PHOTOCOLLAGE_DATABASE_URL", "postgresql+psycopg://db/test")
    monkeypatch.setenv("PHOTOCOLLAGE_PORT", "9001")
    settings = Settings()
    assert settings.resolved_database_url == "postgresql+psycopg://db/test"
    assert settings.port == 9001
    monkeypatch.setenv("PHOTOCOLLAGE_PORT", "0")
    with pytest.raises(ValueError, match="port"):
        Settings()


def test_trusted_proxies_from_a_comma_separated_list(monkeypatch) -> None:
    import ipaddress

    monkeypatch.setenv("PHOTOCOLLAGE_TRUSTED_PROXIES", " 10.0.0.1, 192.168.0.0/16,,::1 ")
    assert Settings().trusted_proxies == (ipaddress.ip_network("10.0.0.1/32"),
                                          ipaddress.ip_network("192.168.0.0/16"),
                                          ipaddress.ip_network("::1/128"))
    monkeypatch.setenv("PHOTOCOLLAGE_TRUSTED_PROXIES", "")
    assert Settings().trusted_proxies == ()
    monkeypatch.delenv("PHOTOCOLLAGE_TRUSTED_PROXIES")
    assert Settings().trusted_proxies == ()  # trust none by default
    monkeypatch.setenv("PHOTOCOLLAGE_TRUSTED_PROXIES", "10.0.0.1, proxy.local")
    with pytest.raises(ValueError, match="'proxy.local' is not an IP address or network"):
        Settings()
