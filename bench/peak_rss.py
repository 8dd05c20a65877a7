"""Wall time and peak memory of one command and all its processes (Linux ``/proc``).

Run on demand, never by the tests::

    python bench/peak_rss.py [--interval 0.2] -- photocollage make TARGET --library STORE \\
        -o OUT.png --size 4096 --seed 1 --no-discernibility

Every ``--interval`` seconds the resident set sizes of the command's process and of all
its descendants (the matching pool's forkserver and workers) are read from
``/proc/PID/status`` and summed; prints the wall time, the peak of that sum and the peak
of the command's own process, in GiB. ``bench_size.py`` reports the same two figures for
its own library; this script measures any ``make`` (any store, any checkout: run it with
``PYTHONPATH`` set to the checkout).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

GIB = 2**30


def _children() -> dict[int, list[int]]:
    """Parent pid -> child pids of every process readable in ``/proc``."""
    tree: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        tree.setdefault(int(fields[1]), []).append(int(entry.name))
    return tree


def _rss(pid: int) -> int:
    """Resident set size of ``pid`` in bytes (0 once it has gone)."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) * 1024
    except OSError:
        pass
    return 0


def _tree_rss(root: int) -> tuple[int, int]:
    """(summed RSS of ``root`` and its descendants, RSS of ``root``)."""
    tree, total, stack = _children(), 0, [root]
    while stack:
        pid = stack.pop()
        total += _rss(pid)
        stack.extend(tree.get(pid, ()))
    return total, _rss(root)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--interval", type=float, default=0.2, help="seconds between samples")
    parser.add_argument("command", nargs=argparse.REMAINDER, help="-- the command to measure")
    args = parser.parse_args(argv)
    command = args.command[1:] if args.command[:1] == ["--"] else args.command
    if not command:
        parser.error("give the command to measure after --")
    start = time.perf_counter()
    process = subprocess.Popen(command, env=os.environ.copy())
    peak_tree = peak_main = 0
    while process.poll() is None:
        tree, main_rss = _tree_rss(process.pid)
        peak_tree, peak_main = max(peak_tree, tree), max(peak_main, main_rss)
        time.sleep(args.interval)
    wall = time.perf_counter() - start
    print(f"wall {wall:.1f} s, peak RSS of all processes {peak_tree / GIB:.2f} GiB, "
          f"of the command's own {peak_main / GIB:.2f} GiB, exit code {process.returncode}")
    return process.returncode


if __name__ == "__main__":
    sys.exit(main())
