"""Regenerate the shipped sample (``worker/sample/``) from the dev photo set in ``../shared``.

```
.venv/bin/python bench/make_sample.py [--source ../shared/data/dev] [--out worker/sample]
```

The selection rule, applied to every photo of ``<source>/library`` (file names start with
the Debian package they came from, ``<source>/LICENSES/<package>.copyright`` holds its
machine-readable copyright file):

1. Keep a photo only if its licence is known file by file and is one of :data:`ALLOWED`
   (public domain, CC0, CC-BY: redistributable, and a collage made from them owes a credit at
   most). Share-alike, GPL, GFDL, NC, ND and "the package's licence, whatever the photo is"
   are left out.
   - ``endless-sky``: its ``images/land/*`` stanzas. Every stanza whose pattern matches the
     name must be allowed (the author-suffix stanzas such as ``*-sfiera*`` are CC-BY-SA
     and win over the later ``mountain1*`` lists); the last match gives the credit.
   - ``gcompris``: only a stanza naming the file itself (most of its photos have none and
     fall under the package's GPL); a bare name that is ambiguous in the dev set (two
     files of that name in different folders) is left out.
   - ``lomiri``: a stanza naming the file; ``skimage``: the licences scikit-image states in
     its ``skimage.data`` docstrings (:data:`SKIMAGE`).
   - everything else (dlib, kphotoalbum, mate, plasma, opencv, palapeli, gnome faces,
     scratch) is GPL, share-alike or not stated file by file: out.
2. The dev targets (``<source>/targets``) pass the same rule; those of :data:`TARGETS` are
   shipped as the sample targets, the others join the library (a person, a rocket, a temple).
3. Each photo is decoded upright in sRGB, shrunk to at most :data:`LONG_SIDE` px on the long
   side (never enlarged) and written as a baseline JPEG of quality :data:`QUALITY` without
   metadata; ``CREDITS.tsv`` gets one line per file (source, author, licence, origin).

The output is deterministic for a given dev set; the script refuses to write more than
:data:`MAX_BYTES` in all.
"""

from __future__ import annotations

import argparse
import fnmatch
import re
import shutil
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from worker.engine.io import encode_jpeg, read_image, to_uint8  # noqa: E402

DEFAULT_SOURCE = REPO.parent / "shared" / "data" / "dev"
DEFAULT_OUT = REPO / "worker" / "sample"

ALLOWED = frozenset({"public-domain", "CC0-1.0", "CC-BY-1.0", "CC-BY-2.0", "CC-BY-3.0",
                     "CC-BY-4.0"})
LONG_SIDE = 800
QUALITY = 85
MAX_BYTES = 25_000_000

#: package of each source prefix and where its files sat in the package
PACKAGES = {"endless-sky": "endless-sky-data", "gcompris": "gcompris-qt-data",
            "lomiri": "lomiri-wallpapers-20.04"}

#: scikit-image's own statements (skimage/data/_fetchers.py docstrings)
SKIMAGE = {
    "astronaut": ("NASA (Eileen Collins, NASA Great Images database)", "public-domain",
                  "scikit-image skimage.data.astronaut; https://flic.kr/p/r9qvLn"),
    "chelsea": ("Stefan van der Walt", "CC0-1.0", "scikit-image skimage.data.chelsea"),
    "coffee": ("Rachel Michetti (courtesy of Pikolo Espresso Bar)", "CC0-1.0",
               "scikit-image skimage.data.coffee"),
    "rocket": ("SpaceX (DSCOVR launch on Falcon 9)", "public-domain",
               "scikit-image skimage.data.rocket; "
               "https://www.flickr.com/photos/spacexphotos/16511594820/"),
    "hubble_deep_field": ("NASA (Hubble eXtreme Deep Field)", "public-domain",
                          "scikit-image skimage.data.hubble_deep_field; hubblesite.org"),
}

