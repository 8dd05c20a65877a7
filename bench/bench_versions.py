"""Speed of two checkouts of the engine, interleaved in one run: the same target, store and seed.

Timings on a shared machine drift by tens of percent within minutes, so a change is
measured against the code before it run by run: each round runs the pipeline of BEFORE,
then of AFTER (a fresh process each, ``PYTHONPATH`` pointing at the checkout), with 1 and
with 2 processes; after a warm-up of each, the medians (min, max) of the wall time, the
CPU time of all processes (less sensitive to other load than the wall time), the time to
the first pass and the stage timings, with the ratios AFTER / BEFORE. Every run's
placements (photo, size, translation and area of every tile), labels and uncorrected
collage are hashed: the report says whether the two versions place the same photos at
the same places, and gives PSNR-Y at the 2% blur of both.

Usage::

    python bench/bench_versions.py BEFORE_DIR [--after DIR] --store STORE
        [--target PNG] [--size 1024] [--preset balanced] [--workers 1 2] [--rounds 5]
        [--json] [--out DIR]

``BEFORE_DIR`` is a checkout of the older code (e.g. a ``git worktree`` of the base
commit); AFTER defaults to this checkout. Both run in this interpreter's environment.
Writes ``versions_speed.md`` and ``versions_speed.json`` to ``--out`` (default
``bench/report``).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
STAGES = ("features", "tiling", "matching", "compositing", "metrics", "postprocess")


def _one(args: argparse.Namespace) -> None:
    """Child mode: one pipeline run of the engine on ``sys.path``, one JSON line out."""
    import numpy as np

    from worker.engine import pipeline
    from worker.engine.io import read_image
    from worker.engine.params import make_params
    from worker.engine.store import Library

    target = read_image(args.target)
    library = Library.open(args.store)
    params = make_params({"size": args.size}, preset=args.preset)
    pool = runner = None
    if args.one > 1:
        from worker.engine.parallel import process_pool

        try:
            from worker.engine.parallel import executor_runner
        except ImportError:  # a checkout from before the runners moved to parallel.py
            executor_runner = pipeline.executor_runner
        pool = process_pool(args.one, preload=["worker.engine.pipeline"])
        runner = executor_runner(pool, str(library.root))
    cpu, start = time.process_time(), time.perf_counter()  # this process, all threads
    first = finished = None
    for event in pipeline.iter_events(target, library, params, rng=args.seed, runner=runner):
        if isinstance(event, pipeline.PassDone) and first is None:
            first = time.perf_counter() - start
        if isinstance(event, pipeline.Finished):
            finished = event
    wall = time.perf_counter() - start
    cpu = time.process_time() - cpu
    if pool is not None:
        pool.shutdown()
    tiles = [(t["photo"]["sha256"], t["size"], t["translation"], t["level"], t["area"])
             for t in finished.plan["tiles"]]
    metrics = finished.plan["metrics"]
    print(json.dumps({
        "wall_s": wall, "first_pass_s": first,
        "cpu_main_s": cpu,
        "stages_s": finished.plan["timings"],
        "placements": hashlib.sha256(json.dumps(tiles).encode()).hexdigest()[:16],
        "labels": hashlib.sha256(finished.labels.tobytes()).hexdigest()[:16],
        "uncorrected": hashlib.sha256(
            np.round(finished.uncorrected, 5).tobytes()).hexdigest()[:16],
        "tiles": len(tiles),
        "psnr_y_2pct": metrics["accuracy"]["psnr_y"]["0.02"],
        "psnr_y_2pct_uncorrected": metrics["uncorrected"]["psnr_y"]["0.02"],
    }))


def _run(checkout: Path, args: argparse.Namespace, workers: int) -> dict[str, Any]:
    command = [sys.executable, str(Path(__file__).resolve()), "--one", str(workers),
               "--store", str(args.store), "--target", str(args.target), "--size",
               str(args.size), "--preset", args.preset, "--seed", str(args.seed), "unused"]
    env = dict(os.environ, PYTHONPATH=str(checkout))
    done = subprocess.run(command, env=env, capture_output=True, text=True, check=False,
                          cwd=str(checkout))
    if done.returncode != 0:
        msg = f"{checkout}: the run failed:\n{done.stderr[-2000:]}"
        raise RuntimeError(msg)
    return json.loads(done.stdout.strip().splitlines()[-1])


def _median(runs: list[dict[str, Any]], key: str, stage: str | None = None) -> dict[str, float]:
    values = [r["stages_s"].get(stage, 0.0) if stage else r[key] for r in runs]
    return {"median": statistics.median(values), "min": min(values), "max": max(values)}


def _markdown(report: dict[str, Any]) -> str:
    lines = [
        "# Two versions of the engine, interleaved", "",
        f"before `{report['before']}`, after `{report['after']}`; target "
        f"`{Path(report['target']).name}`, {report['size']} px, `{report['preset']}`, seed "
        f"{report['seed']}; {report['rounds']} rounds after a warm-up; load average "
        f"{report['load_before']} -> {report['load_after']}.", "",
        "| processes | measure | before (min-max) | after (min-max) | after / before |",
        "|---|---|---|---|---|",
    ]
    for workers, item in report["results"].items():
        for name, pair in item["measures"].items():
            b, a = pair["before"], pair["after"]
            ratio = a["median"] / b["median"] if b["median"] else float("nan")
            lines.append(f"| {workers} | {name} | {b['median']:.2f} s ({b['min']:.2f}-"
                         f"{b['max']:.2f}) | {a['median']:.2f} s ({a['min']:.2f}-"
                         f"{a['max']:.2f}) | {ratio:.2f} |")
    lines.append("")
    for workers, item in report["results"].items():
        lines.append(f"- {workers} process(es): same placements in every run: "
                     f"{item['same_placements']}; same uncorrected collage: "
                     f"{item['same_collage']}; PSNR-Y at 2% before {item['psnr_before']:.3f} "
                     f"dB, after {item['psnr_after']:.3f} dB (uncorrected "
                     f"{item['psnr_unc_before']:.3f} -> {item['psnr_unc_after']:.3f} dB)")
    return "\n".join(lines) + "\n"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("before", type=Path, help="checkout of the older code")
    parser.add_argument("--after", type=Path, default=HERE.parent,
                        help="checkout of the newer code (default: this one)")
    parser.add_argument("--store", type=Path, required=True, help="an indexed photo store")
    parser.add_argument("--target", type=Path,
                        default=HERE.parent.parent / "shared" / "data" / "dev" / "targets"
                        / "skimage__astronaut.png")
    parser.add_argument("--size", type=int, default=1024)
    parser.add_argument("--preset", default="balanced")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--json", action="store_true", help="print all numbers as JSON")
    parser.add_argument("--out", type=Path, default=HERE / "report")
    parser.add_argument("--one", type=int, default=0, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.one:
        _one(args)
        return 0
    versions = {"before": args.before.resolve(), "after": args.after.resolve()}
    report: dict[str, Any] = {
        "before": str(versions["before"]), "after": str(versions["after"]),
        "target": str(args.target), "size": args.size, "preset": args.preset,
        "seed": args.seed, "rounds": args.rounds,
        "load_before": round(os.getloadavg()[0], 1), "results": {},
    }
    runs: dict[int, dict[str, list[dict[str, Any]]]] = {
        w: {"before": [], "after": []} for w in args.workers}
    for round_ in range(args.rounds + 1):  # round 0 is the warm-up
        for workers in args.workers:
            for name, checkout in versions.items():
                result = _run(checkout, args, workers)
                print(f"round {round_} {workers} proc. {name}: {result['wall_s']:.2f} s",
                      file=sys.stderr)
                if round_:
                    runs[workers][name].append(result)
    report["load_after"] = round(os.getloadavg()[0], 1)
    for workers, pair in runs.items():
        measures = {key: {n: _median(pair[n], key) for n in pair}
                    for key in ("wall_s", "cpu_main_s", "first_pass_s")}
        measures.update({f"stage {s}": {n: _median(pair[n], "", s) for n in pair}
                         for s in STAGES})
        everything = pair["before"] + pair["after"]
        report["results"][workers] = {
            "measures": measures,
            "same_placements": len({r["placements"] for r in everything}) == 1,
            "same_collage": len({r["uncorrected"] for r in everything}) == 1,
            "psnr_before": pair["before"][0]["psnr_y_2pct"],
            "psnr_after": pair["after"][0]["psnr_y_2pct"],
            "psnr_unc_before": pair["before"][0]["psnr_y_2pct_uncorrected"],
            "psnr_unc_after": pair["after"][0]["psnr_y_2pct_uncorrected"],
            "runs": pair,
        }
    markdown = _markdown(report)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "versions_speed.md").write_text(markdown)
    (args.out / "versions_speed.json").write_text(json.dumps(report, indent=1))
    print(json.dumps(report, indent=1) if args.json else markdown)
    return 0


if __name__ == "__main__":
    sys.exit(main())
