"""A 16000 px deep-zoom pyramid is made within 3 GiB of memory (issue 16).

The collage of ``test_print_memory`` (generated 6 MP photos) is rendered at 16000 px
into a Deep Zoom pyramid by :func:`worker.print_files.render_file`, the code a print
job of format ``dzi`` runs (strips into a raw file, then libvips ``dzsave`` into a zip),
in a subprocess. Its peak resident memory is read with ``getrusage(RUSAGE_CHILDREN)`` by
a wrapper process that runs only the render, so nothing else this test session started
is counted. The wall time is printed for the README's benchmarks, never asserted.
"""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

from tests.integration.test_print_memory import LIMIT_BYTES, SIZE, _collage

_RENDER = textwrap.dedent("""
    import json, sys
    from pathlib import Path
    import numpy as np
    from PIL import Image
    from worker.engine.render import original_photos
    from worker.engine.store import Library
    from worker.print_files import Output, render_file

    plan_path, size, folder = Path(sys.argv[1]), int(sys.argv[2]), Path(sys.argv[3])
    plan = json.loads(plan_path.read_text())
    files, base = plan["files"], plan_path.parent
    labels = np.asarray(Image.open(base / files["labels"])).astype(np.int32)
    correction = np.load(base / files["correction"]).astype(np.float32)
    strength = np.load(base / files["strength"]).astype(np.float32)
    photos = original_photos(Library.open(plan["library"]))
    print(render_file(folder, plan, labels, correction, strength, photos, size=size,
                      output=Output("dzi")))
""")

_MEASURE = textwrap.dedent("""
    import resource, subprocess, sys, time
    start = time.monotonic()
    code = subprocess.call([sys.executable, "-c", sys.argv[1], *sys.argv[2:]])
    seconds = time.monotonic() - start
    peak_kib = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss  # KiB on Linux
    print(f"PEAK {peak_kib * 1024} {code} {seconds:.1f}")
""")


def test_a_16000_px_pyramid_is_made_in_under_3_gib(tmp_path: Path) -> None:
    plan = _collage(tmp_path)
    folder = tmp_path / "render"
    folder.mkdir()
    answer = subprocess.run(
        [sys.executable, "-c", _MEASURE, _RENDER, str(plan), str(SIZE), str(folder)],
        capture_output=True, text=True, timeout=1800, check=True,
        cwd=Path(__file__).resolve().parents[2])
    peak, code, seconds = answer.stdout.split("PEAK ")[1].split()
    assert int(code) == 0, answer.stderr
    stored = (folder / "zoom.zip").stat().st_size
    print(f"{SIZE} px pyramid: peak RSS {int(peak) / 2**20:.0f} MiB, {seconds} s, "
          f"{stored / 2**20:.0f} MiB stored")
    assert int(peak) < LIMIT_BYTES, f"{int(peak) / 2**30:.2f} GiB"
    height, width = json.loads(plan.read_text())["size"]
    rows = round(height * SIZE / width)
    with zipfile.ZipFile(folder / "zoom.zip") as pyramid:
        dzi = pyramid.read("zoom.dzi").decode()
        names = pyramid.namelist()
        deepest = math.ceil(math.log2(SIZE))
        tiles = {n for n in names if n.startswith(f"zoom_files/{deepest}/")}
        # every tile of the deepest level is there: the print's own pixels, 254 px a tile
        assert len(tiles) == math.ceil(SIZE / 254) * math.ceil(rows / 254)
        assert f"zoom_files/{deepest + 1}/0_0.jpg" not in names
        corner = pyramid.read(f"zoom_files/{deepest}/0_0.jpg")
    assert re.search(rf'Width="{SIZE}"', dzi) and re.search(rf'Height="{rows}"', dzi)
    assert corner[:2] == b"\xff\xd8"  # a JPEG
    assert not (folder / "print.raw").exists()  # the raw render is gone
