"""astw beside its peers, in one process, on the same events; prints a markdown table.

    python benches/compare.py [--copies 3] [--repeat 3]

Events: the sparklers EVT2 sample of ../shared/data (521,252 events, 96 ms) looped in time
(each copy shifted by the recording's span), else a synthetic scene. Each row is the best of
``--repeat`` runs. Rows: the memcpy floor of the event array, astw partition (ticks only, and
with every window's indices), astw count frames at 1 and 2 threads (fixed 1 ms windows, the
same frame count as Tonic, and adaptive), Tonic ``ToFrame(time_window=1000)`` when installed.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

import astw

SPARKLERS = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "real" / "sparklers_evt2.npy"


def looped(copies: int) -> tuple[np.ndarray, int, int, str]:
    if SPARKLERS.is_file():
        base = np.load(SPARKLERS)
        width, height, name = 640, 480, f"sparklers_evt2 x {copies}"
    else:
        base = astw.synthetic.bars(640, 480, speeds=(200, 4000), duration=100_000, noise_rate=5.0).events
        width, height, name = 640, 480, f"synthetic bars x {copies}"
    span = int(base["t"][-1] - base["t"][0]) + 1
    parts = []
    for copy in range(copies):
        part = base.copy()
        part["t"] += copy * span
        parts.append(part)
    return np.concatenate(parts), width, height, name


def best(run: Callable[[], Any], repeat: int) -> tuple[float, Any]:
    times, result = [], None
    for _ in range(repeat):
        start = time.perf_counter()
        result = run()
        times.append(time.perf_counter() - start)
    return min(times), result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--copies", type=int, default=3)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    events, width, height, name = looped(args.copies)
    n = len(events)
    adaptive = astw.Config(width=width, height=height)
    fixed = astw.Config.fixed(width, height, 1_000)
    rows: list[tuple[str, float, str]] = []

    def add(label: str, run: Callable[[], Any], note: Callable[[Any], str] = lambda _: "") -> None:
        seconds, result = best(run, args.repeat)
        rows.append((label, seconds, note(result)))

    add("memcpy of the event array (floor)", lambda: events.copy())
    add(
        "astw partition, ticks only",
        lambda: sum(1 for _ in astw.partition(events, adaptive)),
        lambda k: f"{k} windows",
    )
    add(
        "astw partition + indices",
        lambda: sum(len(w.indices) for w in astw.partition(events, adaptive)),
        lambda s: f"{s:,} selected",
    )
    for threads in (1, 2):
        add(
            f"astw count frames, fixed 1 ms, {threads} thread(s)",
            lambda threads=threads: astw.frames(events, fixed, "count", threads=threads)[1].shape[0],
            lambda k: f"{k} frames",
        )
    for threads in (1, 2):
        add(
            f"astw count frames, adaptive, {threads} thread(s)",
            lambda threads=threads: astw.frames(events, adaptive, "count", threads=threads)[1].shape[0],
            lambda k: f"{k} frames",
        )
    try:
        import tonic.transforms as transforms
    except ImportError:
        print("(Tonic is not installed: pip install tonic for its rows)")
    else:
        for window in (1_000, 10_000):
            to_frame = transforms.ToFrame(sensor_size=(width, height, 2), time_window=window)
            add(
                f"Tonic ToFrame(time_window={window})",
                lambda f=to_frame: f(events).shape[0],
                lambda k: f"{k} frames",
            )

    print(
        f"\n{name}: {n:,} events; {platform.processor() or platform.machine()}, "
        f"{os.cpu_count()} cores, Python {platform.python_version()}, "
        f"numpy {np.__version__}\n"
    )
    print("| what | time (ms) | ns / event | note |")
    print("|---|---:|---:|---|")
    for label, seconds, note in rows:
        print(f"| {label} | {seconds * 1e3:.1f} | {seconds * 1e9 / n:.1f} | {note} |")


if __name__ == "__main__":
    main()
