"""The ``photocollage`` command line.

Each subcommand is a :class:`Subcommand`: a help line, a function adding its
arguments to its sub-parser and a function running it (``Namespace -> exit code``).
:func:`engine_commands` lists the engine's; :func:`main` runs the commands it is given
(``worker.cli`` adds the service's), so importing a module registers nothing::

    def _make_arguments(parser: argparse.ArgumentParser) -> None:
        parser.add_argument("target", type=Path)

    def _make(args: argparse.Namespace) -> int:
        ...
        return 0

    main(argv, {"make": Subcommand("make a collage", _make_arguments, _make)})

The engine yields events; this module is the only place they become text
(progress bars on stderr, results on stdout).
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path

from worker.engine.index import (
    FileDuplicate,
    FileRejected,
    IndexEvent,
    IndexFinished,
    IndexProgress,
    IndexStarted,
    IndexSummary,
    find_images,
    update_index,
)
from worker.engine.io import DEFAULT_MAX_PIXELS
from worker.engine.store import StoreError

__all__ = ["DEMO_PHOTOS", "Subcommand", "build_parser", "engine_commands", "main"]

#: scikit-image's bundled colour photographs used by ``photocollage demo``.
DEMO_PHOTOS = (
    "astronaut.png",
    "chelsea.png",
    "coffee.png",
    "hubble_deep_field.jpg",
    "ihc.png",
    "motorcycle_left.png",
    "motorcycle_right.png",
    "retina.jpg",
    "rocket.jpg",
)

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_USAGE = 2
EXIT_INTERRUPTED = 130


@dataclass(frozen=True, slots=True)
class Subcommand:
    """One ``photocollage NAME`` command."""

    help: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]


def _version() -> str:
    try:
        return metadata.version("photocollage")
    except metadata.PackageNotFoundError:  # pragma: no cover - running from a bare checkout
        return "unknown"


def build_parser(commands: Mapping[str, Subcommand] | None = None) -> argparse.ArgumentParser:
    """The argument parser of ``commands`` by name, in ``--help`` order (default: the
    engine's, :func:`engine_commands`)."""
    parser = argparse.ArgumentParser(
        prog="photocollage",
        description="Photocollages: a target image rendered as a few large irregular tiles "
        "cut from a photo library.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name, command in (engine_commands() if commands is None else commands).items():
        sub = subparsers.add_parser(name, help=command.help, description=command.help)
        command.add_arguments(sub)
        sub.set_defaults(run=command.run)
    return parser


def main(argv: Sequence[str] | None = None,
         commands: Mapping[str, Subcommand] | None = None) -> int:
    """Run the subcommand ``argv`` names among ``commands`` (default: the engine's);
    returns the exit code."""
    parser = build_parser(commands)
    args = parser.parse_args(argv)
    try:
        return args.run(args)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


# --------------------------------------------------------------------------- index


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        msg = f"expected a positive integer, got {text!r}"
        raise argparse.ArgumentTypeError(msg)
    return value


def _add_index_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--max-pixels", type=_positive_int, default=DEFAULT_MAX_PIXELS,
                        metavar="N",
                        help="reject photos larger than N pixels (default %(default)s)")
    parser.add_argument("--workers", type=_positive_int, default=min(2, os.cpu_count() or 1),
                        metavar="N", help="processes decoding photos (default %(default)s)")
    parser.add_argument("--batch-size", type=_positive_int, default=256, metavar="N",
                        help="photos per committed batch (default %(default)s)")


def _index_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("folder", type=Path, metavar="DIR",
                        help="folder of photos, searched recursively")
    parser.add_argument("--store", type=Path, required=True, metavar="PATH",
                        help="photo store to create or update")
    _add_index_options(parser)


def _progress(events: Iterator[IndexEvent]) -> IndexSummary:
    """Draw a progress bar on stderr (rate, ETA) from the events; return the summary."""
    from tqdm import tqdm

    bar: tqdm | None = None
    summary: IndexSummary | None = None
    try:
        for event in events:
            match event:
                case IndexStarted(to_process=to_process):
                    bar = tqdm(total=to_process, file=sys.stderr, unit="photo",
                               desc="indexing", dynamic_ncols=True, disable=None)
                case IndexProgress(done=done, name=name) if bar is not None:
                    bar.update(done - bar.n)
                    bar.set_postfix_str(name[-40:], refresh=False)
                case FileRejected() | FileDuplicate():
                    pass  # counted and listed at the end, from the summary
                case IndexFinished(summary=done_summary):
                    summary = done_summary
    finally:
        if bar is not None:
            bar.close()
    if summary is None:  # pragma: no cover - update_index always finishes with a summary
        msg = "indexing ended without a summary"
        raise RuntimeError(msg)
    return summary


def _report(summary: IndexSummary, store: Path) -> None:
    if summary.rejected:
        print(f"rejected {len(summary.rejected)} file(s):")
        for name, reason in summary.rejected:
            print(f"  {name}: {reason}")
    rate = summary.described / summary.elapsed if summary.elapsed > 0 else 0.0
    print(
        f"{summary.added} added ({summary.described} decoded, {rate:.0f} photos/s), "
        f"{summary.unchanged} unchanged, {summary.duplicates} duplicate(s), "
        f"{summary.removed} removed, {len(summary.rejected)} rejected "
        f"in {summary.elapsed:.1f} s; {summary.photos} photos in {store}"
    )
    if summary.upgraded:
        print(f"upgraded the store: computed the SIFT features of {summary.upgraded} photo(s) "
              "indexed by an older version")


def _run_index(sources: Mapping[str, Path], store: Path, args: argparse.Namespace) -> int:
    try:
        events = update_index(sources, store, max_pixels=args.max_pixels,
                              workers=args.workers, batch_size=args.batch_size)
        summary = _progress(events)
    except StoreError as exc:
        print(f"photocollage: {exc}", file=sys.stderr)
        return EXIT_FAILED
    _report(summary, store)
    if sources and summary.photos == 0:
        print("photocollage: no photo could be indexed", file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK


def _index(args: argparse.Namespace) -> int:
    folder: Path = args.folder
    if not folder.is_dir():
        print(f"photocollage index: not a folder: {folder}", file=sys.stderr)
        return EXIT_USAGE
    sources = find_images(folder, exclude=[args.store])
    if not sources:
        print(f"no image files in {folder}")
    return _run_index(sources, args.store, args)


# --------------------------------------------------------------------------- demo


def _demo_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--data-dir", type=Path, default=Path("data"), metavar="DIR",
                        help="where the demo photos, store and collage go (default ./data)")
    parser.add_argument("--size", type=_positive_int, default=768,
                        help="long side of the demo collage (default %(default)s)")
    _add_index_options(parser)


def demo_sources() -> dict[str, Path]:
    """scikit-image's bundled colour photos (those of :data:`DEMO_PHOTOS` that are installed)."""
    import skimage.data

    folder = Path(skimage.data.__file__).parent
    return {name: folder / name for name in DEMO_PHOTOS if (folder / name).is_file()}


#: The demo's target; the library is the other sample photos.
DEMO_TARGET = "chelsea.png"


def demo_library(folder: Path) -> dict[str, Path]:
    """Write the demo library into ``folder``: each sample photo but the target, its
    mirror image and five crops (quadrants and centre), as JPEGs; return them by name.

    Nine photos make a poor library; crops and mirrors give the matcher ~50 images
    with real photographic content (no files are written twice).
    """
    import numpy as np

    from worker.engine.io import atomic_write_bytes, encode_jpeg, read_image

    written: dict[str, Path] = {}
    folder.mkdir(parents=True, exist_ok=True)
    for name, path in demo_sources().items():
        if name == DEMO_TARGET:
            continue
        image = read_image(path)
        h, w = image.shape[:2]
        stem = name.rsplit(".", 1)[0]
        variants = {
            "": image,
            "-mirror": image[:, ::-1],
            "-top-left": image[: h * 2 // 3, : w * 2 // 3],
            "-top-right": image[: h * 2 // 3, w // 3 :],
            "-bottom-left": image[h // 3 :, : w * 2 // 3],
            "-bottom-right": image[h // 3 :, w // 3 :],
            "-centre": image[h // 6 : h * 5 // 6, w // 6 : w * 5 // 6],
        }
        for suffix, pixels in variants.items():
            target = folder / f"{stem}{suffix}.jpg"
            if not target.exists():
                atomic_write_bytes(target, encode_jpeg(np.ascontiguousarray(pixels), quality=92))
            written[target.name] = target
    return written


def _demo(args: argparse.Namespace) -> int:
    if not demo_sources():
        print("photocollage demo: scikit-image's sample photos are not installed",
              file=sys.stderr)
        return EXIT_FAILED
    photos = args.data_dir / "demo-photos"
    sources = demo_library(photos)
    store = args.data_dir / "demo-store"
    code = _run_index(sources, store, args)
    if code != EXIT_OK:
        return code
    print(f"demo photo store: {store.resolve()}")
    out = args.data_dir / "demo" / "collage.png"
    target = demo_sources()[DEMO_TARGET]
    code = main(["make", str(target), "--library", str(store), "-o", str(out),
                 "--size", str(args.size), "--workers", str(args.workers)])
    if code == EXIT_OK:
        print(f"demo collage: {out.resolve()} (target: {target})")
    return code


# --------------------------------------------------------------------------- make


def _setting(text: str) -> tuple[str, str]:
    name, sep, value = text.partition("=")
    if not sep or not name:
        msg = f"expected name=value, got {text!r}"
        raise argparse.ArgumentTypeError(msg)
    return name.strip(), value.strip()


def _make_arguments(parser: argparse.ArgumentParser) -> None:
    from worker.engine.params import PRESETS

    parser.add_argument("target", type=Path, metavar="TARGET", help="the image to render")
    parser.add_argument("--library", type=Path, required=True, metavar="DIR_OR_STORE",
                        help="a photo store, or a folder of photos (indexed into "
                        "DIR/.photocollage-store first)")
    parser.add_argument("-o", "--output", type=Path, required=True, metavar="OUT.png")
    parser.add_argument("--preset", choices=list(PRESETS), default="balanced")
    parser.add_argument("--size", type=_positive_int, help="long side in pixels")
    parser.add_argument("--levels", type=_positive_int, help="refinement levels")
    parser.add_argument("--tiles", type=float, help="initial tiles per 640x480")
    parser.add_argument("--set", dest="settings", type=_setting, action="append", default=[],
                        metavar="NAME=VALUE", help="any engine parameter (repeatable)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    parser.add_argument("--workers", type=_positive_int, default=min(2, os.cpu_count() or 1),
                        metavar="N", help="matching processes (default %(default)s)")
    parser.add_argument("--no-discernibility", dest="discernibility", action="store_false",
                        help="skip the discernibility measure (a few seconds after the "
                        "collage is written)")


def _open_library(path: Path, args: argparse.Namespace):
    """The store at ``path``, or ``path/.photocollage-store`` indexed from ``path`` first."""
    from worker.engine.store import Library

    if (path / "manifest.json").is_file():
        return Library.open(path)
    if not path.is_dir():
        msg = f"no photo store or folder at {path}"
        raise StoreError(msg)
    store = path / ".photocollage-store"
    sources = find_images(path, exclude=[store])
    args.max_pixels, args.batch_size = DEFAULT_MAX_PIXELS, 256
    if _run_index(sources, store, args) != EXIT_OK:
        msg = f"could not index {path}"
        raise StoreError(msg)
    return Library.open(store)


def _collage_events(args, target, library, params, runner):
    """Run the pipeline, drawing one progress bar per stage on stderr."""
    from tqdm import tqdm

    from worker.engine.pipeline import iter_events

    bar = None
    try:
        for event in iter_events(target, library, params, rng=args.seed, runner=runner):
            if event.type == "stage":
                if bar is not None:
                    bar.close()
                    bar = None
                level = "" if event.level is None else f" (level {event.level})"
                print(f"{event.stage}{level}", file=sys.stderr)
            elif event.type == "progress":
                if bar is None:
                    bar = tqdm(total=event.total, file=sys.stderr, unit="tile",
                               desc=f"  {event.stage}", dynamic_ncols=True, disable=None)
                bar.total = event.total  # re-match rounds (max_uses) add tiles
                bar.update(event.done - bar.n)
            yield event
    finally:
        if bar is not None:
            bar.close()


def _write_outputs(out: Path, events, args, params):
    """OUT.png plus, in the folder beside it, every pass, the label map and collage.json;
    returns the plan and the pipeline's ``Finished`` event."""
    import numpy as np

    from worker.engine.io import atomic_open, write_png
    from worker.engine.visualise import error_heatmap

    folder = out.with_suffix("")
    folder.mkdir(parents=True, exist_ok=True)
    passes = []
    for event in events:
        if event.type == "pass":
            stem = f"pass{event.level}"
            names = {"collage": f"{stem}.png", "error_map": f"{stem}_error.png"}
            write_png(folder / names["collage"], event.collage)
            write_png(folder / names["error_map"], error_heatmap(event.error_map))
            if event.active_overlay is not None:
                names["active_tiles"] = f"{stem}_active.png"
                write_png(folder / names["active_tiles"], event.active_overlay)
            passes.append({"level": event.level, "tiles": event.n_tiles,
                           "refined": event.n_active, "next_active": event.next_active,
                           "psnr_y": event.metrics["psnr_y"], "files": names})
        elif event.type == "done":
            write_png(out, event.result)
            write_png(folder / "uncorrected.png", event.uncorrected)
            write_png(folder / "labels.png", event.labels.astype(np.uint16))
            for name, array in (("correction", event.correction), ("strength", event.strength)):
                with atomic_open(folder / f"{name}.npy", "wb") as handle:
                    np.save(handle, array.astype(np.float16))
            plan = dict(event.plan)
            plan.update({
                "seed": args.seed,
                "preset": args.preset,
                "target": str(args.target.resolve()),
                "library": str(Path(args.library_root).resolve()),
                "passes": passes,
                "files": {"result": str(out.resolve()), "labels": "labels.png",
                          "correction": "correction.npy", "strength": "strength.npy",
                          "uncorrected": "uncorrected.png"},
            })
            _write_plan(folder, plan)
            return plan, event
    msg = "the pipeline ended without a result"
    raise RuntimeError(msg)


def _write_plan(folder: Path, plan: dict) -> None:
    import json

    from worker.engine.io import atomic_write_bytes

    atomic_write_bytes(folder / "collage.json", json.dumps(plan, indent=1, default=float).encode())


def _measure(plan: dict, finished, library, folder: Path) -> None:
    """Add the discernibility measure to the plan and rewrite collage.json (the collage
    itself is written before: the measure takes a few seconds)."""
    from worker.engine.discernibility import measure_collage, tile_verdicts
    from worker.engine.recognition import MissingFeaturesError

    print("measuring discernibility", file=sys.stderr)
    try:
        measured = measure_collage(plan, finished.labels, finished.correction,
                                   finished.strength, library)
    except MissingFeaturesError as exc:
        print(f"photocollage make: discernibility not measured: {exc}", file=sys.stderr)
        plan["metrics"]["discernibility"] = None
    else:
        plan["metrics"]["discernibility"] = measured.metrics
        plan["timings"]["discernibility"] = measured.seconds["total"]
        for tile, verdict in zip(plan["tiles"], tile_verdicts(measured), strict=True):
            tile["discernible"] = verdict
    _write_plan(folder, plan)


def _make(args: argparse.Namespace) -> int:
    from worker.engine.io import ImageDecodeError, read_image
    from worker.engine.parallel import executor_runner, process_pool
    from worker.engine.params import library_size_problem, make_params

    overrides = dict(args.settings)
    for name, value in (("size", args.size), ("levels", args.levels),
                        ("initial_tiles", args.tiles)):
        if value is not None:
            overrides[name] = value
    try:
        params = make_params(overrides, preset=args.preset)
        target = read_image(args.target)
        library = _open_library(args.library, args)
    except (ValueError, ImageDecodeError, StoreError, OSError) as exc:
        print(f"photocollage make: {exc}", file=sys.stderr)
        return EXIT_USAGE if isinstance(exc, ValueError) else EXIT_FAILED
    problem = library_size_problem(params, target.shape, len(library))
    if problem is not None:
        print(f"photocollage make: {problem}", file=sys.stderr)
        return EXIT_USAGE
    args.library_root = library.root
    pool = process_pool(args.workers, preload=["worker.engine.pipeline"]) if args.workers > 1 \
        else None
    try:
        runner = executor_runner(pool, str(library.root)) if pool else None
        events = _collage_events(args, target, library, params, runner)
        plan, finished = _write_outputs(args.output, events, args, params)
    except ValueError as exc:
        print(f"photocollage make: {exc}", file=sys.stderr)
        return EXIT_FAILED
    finally:
        if pool is not None:
            pool.shutdown(cancel_futures=True)
    if args.discernibility:
        _measure(plan, finished, library, args.output.with_suffix(""))
    m = plan["metrics"]
    print(f"{args.output} ({plan['size'][1]}x{plan['size'][0]}, {len(plan['tiles'])} tiles, "
          f"{m['tiles']['distinct_photos']} distinct photos): PSNR-Y at 2% "
          f"{m['accuracy']['psnr_y']['0.02']:.1f} dB (uncorrected "
          f"{m['uncorrected']['psnr_y']['0.02']:.1f} dB){_discernible_text(m)}; passes and "
          f"plan in {args.output.with_suffix('')}/")
    return EXIT_OK


def _discernible_text(metrics: dict) -> str:
    """``, 84% of the area recognisable (uncorrected 88%)`` or nothing if not measured."""
    measured = metrics.get("discernibility")
    if not measured:
        return ""
    return (f", {measured['corrected']['area_share']:.0%} of the area in tiles whose photo "
            f"can be recognised (uncorrected {measured['uncorrected']['area_share']:.0%})")


# --------------------------------------------------------------------------- render


def _render_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("plan", type=Path, metavar="collage.json",
                        help="the plan written by `photocollage make`")
    parser.add_argument("--size", type=_positive_int, required=True,
                        help="long side of the print in pixels")
    parser.add_argument("-o", "--output", type=Path, required=True, metavar="BIG.png")


def _render(args: argparse.Namespace) -> int:
    import json

    import numpy as np
    from PIL import Image

    from worker.engine.io import atomic_open
    from worker.engine.render import original_photos, render_png
    from worker.engine.store import Library

    try:
        plan = json.loads(args.plan.read_text())
        folder = args.plan.parent
        files = plan["files"]
        labels = np.asarray(Image.open(folder / files["labels"])).astype(np.int32)
        correction = np.load(folder / files["correction"]).astype(np.float32)
        strength = np.load(folder / files["strength"]).astype(np.float32)
        library = Library.open(plan["library"])
    except (OSError, KeyError, ValueError, StoreError) as exc:
        print(f"photocollage render: cannot read the plan {args.plan}: {exc}", file=sys.stderr)
        return EXIT_FAILED
    fallbacks: list[str] = []
    load_photo = original_photos(library, fallbacks=fallbacks)
    with atomic_open(args.output) as out:  # streamed strip by strip: memory stays bounded
        height, width = render_png(out, plan, labels, correction, strength, load_photo,
                                   size=args.size)
    if fallbacks:
        print(f"{len(set(fallbacks))} original(s) missing, their previews were used: "
              + ", ".join(sorted(set(fallbacks))[:10]), file=sys.stderr)
    print(f"{args.output} ({width}x{height})")
    return EXIT_OK


def engine_commands() -> dict[str, Subcommand]:
    """The engine's subcommands by name, in ``--help`` order."""
    return {
        "index": Subcommand("index a folder of photos into a photo store", _index_arguments,
                            _index),
        "demo": Subcommand("build a demo collage from scikit-image's sample photos (the "
                           "`make run` of a fresh checkout)", _demo_arguments, _demo),
        "make": Subcommand("make a collage of TARGET from a photo library", _make_arguments,
                           _make),
        "render": Subcommand("render a saved collage at print size from the original photos",
                             _render_arguments, _render),
    }


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
