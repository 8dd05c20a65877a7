"""The ``photocollage`` command's wiring (worker.cli): the commands it runs are the ones
it lists, and its options reach the settings and the processes it starts, not its own
environment."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from worker import cli
from worker.engine.cli import build_parser, engine_commands


def test_every_command_is_the_engines_then_the_services() -> None:
    names = list(cli.commands())
    assert names[:len(engine_commands())] == list(engine_commands())
    assert names[len(engine_commands()):] == ["serve", "api", "worker", "migrate", "check",
                                               "reindex", "backup", "restore"]


def test_options_reach_the_settings_and_started_processes_not_this_environment(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("PHOTOCOLLAGE_PORT", "8123")
    monkeypatch.delenv("PHOTOCOLLAGE_DATA_DIR", raising=False)
    before = dict(os.environ)
    args = build_parser(cli.commands()).parse_args(
        ["serve", "--data-dir", str(tmp_path / "data"), "--host", "0.0.0.0"])
    settings = cli._settings_from(args)
    assert dict(os.environ) == before  # nothing rewritten
    assert settings.data_dir == (tmp_path / "data").resolve() and settings.data_dir.is_dir()
    assert (settings.host, settings.port) == ("0.0.0.0", 8123)  # the rest from the environment
    started = cli._environment(settings)
    assert {k: started[k] for k in ("PHOTOCOLLAGE_DATA_DIR", "PHOTOCOLLAGE_HOST",
                                    "PHOTOCOLLAGE_PORT")} == {
        "PHOTOCOLLAGE_DATA_DIR": str(settings.data_dir), "PHOTOCOLLAGE_HOST": "0.0.0.0",
        "PHOTOCOLLAGE_PORT": "8123"}
    assert started["PATH"] == os.environ["PATH"]
