"""A 16000 px print render stays under 3 GiB of memory (issue 13: one took 11 GB).

A collage of a small library of generated 3000 x 2000 photos is made at working
size, then rendered at 16000 px by ``photocollage render`` in a subprocess, which
runs the code a print job runs (:func:`worker.engine.render.render_png` with the
originals loader: strips streamed to the PNG encoder). Its peak resident memory
is read with ``getrusage(RUSAGE_CHILDREN)`` by a wrapper process that runs only
the render, so nothing else this test session started is counted.
"""

from __future__ import annotations

import json
import struct
import subprocess
import sys
import textwrap
from pathlib import Path

from tests.conftest import save_image, synthetic_photo
from worker.engine import cli

LIMIT_BYTES = 3 * 2**30
SIZE = 16_000

_MEASURE = textwrap.dedent("""
    import resource, subprocess, sys
    code = subprocess.call([sys.executable, "-m", "worker.engine.cli", "render", *sys.argv[1:]])
    peak_kib = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss  # KiB on Linux
    print(f"PEAK {peak_kib * 1024} {code}")
""")


def _collage(tmp_path: Path) -> Path:
    """collage.json of a 3:2 collage at 240 px (about 5 large tiles) from 12 generated photos
    of 6 MP."""
    folder = tmp_path / "photos"
    for seed in range(12):
        save_image(folder / f"p{seed:02d}.jpg", synthetic_photo(2000, 3000, seed=seed),
                   quality=90)
    target = save_image(tmp_path / "target.png", synthetic_photo(320, 480, seed=99))
    store = tmp_path / "store"
    assert cli.main(["index", str(folder), "--store", str(store), "--workers", "1"]) == 0
    out = tmp_path / "small.png"
    assert cli.main(["make", str(target), "--library", str(store), "-o", str(out),
                     "--size", "240", "--levels", "1", "--workers", "1",
                     "--set", "initial_tiles=40"]) == 0
    return out.with_suffix("") / "collage.json"


def test_a_16000_px_print_renders_in_under_3_gib(tmp_path: Path) -> None:
    plan = _collage(tmp_path)
    big = tmp_path / "big.png"
    answer = subprocess.run(
        [sys.executable, "-c", _MEASURE, str(plan), "--size", str(SIZE), "-o", str(big)],
        capture_output=True, text=True, timeout=900, check=True,
        cwd=Path(__file__).resolve().parents[2])
    peak, code = (int(v) for v in answer.stdout.split("PEAK ")[1].split())
    assert code == 0, answer.stderr
    print(f"peak RSS of the {SIZE} px render: {peak / 2**20:.0f} MiB")
    assert peak < LIMIT_BYTES, f"{peak / 2**30:.2f} GiB"
    height, width = json.loads(plan.read_text())["size"]
    data = big.read_bytes()
    assert data[12:16] == b"IHDR" and data[-8:-4] == b"IEND"  # a whole PNG
    assert struct.unpack(">II", data[16:24]) == (SIZE, round(height * SIZE / width))
    # photos, not an empty canvas: an even image this size would compress to < 1 MB
    assert len(data) > 50 * 2**20