#: scikit-learn's statements (sklearn/datasets/images/README.txt)
SKLEARN = {
    "china": ("danielbuechele", "CC-BY-2.0",
              "scikit-learn sklearn/datasets/images/china.jpg; "
              "https://www.flickr.com/photos/danielbuechele/6061409035/"),
    "flower": ("vultilion (scikit-learn's README credits danielbuechele)", "CC-BY-2.0",
               "scikit-learn sklearn/datasets/images/flower.jpg; "
               "https://www.flickr.com/photos/vultilion/6056698931/"),
}

#: the shipped targets (dev file, subject), in rank order: the first is the one a new user
#: finds preselected. Chosen by making each dev target's collage from the sample library
#: (default preset, 1024 px, seed 1) and looking at it; README "The sample" has the figures.
TARGETS = (("sklearn__flower.png", "flower"), ("skimage__chelsea.png", "cat"),
           ("skimage__coffee.png", "coffee"))


@dataclass(frozen=True)
class Credit:
    file: str
    source: str
    author: str
    licence: str
    origin: str


def parse_copyright(path: Path) -> list[dict[str, str]]:
    """The stanzas of a Debian machine-readable copyright file that have ``Files``."""
    stanzas: list[dict[str, str]] = []
    current: dict[str, str] = {}
    field = None
    for line in path.read_text(encoding="utf-8", errors="replace").splitlines() + [""]:
        if not line.strip():
            if "Files" in current:
                stanzas.append(current)
            current, field = {}, None
            continue
        match = re.match(r"^([A-Za-z-]+):\s*(.*)$", line)
        if match and not line[0].isspace():
            field = match.group(1)
            current[field] = match.group(2)
        elif field:
            current[field] += "\n" + line.strip()
    return stanzas


def _first(text: str) -> str:
    return next((part.strip() for part in text.splitlines() if part.strip()), "")


def _comment(stanza: dict[str, str]) -> str:
    """The origin a stanza names: its Comment, or the sentence under its License line."""
    if stanza.get("Comment"):
        return " ".join(stanza["Comment"].split())
    lines = stanza.get("License", "").splitlines()[1:]
    return " ".join(" ".join(lines).split())


def endless_sky(name: str, stanzas: list[dict[str, str]]) -> Credit | None:
    path = f"images/land/{name}"
    hits = [s for s in stanzas for pattern in s["Files"].split()
            if pattern.startswith("images/land/") and fnmatch.fnmatchcase(path, pattern)]
    if not hits or any(_first(s["License"]) not in ALLOWED for s in hits):
        return None
    last = hits[-1]
    return Credit("", f"Endless Sky (Debian endless-sky-data), {path}",
                  _first(last["Copyright"]), _first(last["License"]), _comment(last))


def exact(package: str, rel: str, stanzas: list[dict[str, str]]) -> Credit | None:
    hits = [s for s in stanzas for pattern in s["Files"].split()
            if "*" not in pattern and (pattern == rel or pattern.endswith("/" + rel))]
    if not hits or _first(hits[-1]["License"]) not in ALLOWED:
        return None
    last = hits[-1]
    where = next(p for p in last["Files"].split() if p == rel or p.endswith("/" + rel))
    return Credit("", f"{package} (Debian), {where}", _first(last["Copyright"]),
                  _first(last["License"]), _comment(last))


def credit_for(file: str, source: Path, names: dict[str, int],
               cache: dict[str, list[dict[str, str]]]) -> Credit | None:
    prefix, _, rest = file.partition("__")
    rel = rest.replace("__", "/")
    stem = Path(rel).stem
    if prefix in ("skimage", "sklearn"):
        table = SKIMAGE if prefix == "skimage" else SKLEARN
        if stem not in table:
            return None
        author, licence, origin = table[stem]
        project = "scikit-image" if prefix == "skimage" else "scikit-learn"
        return Credit(file, f"{project} {stem}", author, licence, origin)
    package = PACKAGES.get(prefix)
    if package is None:
        return None
    if package not in cache:
        cache[package] = parse_copyright(source / "LICENSES" / f"{package}.copyright")
    stanzas = cache[package]
    if prefix == "endless-sky":
        found = endless_sky(rel, stanzas)
    else:
        if "/" not in rel and names.get(Path(rel).name, 0) > 1:
            return None  # e.g. two mountRushmore.jpg from different folders
        found = exact(package, rel, stanzas)
    if found is None:
        return None
    return Credit(file, found.source, found.author, found.licence, found.origin)


