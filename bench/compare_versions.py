"""Two versions of the engine side by side: the same targets, presets and seed.

Each version's collages are made beforehand with ``photocollage make TARGET --library
STORE -o DIR/PRESET/NAME.png --preset PRESET --seed 1`` (from that version's checkout);
this script reads their ``collage.json`` files and writes, for the presets found in both:

- ``versions.md``: per target, accuracy at a distance (PSNR of Y after the 2% blur,
  corrected and uncorrected), the discernible area share (corrected, uncorrected, level 0),
  the detail kept by the correction (area-weighted detail retention, computed here from
  each version's result, ``uncorrected.png`` and ``labels.png``, so that versions made
  before the measure existed are compared by it too), the area-weighted median tile and
  the time, before -> after, with the means;
- ``versions_PRESET.png``: a contact sheet, each target's collage of the first version
  beside the second's at 512 px, to look at unblurred.

Usage::

    python bench/compare_versions.py BEFORE_DIR AFTER_DIR --out bench/report
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image, ImageDraw

SHEET_SIDE = 512


def _median_tile(tiles: list[dict[str, Any]]) -> float:
    """Area of the tile holding the median pixel (area-weighted median)."""
    areas = sorted(t["area"] for t in tiles)
    total, running = sum(areas), 0
    for area in areas:
        running += area
        if running >= total / 2:
            return float(area)
    return float(areas[-1]) if areas else 0.0


def _detail_kept(folder: Path) -> float:
    """Area-weighted detail retention of the collage in ``folder`` (its result PNG beside)."""
    from worker.engine.metrics import detail_retention

    def rgb(path: Path) -> np.ndarray:
        return np.asarray(Image.open(path).convert("RGB"), np.float32) / 255.0

    labels = np.asarray(Image.open(folder / "labels.png")).astype(np.int64)
    retention = detail_retention(rgb(folder.with_suffix(".png")), rgb(folder / "uncorrected.png"),
                                 labels)
    areas = np.bincount(labels.ravel(), minlength=retention.size).astype(np.float64)
    kept = np.isfinite(retention)
    return float(np.sum(np.minimum(retention[kept], 1.0) * areas[kept]) / areas[kept].sum())


def _row(plan: dict[str, Any], folder: Path) -> dict[str, float]:
    metrics = plan["metrics"]
    found = metrics.get("discernibility") or {}
    corrected, uncorrected = found.get("corrected", {}), found.get("uncorrected", {})
    return {
        "psnr": metrics["accuracy"]["psnr_y"]["0.02"],
        "psnr_unc": metrics["uncorrected"]["psnr_y"]["0.02"],
        "area": corrected.get("area_share", float("nan")),
        "area_unc": uncorrected.get("area_share", float("nan")),
        "level0": corrected.get("levels", {}).get("0", {}).get("area_share", float("nan")),
        "kept": _detail_kept(folder),
        "median_tile": _median_tile(plan["tiles"]),
        "seconds": sum(v for k, v in plan["timings"].items() if k != "discernibility"),
    }


def load(root: Path, preset: str) -> dict[str, tuple[dict[str, float], Path]]:
    """``name -> (numbers, collage PNG)`` of the collages of one version and preset."""
    out = {}
    for plan_path in sorted((root / preset).glob("*/collage.json")):
        name = plan_path.parent.name.split("__")[-1]
        out[name] = (_row(json.loads(plan_path.read_text()), plan_path.parent),
                     plan_path.parent.with_suffix(".png"))
    return out


def table(before: dict, after: dict) -> list[str]:
    names = [n for n in before if n in after]
    lines = ["| target | PSNR-Y 2% corrected | uncorrected | discernible area | uncorrected "
             "| level 0 | detail kept | median tile px | time s |",
             "|---|---|---|---|---|---|---|---|---|"]
    rows = [(n, before[n][0], after[n][0]) for n in names]
    if rows:
        mean = {k: statistics.fmean(r[1][k] for r in rows) for k in rows[0][1]}
        mean_after = {k: statistics.fmean(r[2][k] for r in rows) for k in rows[0][2]}
        rows.append((f"**mean of {len(names)}**", mean, mean_after))
    for name, b, a in rows:
        lines.append(
            f"| {name} | {b['psnr']:.2f} -> {a['psnr']:.2f} | {b['psnr_unc']:.2f} -> "
            f"{a['psnr_unc']:.2f} | {b['area']:.0%} -> {a['area']:.0%} | {b['area_unc']:.0%} -> "
            f"{a['area_unc']:.0%} | {b['level0']:.0%} -> {a['level0']:.0%} | "
            f"{b['kept']:.0%} -> {a['kept']:.0%} | "
            f"{b['median_tile']:.0f} -> {a['median_tile']:.0f} | {b['seconds']:.1f} -> "
            f"{a['seconds']:.1f} |")
    return lines


def _thumb(path: Path) -> Image.Image:
    image = Image.open(path).convert("RGB")
    image.thumbnail((SHEET_SIDE, SHEET_SIDE), Image.Resampling.LANCZOS)
    return image


def contact_sheet(before: dict, after: dict, labels: tuple[str, str]) -> Image.Image:
    """Rows of (before, after) collages, labelled with the target and the two figures."""
    names = [n for n in before if n in after]
    pad = 16
    rows = [[_thumb(version[name][1]) for version in (before, after)] for name in names]
    heights = [max(image.height for image in row) + pad for row in rows]
    sheet = Image.new("RGB", (2 * SHEET_SIDE, sum(heights)), "white")
    draw = ImageDraw.Draw(sheet)
    top = 0
    for name, row, height in zip(names, rows, heights, strict=True):
        for j, (version, label, image) in enumerate(zip((before, after), labels, row,
                                                        strict=True)):
            numbers = version[name][0]
            sheet.paste(image, (j * SHEET_SIDE, top + pad))
            draw.text((j * SHEET_SIDE + 4, top + 2),
                      f"{name} {label}: {numbers['psnr']:.1f} dB, "
                      f"{numbers['area']:.0%} recognisable", fill=(0, 0, 0))
        top += height
    return sheet


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("before", type=Path)
    parser.add_argument("after", type=Path)
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "report")
    parser.add_argument("--labels", nargs=2, default=("before", "after"))
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    report = [f"# {args.labels[0]} -> {args.labels[1]}", ""]
    for preset in ("discernible", "balanced", "accurate"):
        before, after = load(args.before, preset), load(args.after, preset)
        if not (before and after):
            continue
        report += [f"## {preset}", "", *table(before, after), ""]
        sheet = contact_sheet(before, after, tuple(args.labels))
        sheet.save(args.out / f"versions_{preset}.png")
        report.append(f"![{preset}](versions_{preset}.png)")
        report.append("")
    (args.out / "versions.md").write_text("\n".join(report))
    print("\n".join(report))


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
