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


def box_sum(grid: np.ndarray, r: int) -> np.ndarray:
    """Sums over the clipped (2r+1)^2 neighbourhood: zero padding, then a 2-D cumulative sum."""
    # One leading zero row and column, so table[u, v] sums grid rows < u - r and columns < v - r.
    padded = np.pad(grid, ((r + 1, r), (r + 1, r)))
    table = padded.cumsum(0).cumsum(1)
    n = 2 * r + 1
    return table[n:, n:] - table[:-n, n:] - table[n:, :-n] + table[:-n, :-n]


def numpy_astw(events: np.ndarray, config: astw.Config) -> list[tuple[int, np.ndarray, np.ndarray]]:
    """SPEC.md section 3 as a careful NumPy user would vectorize it: per tick, bincount the
    reference counts, box-sum them, EMA, window grid, then select the candidates of the longest
    lookback with a mask. Returns (t_end, lookback, indices) per window."""
    x, y, t = events["x"].astype(np.int64), events["y"].astype(np.int64), events["t"]
    s, r = config.patch_size, (config.kernel - 1) // 2
    gy, gx = config.grid
    patch = (y // s) * gx + x // s
    area = np.outer(
        np.minimum(s, config.height - np.arange(gy) * s), np.minimum(s, config.width - np.arange(gx) * s)
    )
    neighbourhood_area = box_sum(area, r)
    t_start = int(t[0])
    t_prev, t_end, k = t_start, t_start + config.dt_min, 0
    smoothed = np.zeros((gy, gx))
    windows = []
    while True:
        reference = min(config.t_ref, t_end - t_start)
        lo, hi = np.searchsorted(t, [t_end - reference, t_end])
        counts = np.bincount(patch[lo:hi], minlength=gy * gx).reshape(gy, gx)
        instant = box_sum(counts, r).astype(np.float64) / (reference * neighbourhood_area).astype(np.float64)
        smoothed = instant if k == 0 else config.alpha * instant + (1.0 - config.alpha) * smoothed
        with np.errstate(divide="ignore"):
            window = np.floor(np.minimum(np.maximum(config.gamma / smoothed, config.dt_min), config.dt_max))
        steps = np.where(smoothed * config.dt_max <= config.gamma, config.dt_max, window).astype(np.int64)
        lookback = np.maximum(steps, t_end - t_prev)
        start = np.searchsorted(t, t_end - lookback.max())
        candidates = np.arange(start, hi)
        selected = candidates[t[candidates] >= t_end - lookback.ravel()[patch[candidates]]]
        windows.append((t_end, lookback, selected))
        if t_end > t[-1]:
            return windows
        t_prev, t_end, k = t_end, t_end + int(steps.min()), k + 1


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
    # The NumPy version must equal astw before it is timed.
    one = events[: len(events) // args.copies]
    reference = numpy_astw(one, adaptive)
    engine = list(astw.partition(one, adaptive))
    assert len(reference) == len(engine)
    for (t_end, lookback, indices), window in zip(reference, engine):
        assert t_end == window.t_end and np.array_equal(lookback, window.lookback)
        assert np.array_equal(indices, window.indices)
    numpy_seconds, _ = best(lambda: numpy_astw(one, adaptive), 1)
    astw_seconds, _ = best(lambda: sum(len(w.indices) for w in astw.partition(one, adaptive)), args.repeat)
    rows.append(
        ("NumPy ASTW (vectorized, equal to astw), one copy", numpy_seconds * args.copies, "scaled x copies")
    )
    rows.append(("astw partition + indices, same copy", astw_seconds * args.copies, "scaled x copies"))
    short = one[:20_000]
    from astw._reference import reference_windows

    oracle_seconds, _ = best(
        lambda: reference_windows(short["x"], short["y"], short["t"], short["p"], adaptive), 1
    )
    rows.append(
        ("pure-Python oracle, first 20,000 events", oracle_seconds * n / len(short), "scaled per event")
    )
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
    raw = SPARKLERS.with_suffix(".raw")
    if raw.is_file():
        add(
            f"astw decode EVT2 ({raw.name}) x {args.copies}",
            lambda: [astw.read(raw) for _ in range(args.copies)],
        )
        try:
            import expelliarmus
        except ImportError:
            print("(expelliarmus is not installed: pip install expelliarmus for its row)")
        else:
            wizard = expelliarmus.Wizard(encoding="evt2")
            add(
                f"expelliarmus decode EVT2 x {args.copies}",
                lambda: [wizard.read(str(raw)) for _ in range(args.copies)],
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