def shrink(path: Path) -> bytes:
    pixels = to_uint8(read_image(path))
    image = Image.fromarray(pixels)
    scale = LONG_SIDE / max(image.size)
    if scale < 1:
        size = (max(1, round(image.width * scale)), max(1, round(image.height * scale)))
        image = image.resize(size, Image.Resampling.LANCZOS)
    return encode_jpeg(np.asarray(image), quality=QUALITY)


def out_name(file: str) -> str:
    """``gcompris__monuments__x.png`` -> ``gcompris-monuments-x.jpg``."""
    return Path(file.replace("__", "-")).with_suffix(".jpg").name


def target_name(rank: int, subject: str) -> str:
    """``1-flower.jpg``: the service offers the targets in rank order (worker/sample)."""
    return f"{rank}-{subject}.jpg"


def write(out: Path, folder: str, files: list[tuple[str, Path]]) -> int:
    """Write each ``(name, source path)`` into ``out/folder`` (emptied first)."""
    target = out / folder
    if target.exists():
        shutil.rmtree(target)
    target.mkdir(parents=True)
    total = 0
    for name, path in files:
        data = shrink(path)
        (target / name).write_bytes(data)
        total += len(data)
    return total


def tsv(rows: list[tuple[str, Credit]]) -> str:
    def clean(text: str) -> str:
        return " ".join(text.replace("\t", " ").split())

    lines = ["file\tsource\tauthor\tlicence\torigin"]
    lines += ["\t".join(clean(v) for v in (path, c.source, c.author, c.licence, c.origin))
              for path, c in rows]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--source", type=Path, default=DEFAULT_SOURCE)
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args(argv)
    library = args.source / "library"
    files = sorted(p.name for p in library.iterdir() if p.is_file())
    names: dict[str, int] = {}
    for file in files:
        base = Path(file.partition("__")[2].replace("__", "/")).name
        names[base] = names.get(base, 0) + 1
    cache: dict[str, list[dict[str, str]]] = {}
    photos: list[tuple[str, Path, Credit]] = []
    left_out = []
    for file in files:
        credit = credit_for(file, args.source, names, cache)
        if credit:
            photos.append((f"photos/{out_name(file)}", library / file, credit))
        else:
            left_out.append(file)
    chosen = dict(TARGETS)
    targets = []
    for file in sorted(p.name for p in (args.source / "targets").iterdir() if p.is_file()):
        credit = credit_for(file, args.source, names, cache)
        if file in chosen:
            if credit is None:
                raise SystemExit(f"target {file}: no allowed licence")
            rank = [f for f, _ in TARGETS].index(file) + 1
            targets.append((f"targets/{target_name(rank, chosen[file])}",
                            args.source / "targets" / file, credit))
        elif credit is not None:
            photos.append((f"photos/{out_name(file)}", args.source / "targets" / file, credit))
    photos.sort()
    targets.sort()
    if len(targets) != len(TARGETS):
        raise SystemExit("a target of TARGETS is missing from the dev set")
    total = write(args.out, "photos", [(name.split("/")[1], path) for name, path, _ in photos])
    total += write(args.out, "targets", [(name.split("/")[1], path) for name, path, _ in targets])
    rows = [(name, credit) for name, _, credit in photos + targets]
    (args.out / "CREDITS.tsv").write_text(tsv(rows), encoding="utf-8")
    print(f"{len(photos)} photos and {len(targets)} targets, {total / 1e6:.1f} MB, in {args.out}"
          f" ({len(left_out)} of {len(files)} dev photos left out)")
    if total > MAX_BYTES:
        print(f"over the budget of {MAX_BYTES / 1e6:.0f} MB", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
