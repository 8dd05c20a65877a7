"""Tests of the ``photocollage`` command line (worker.engine.cli)."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path

import pytest

from worker.engine import cli
from worker.engine.store import Library

WritePhotos = Callable[..., dict[str, Path]]


def test_index_end_to_end(
    tmp_path: Path, write_photos: WritePhotos, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = tmp_path / "photos"
    write_photos(3, folder=folder)
    (folder / "broken.jpg").write_bytes(b"\xff\xd8\xff\xe0 not really")
    store = tmp_path / "store"
    code = cli.main(["index", str(folder), "--store", str(store), "--workers", "1"])
    out = capsys.readouterr().out
    assert code == 0  # rejections do not fail the run
    assert "rejected 1 file(s):" in out
    assert "  broken.jpg: truncated or corrupt JPEG" in out
    assert "3 added" in out and "3 photos in" in out
    assert sorted(Library.open(store).names) == ["photo-000.jpg", "photo-001.jpg",
                                                 "photo-002.jpg"]
    code = cli.main(["index", str(folder), "--store", str(store), "--workers", "1"])
    assert code == 0
    assert "3 unchanged" in capsys.readouterr().out


def test_index_fails_when_nothing_could_be_indexed(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = tmp_path / "photos"
    folder.mkdir()
    (folder / "a.jpg").write_bytes(b"")
    (folder / "b.png").write_text("text")
    code = cli.main(["index", str(folder), "--store", str(tmp_path / "store"), "--workers", "1"])
    captured = capsys.readouterr()
    assert code == 1
    assert "a.jpg: empty file" in captured.out
    assert "no photo could be indexed" in captured.err


def test_index_of_an_empty_folder_succeeds(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "empty").mkdir()
    code = cli.main(["index", str(tmp_path / "empty"), "--store", str(tmp_path / "store")])
    assert code == 0
    assert "no image files" in capsys.readouterr().out


def test_usage_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = cli.main(["index", str(tmp_path / "missing"), "--store", str(tmp_path / "s")])
    assert code == 2
    assert "not a folder" in capsys.readouterr().err
    for argv in (["index", str(tmp_path)], ["index", str(tmp_path), "--store", "s",
                                            "--workers", "0"], []):
        with pytest.raises(SystemExit) as exited:
            cli.main(argv)
        assert exited.value.code == 2


def test_version(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exited:
        cli.main(["--version"])
    assert exited.value.code == 0
    assert capsys.readouterr().out.startswith("photocollage ")


def test_demo_indexes_the_scikit_image_sample_photos(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    sources = cli.demo_sources()
    assert {"astronaut.png", "coffee.png", "chelsea.png"} <= set(sources)
    code = cli.main(["demo", "--data-dir", str(tmp_path / "data"), "--workers", "1"])
    out = capsys.readouterr().out
    assert code == 0
    store = tmp_path / "data" / "demo-store"
    assert f"demo photo store: {store.resolve()}" in out
    library = Library.open(store)
    assert sorted(library.names) == sorted(sources)


def test_subcommands_are_a_registry() -> None:
    assert {"index", "demo"} <= set(cli.SUBCOMMANDS)
    with pytest.raises(ValueError, match="already registered"):
        cli.subcommand("index", help="again")(lambda args: 0)
    ran: list[argparse.Namespace] = []

    def arguments(parser: argparse.ArgumentParser) -> None:
        parser.add_argument("--flag", action="store_true")

    try:
        cli.subcommand("extra-test", help="a test command", arguments=arguments)(
            lambda args: ran.append(args) or 7
        )
        assert cli.main(["extra-test", "--flag"]) == 7
        assert ran[0].flag is True
    finally:
        del cli.SUBCOMMANDS["extra-test"]
