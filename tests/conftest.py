"""Shared fixtures: small synthetic photos and image files written with Pillow."""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from PIL import Image


def pytest_configure(config: pytest.Config) -> None:
    """Services the tests start make no deep-zoom pyramid after each collage (an extra
    print job per collage) unless a test asks for one with ``zoom_size``."""
    os.environ.setdefault("PHOTOCOLLAGE_ZOOM_SIZE", "0")


def synthetic_photo(height: int = 96, width: int = 128, seed: int = 0) -> np.ndarray:
    """A photo-like ``(height, width, 3)`` uint8 image: colour gradients, discs, fine texture.

    Different seeds give different content (and different bytes once encoded).
    """
    rng = np.random.default_rng(seed)
    rows, cols = np.mgrid[0:height, 0:width].astype(np.float32)
    rows /= max(height - 1, 1)
    cols /= max(width - 1, 1)
    base = rng.uniform(0.15, 0.85, size=3).astype(np.float32)
    slope = rng.uniform(-0.3, 0.3, size=(2, 3)).astype(np.float32)
    image = base + rows[..., None] * slope[0] + cols[..., None] * slope[1]
    for _ in range(3):
        centre = rng.uniform(0, 1, size=2)
        radius = rng.uniform(0.1, 0.3)
        inside = (rows - centre[0]) ** 2 + (cols - centre[1]) ** 2 < radius**2
        image[inside] = rng.uniform(0, 1, size=3)
    image += rng.normal(0, 0.03, size=image.shape).astype(np.float32)
    return (np.clip(image, 0, 1) * 255 + 0.5).astype(np.uint8)


@pytest.fixture
def make_photo() -> Callable[..., np.ndarray]:
    """``make_photo(height=96, width=128, seed=0)`` -> uint8 RGB array (see synthetic_photo)."""
    return synthetic_photo


def save_image(path: Path, pixels: np.ndarray | Image.Image, **save_options: Any) -> Path:
    """Write an array or Pillow image to ``path`` (format from the suffix), creating folders."""
    path.parent.mkdir(parents=True, exist_ok=True)
    image = pixels if isinstance(pixels, Image.Image) else Image.fromarray(pixels)
    image.save(path, **save_options)
    return path


@pytest.fixture
def write_photos(tmp_path: Path) -> Callable[..., dict[str, Path]]:
    """``write_photos(count, folder=tmp_path / "photos", size=(96, 128), start=0)``.

    Writes ``count`` distinct synthetic JPEGs ``photo-<seed>.jpg`` and returns
    them by name.
    """

    def write(
        count: int,
        folder: Path | None = None,
        size: tuple[int, int] = (96, 128),
        start: int = 0,
    ) -> dict[str, Path]:
        folder = tmp_path / "photos" if folder is None else folder
        written = {}
        for seed in range(start, start + count):
            name = f"photo-{seed:03d}.jpg"
            written[name] = save_image(folder / name, synthetic_photo(*size, seed=seed),
                                       quality=90)
        return written

    return write


#: scikit-image's bundled colour photos: a small real library for engine tests.
SAMPLE_PHOTOS = ("astronaut.png", "chelsea.png", "coffee.png", "rocket.jpg",
                 "hubble_deep_field.jpg", "motorcycle_left.png", "retina.jpg", "ihc.png")


@pytest.fixture(scope="session")
def sample_store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A real photo store indexed from scikit-image's sample photos plus crops and
    flips of them (24 photos), built once per test session."""
    import skimage.data

    from worker.engine.index import update_index

    folder = tmp_path_factory.mktemp("sample-photos")
    sources: dict[str, Path] = {}
    data = Path(skimage.data.__file__).parent
    for filename in SAMPLE_PHOTOS:
        name = filename.rsplit(".", 1)[0]
        pixels = np.asarray(Image.open(data / filename).convert("RGB"))
        h, w = pixels.shape[:2]
        variants = {
            name: pixels,
            f"{name}-flip": pixels[:, ::-1],
            f"{name}-crop": pixels[h // 4 :, : 3 * w // 4],
        }
        for key, image in variants.items():
            sources[f"{key}.png"] = save_image(folder / f"{key}.png",
                                               np.ascontiguousarray(image))
    store = tmp_path_factory.mktemp("sample-store") / "store"
    for _ in update_index(sources, store, workers=1):
        pass
    return store


class SmallDisk:
    """A real size-limited filesystem (tmpfs) mounted at ``path``: writes past its size
    fail with ENOSPC, and :meth:`read_only` remounts it so that they fail with EROFS."""

    def __init__(self, path: Path, size: str) -> None:
        import subprocess

        self.path = path
        path.mkdir(parents=True, exist_ok=True)
        mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs",
                                  str(path)], capture_output=True, text=True)
        if mounted.returncode != 0:
            pytest.skip(f"cannot mount a tmpfs here (needs root): {mounted.stderr.strip()}")

    def _remount(self, mode: str) -> None:
        import subprocess

        subprocess.run(["mount", "-o", f"remount,{mode}", str(self.path)], check=True)

    def read_only(self) -> None:
        self._remount("ro")

    def writable(self) -> None:
        self._remount("rw")

    def fill(self) -> None:
        """Take every free byte (a file ``filler`` at the root)."""
        with open(self.path / "filler", "wb") as out:
            try:
                while True:
                    out.write(b"\0" * 65536)
            except OSError:
                pass

    def unmount(self) -> None:
        import subprocess

        subprocess.run(["umount", "-l", str(self.path)], check=False)


@pytest.fixture
def small_disk(tmp_path: Path):
    """A 2 MiB disk at ``tmp_path / "disk"`` (see :class:`SmallDisk`)."""
    disk = SmallDisk(tmp_path / "disk", "2m")
    yield disk
    disk.unmount()
