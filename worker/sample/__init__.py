"""The sample shipped with Photocollage: the photos of the "Sample photos" library that a
fresh install creates, and the targets offered with it.

``photos/`` and ``targets/`` are JPEGs (long side at most 800 px) that are public domain,
CC0 or CC-BY; ``CREDITS.tsv`` names each file's source, author and licence (a collage made
from the CC-BY ones owes their authors a credit if published). ``bench/make_sample.py``
regenerates all three from the dev photo set and documents the selection rule.
Targets are named ``<rank>-<subject>.jpg``: the first is the one a new user is offered first.
"""

from __future__ import annotations

import csv
from importlib import resources
from importlib.resources.abc import Traversable

#: licences a shipped file may have (CREDITS.tsv's ``licence`` column)
ALLOWED_LICENCES = frozenset({"public-domain", "CC0-1.0", "CC-BY-1.0", "CC-BY-2.0",
                              "CC-BY-3.0", "CC-BY-4.0"})

#: what a sample target is called in the service ("Sample: cat"); the web page offers these
#: first while the user has no target of their own
TARGET_PREFIX = "Sample: "


def _files(folder: str) -> list[Traversable]:
    root = resources.files(__name__) / folder
    if not root.is_dir():
        return []
    return sorted((entry for entry in root.iterdir()
                   if entry.is_file() and entry.name.lower().endswith(".jpg")),
                  key=lambda entry: entry.name)


def photos() -> list[Traversable]:
    """The sample library's photos, by name."""
    return _files("photos")


def targets() -> list[Traversable]:
    """The sample targets, in rank order (the first is the default)."""
    return sorted(_files("targets"), key=lambda entry: (_rank(entry.name), entry.name))


def _rank(name: str) -> int:
    head = name.partition("-")[0]
    return int(head) if head.isdigit() else 1_000_000


def target_name(entry: Traversable) -> str:
    """``1-cat.jpg`` -> ``Sample: cat``."""
    stem = entry.name.rsplit(".", 1)[0]
    head, sep, rest = stem.partition("-")
    subject = rest if sep and head.isdigit() else stem
    return TARGET_PREFIX + subject.replace("-", " ").replace("_", " ")


def credits() -> dict[str, dict[str, str]]:
    """CREDITS.tsv by file (``photos/x.jpg``, ``targets/1-cat.jpg``): source, author,
    licence, origin."""
    text = (resources.files(__name__) / "CREDITS.tsv").read_text(encoding="utf-8")
    rows = csv.DictReader(text.splitlines(), delimiter="\t", quoting=csv.QUOTE_NONE)
    return {row["file"]: row for row in rows}
