"""Tests of the ``photocollage`` command line (worker.engine.cli)."""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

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


def test_demo_builds_a_collage_from_the_sample_photos(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    sources = cli.demo_sources()
    assert {"astronaut.png", "coffee.png", "chelsea.png"} <= set(sources)
    data = tmp_path / "data"
    code = cli.main(["demo", "--data-dir", str(data), "--workers", "1", "--size", "192"])
    out = capsys.readouterr().out
    assert code == 0
    store = data / "demo-store"
    assert f"demo photo store: {store.resolve()}" in out
    library = Library.open(store)
    # every sample photo but the target, each with a mirror and five crops
    assert len(library) == 7 * (len(sources) - 1)
    assert not any(name.startswith("chelsea") for name in library.names)
    collage = data / "demo" / "collage.png"
    assert f"demo collage: {collage.resolve()}" in out
    assert Image.open(collage).size == (192, 128)
    plan = json.loads((data / "demo" / "collage" / "collage.json").read_text())
    assert {t["photo"]["name"] for t in plan["tiles"]} <= set(library.names)


def test_the_commands_run_are_the_ones_given() -> None:
    assert list(cli.engine_commands()) == ["index", "demo", "make", "render"]
    ran: list[argparse.Namespace] = []

    def arguments(parser: argparse.ArgumentParser) -> None:
        parser.add_argument("--flag", action="store_true")

    extra = cli.Subcommand("a test command", arguments, lambda args: ran.append(args) or 7)
    assert cli.main(["extra-test", "--flag"], {"extra-test": extra}) == 7
    assert ran[0].flag is True
    with pytest.raises(SystemExit):  # a command not given is unknown
        cli.build_parser({"extra-test": extra}).parse_args(["index", "folder"])
    with pytest.raises(SystemExit):  # and one given to another parser is not registered here
        cli.build_parser().parse_args(["extra-test"])


def _target(tmp_path: Path) -> Path:
    import skimage.data

    path = tmp_path / "target.png"
    Image.fromarray(skimage.data.astronaut()[::2, ::2]).save(path)
    return path


def test_make_writes_the_collage_its_passes_and_plan(
    tmp_path: Path, sample_store: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "one" / "out.png"
    args = ["make", str(_target(tmp_path)), "--library", str(sample_store), "-o", str(out),
            "--size", "200", "--levels", "2", "--seed", "3", "--set", "initial_tiles=6"]
    assert cli.main([*args, "--workers", "1"]) == 0
    folder = out.with_suffix("")
    plan = json.loads((folder / "collage.json").read_text())
    assert plan["seed"] == 3 and plan["params"]["initial_tiles"] == 6.0
    assert plan["size"] == [200, 200]
    for entry in plan["passes"]:
        for name in entry["files"].values():
            assert (folder / name).is_file()
    labels = np.asarray(Image.open(folder / "labels.png"))
    assert labels.shape == (200, 200) and labels.max() == len(plan["tiles"]) - 1
    assert set(plan["timings"]) >= {"features", "tiling", "matching", "compositing",
                                     "discernibility"}
    measured = plan["metrics"]["discernibility"]
    assert measured["corrected"]["tiles"] == measured["uncorrected"]["tiles"] == len(plan["tiles"])
    assert all(set(t["discernible"]) >= {"recognised", "recognised_uncorrected"}
               for t in plan["tiles"])
    # two matching processes give the same collage, bit for bit
    out2 = tmp_path / "two" / "out.png"
    assert cli.main([*args[:5], str(out2), *args[6:], "--workers", "2"]) == 0
    np.testing.assert_array_equal(np.asarray(Image.open(out)), np.asarray(Image.open(out2)))
    assert "of the area in tiles whose photo can be recognised" in capsys.readouterr().out


def test_make_refuses_bad_parameters_before_work(
    tmp_path: Path, sample_store: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code = cli.main(["make", str(_target(tmp_path)), "--library", str(sample_store),
                     "-o", str(tmp_path / "x.png"), "--set", "s_roi=7"])
    assert code == 2
    assert "'s_roi' = 7.0 is out of range [1.0, 3.0]" in capsys.readouterr().err
    assert not (tmp_path / "x.png").exists()


def test_make_refuses_a_library_too_small_for_max_uses(
    tmp_path: Path, sample_store: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code = cli.main(["make", str(_target(tmp_path)), "--library", str(sample_store),
                     "-o", str(tmp_path / "x.png"), "--size", "256", "--levels", "2",
                     "--set", "initial_tiles=80", "--set", "max_uses=1",
                     "--set", "refine_fraction=0.25", "--workers", "1"])
    assert code == 2
    err = capsys.readouterr().err
    assert "max_uses = 1 needs at least 38 photos for 38 tiles; this library has 24." in err
    assert "Add 14 photos, allow each photo 2 times" in err
    assert not (tmp_path / "x.png").exists() and not (tmp_path / "x").exists()


def test_render_makes_a_print_from_the_originals(
    tmp_path: Path, sample_store: Path
) -> None:
    out = tmp_path / "out.png"
    assert cli.main(["make", str(_target(tmp_path)), "--library", str(sample_store),
                     "-o", str(out), "--size", "160", "--levels", "1", "--workers", "1"]) == 0
    big = tmp_path / "big.png"
    assert cli.main(["render", str(out.with_suffix("") / "collage.json"), "--size", "640",
                     "-o", str(big)]) == 0
    print_image = np.asarray(Image.open(big)).astype(np.float32) / 255
    small = np.asarray(Image.open(out)).astype(np.float32) / 255
    assert print_image.shape == (640, 640, 3)
    # the print shrunk back is the working-size collage (up to resampling)
    import cv2

    shrunk = cv2.resize(print_image, (160, 160), interpolation=cv2.INTER_AREA)
    assert np.abs(shrunk - small).mean() < 0.03
    # and it has more detail than an enlargement of the working size
    enlarged = cv2.resize(small, (640, 640), interpolation=cv2.INTER_CUBIC)
    def sharpness(image):
        return float(np.abs(cv2.Laplacian(image.mean(axis=2), cv2.CV_32F)).mean())
    assert sharpness(print_image) > 1.3 * sharpness(enlarged)


def test_make_on_a_store_without_sift_features_says_how_to_add_them(
    tmp_path: Path, sample_store: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import shutil

    store = tmp_path / "old-store"
    shutil.copytree(sample_store, store)
    manifest = json.loads((store / "manifest.json").read_text())
    manifest["maps"] = {}
    for entry in manifest["photos"].values():
        entry["maps"] = {}
    (store / "manifest.json").write_text(json.dumps(manifest))
    out = tmp_path / "out.png"
    assert cli.main(["make", str(_target(tmp_path)), "--library", str(store), "-o", str(out),
                     "--size", "128", "--levels", "1", "--workers", "1"]) == 0
    assert "discernibility not measured" in capsys.readouterr().err
    plan = json.loads((out.with_suffix("") / "collage.json").read_text())
    assert plan["metrics"]["discernibility"] is None
    assert out.is_file()


def test_python_m_runs_the_engines_commands() -> None:
    """``python -m worker.engine.cli`` (the bench scripts' and test_print_memory's way) has
    its commands when its main runs."""
    import subprocess
    import sys

    answer = subprocess.run([sys.executable, "-m", "worker.engine.cli", "--help"],
                            capture_output=True, text=True, timeout=120, check=False)
    assert answer.returncode == 0, answer.stderr
    assert all(name in answer.stdout for name in cli.engine_commands())
