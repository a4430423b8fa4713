"""astw beside its peers, in one process, on the same events; prints markdown tables and
writes a plot.

    OPENBLAS_NUM_THREADS=1 python benches/compare.py [--copies 3] [--repeat 3] [--plot docs/compare.png]

Events: the sparklers EVT2 sample of ../shared/data (521,252 events, 96 ms) looped in time
(each copy shifted by the recording's span), else a synthetic scene. Each row is the best of
``--repeat`` runs, with the minor page faults of that run. Rows: the memcpy floor of the event
array; a vectorized NumPy ASTW (checked equal to astw first) and the pure-Python oracle; astw
partition (ticks only, and with every window's indices); astw count frames at 1 and 2 threads
(fixed 1 ms windows, the frame count of Tonic's ``ToFrame(time_window=1000)``, and adaptive);
Tonic ``ToFrame`` at 1 and 10 ms; decoding against expelliarmus; stacked histograms against
evlib's. Then scaling (four stream lengths, four grid sizes, with slopes), the latency of
each push of 1 ms chunks as a live camera delivers them, and the peak RSS of streaming 10 s and
60 s of the looped recording through a ``Partitioner``, each in a fresh process.
(OPENBLAS_NUM_THREADS=1: OpenBLAS' idle threads otherwise spin on the second core.)
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import subprocess
import sys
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


def best(run: Callable[[], Any], repeat: int) -> tuple[float, Any, int]:
    """Best time of ``repeat`` runs, the last result, and the page faults of the best run."""
    times, result = [], None
    for _ in range(repeat):
        faults = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
        start = time.perf_counter()
        result = run()
        times.append(
            (time.perf_counter() - start, resource.getrusage(resource.RUSAGE_SELF).ru_minflt - faults)
        )
    seconds, faults = min(times)
    return seconds, result, faults


def stream_rss(seconds: float) -> None:
    """Child process: pushes ``seconds`` of the looped recording through a Partitioner in 64k
    chunks, as a live camera would, and prints its peak RSS in MiB."""
    base, width, height, _ = looped(1)
    span = int(base["t"][-1] - base["t"][0]) + 1
    partitioner = astw.Partitioner(astw.Config(width=width, height=height))
    copies = int(seconds * 1e6 / span) + 1
    for copy in range(copies):
        chunk = base.copy()
        chunk["t"] += copy * span
        for part in np.array_split(chunk, 8):
            for window in partitioner.push(part):
                len(window)
    partitioner.flush()
    print(peak_rss_mib())


def peak_rss_mib() -> float:
    """This process's peak RSS. On Linux from VmHWM: `ru_maxrss` survives `exec`, so a child
    started from a large parent would report at least the parent's size at the fork."""
    try:
        with open("/proc/self/status") as status:
            for line in status:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def slope(xs: list[float], ys: list[float]) -> tuple[float, float]:
    """Least-squares line ys = a * xs + b."""
    a, b = np.polyfit(np.asarray(xs, dtype=float), np.asarray(ys, dtype=float), 1)
    return float(a), float(b)


def plot(rows: list[tuple[str, float, str, int]], n: int, title: str, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = [label for label, *_ in rows]
    values = [seconds * 1e9 / n for _, seconds, *_ in rows]
    colours = ["#2a7ab9" if label.startswith("astw") else "#999999" for label in labels]
    figure, axes = plt.subplots(figsize=(9, 0.32 * len(rows) + 1.2))
    axes.barh(range(len(rows)), values, color=colours)
    axes.set_yticks(range(len(rows)), labels, fontsize=8)
    axes.invert_yaxis()
    axes.set_xscale("log")
    axes.set_xlabel("ns per event (log scale; astw in blue)")
    axes.set_title(title.replace("; ", "\n"), fontsize=8)
    for i, value in enumerate(values):
        axes.text(value, i, f" {value:.1f}", va="center", fontsize=7)
    figure.tight_layout()
    figure.savefig(path, dpi=120)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--copies", type=int, default=3)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument(
        "--plot", type=Path, default=Path(__file__).resolve().parents[1] / "docs" / "compare.png"
    )
    parser.add_argument("--no-rss", action="store_true", help="skip the (minute-long) streaming RSS runs")
    parser.add_argument("--rss-child", type=float, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.rss_child is not None:
        stream_rss(args.rss_child)
        return
    events, width, height, name = looped(args.copies)
    n = len(events)
    adaptive = astw.Config(width=width, height=height)
    fixed = astw.Config.fixed(width, height, 1_000)
    rows: list[tuple[str, float, str, int]] = []

    def add(label: str, run: Callable[[], Any], note: Callable[[Any], str] = lambda _: "") -> None:
        seconds, result, faults = best(run, args.repeat)
        rows.append((label, seconds, note(result), faults))

    # The floor copies the array's bytes: `events.copy()` of the structured dtype goes through
    # NumPy's per-field transfer loop, 7x slower than the memcpy it stands for.
    event_bytes = events.view(np.uint8)
    add("memcpy of the event array's bytes into new memory", lambda: event_bytes.copy())
    warm = np.empty_like(event_bytes)
    warm.fill(0)
    reuse = "memcpy of the event array's bytes into a reused buffer (floor)"
    add(reuse, lambda: np.copyto(warm, event_bytes))
    # The NumPy version must equal astw before it is timed.
    one = events[: len(events) // args.copies]
    reference = numpy_astw(one, adaptive)
    engine = list(astw.partition(one, adaptive))
    assert len(reference) == len(engine)
    for (t_end, lookback, indices), window in zip(reference, engine):
        assert t_end == window.t_end and np.array_equal(lookback, window.lookback)
        assert np.array_equal(indices, window.indices)
    numpy_seconds, _, numpy_faults = best(lambda: numpy_astw(one, adaptive), 1)
    astw_seconds, _, astw_faults = best(
        lambda: sum(len(w.indices) for w in astw.partition(one, adaptive)), args.repeat
    )
    rows.append(
        (
            "NumPy ASTW (vectorized, equal to astw), one copy",
            numpy_seconds * args.copies,
            f"scaled x copies; astw is {numpy_seconds / astw_seconds:.1f}x faster",
            numpy_faults,
        )
    )
    rows.append(
        ("astw partition + indices, same copy", astw_seconds * args.copies, "scaled x copies", astw_faults)
    )
    short = one[:20_000]
    from astw._reference import reference_windows

    oracle_seconds, _, oracle_faults = best(
        lambda: reference_windows(short["x"], short["y"], short["t"], short["p"], adaptive), 1
    )
    rows.append(
        (
            "pure-Python oracle, first 20,000 events",
            oracle_seconds * n / len(short),
            "scaled per event",
            oracle_faults,
        )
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
    # The floor of any dense count frames: allocating the float32 output and touching each
    # page once (the kernel zeroes it), with no event read at all.
    shape = (len(astw.frames(events, fixed, "binary", threads=1)[0]), 2, height, width)
    add(
        "output floor: np.zeros of the fixed 1 ms count frames, each page touched",
        lambda: np.zeros(shape, np.float32).reshape(-1)[::1024].fill(1.0),
        lambda _: f"{np.prod(shape) * 4 / 1e6:.0f} MB",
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
        import evlib.representations as evlib_representations
        import polars as pl
    except ImportError:
        print("(evlib is not installed: pip install evlib for its row)")
    else:
        table = pl.DataFrame(
            {
                "t": pl.Series(events["t"].astype(np.int64)).cast(pl.Duration("us")),
                "x": events["x"].astype(np.int16),
                "y": events["y"].astype(np.int16),
                "polarity": events["p"].astype(np.int8),
            }
        )
        add(
            "evlib create_stacked_histogram, 50 ms x 10 bins (sparse table out)",
            lambda: evlib_representations.create_stacked_histogram(
                table, height, width, bins=10, window_duration_ms=50.0
            ),
            lambda out: f"{len(out):,} nonzero cells",
        )
    rvt = astw.Config.fixed(width, height, 50_000)
    add(
        "astw stacked_histogram, fixed 50 ms x 10 bins, uint8 (new frames)",
        lambda: astw.frames(events, rvt, "stacked_histogram", dtype="uint8")[1].shape[0],
        lambda k: f"{k} frames",
    )
    reused_rvt = np.zeros_like(astw.frames(events, rvt, "stacked_histogram", dtype="uint8")[1])
    add(
        "astw stacked_histogram, fixed 50 ms x 10 bins, uint8 into a reused out=",
        lambda: astw.frames(events, rvt, "stacked_histogram", out=reused_rvt)[1].shape[0],
        lambda k: f"{k} frames",
    )
    reused_counts = np.zeros_like(astw.frames(events, fixed, "count", dtype="int16")[1])
    for threads in (1, 2):
        add(
            f"astw count frames, fixed 1 ms, int16 into a reused out=, {threads} thread(s)",
            lambda threads=threads: astw.frames(events, fixed, "count", threads=threads, out=reused_counts)[
                1
            ].shape[0],
            lambda k: f"{k} frames",
        )
    add(
        "astw stacked_histogram, fixed 50 ms x 10 bins (dense frames out)",
        lambda: astw.frames(events, astw.Config.fixed(width, height, 50_000), "stacked_histogram")[1].shape[
            0
        ],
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

    machine = (
        f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"Python {platform.python_version()}, numpy {np.__version__}"
    )
    print(f"\n{name}: {n:,} events; {machine}\n")
    print("| what | time (ms) | ns / event | page faults | note |")
    print("|---|---:|---:|---:|---|")
    for label, seconds, note, faults in rows:
        print(f"| {label} | {seconds * 1e3:.1f} | {seconds * 1e9 / n:.1f} | {faults:,} | {note} |")
    if args.plot:
        args.plot.parent.mkdir(parents=True, exist_ok=True)
        plot(rows, n, f"{name}, {n:,} events; {machine}", args.plot)
        print(f"\nplot: {args.plot}")
    decoding(max(args.repeat, 5))
    scaling(args.repeat)
    live(events, width, height, args.repeat)
    if not args.no_rss:
        print("\n| streamed | peak RSS (MiB) |\n|---|---:|")
        for seconds in (10, 60):
            child = [sys.executable, __file__, "--rss-child", str(seconds)]
            rss = float(subprocess.run(child, check=True, capture_output=True, text=True).stdout.split()[-1])
            print(f"| {seconds} s of the looped recording through Partitioner.push | {rss:.0f} |")


def read_indices(windows: list[astw.Window]) -> int:
    """Reads each window's indices, as a consumer of windows would, and counts the windows."""
    for window in windows:
        _ = window.indices
    return len(windows)


def live(events: np.ndarray, width: int, height: int, repeat: int) -> None:
    """What a live camera's consumer sees: the events pushed in chunks of 1 ms of stream time
    (a camera driver's buffer), every push timed, and what it returns used (each window's
    indices read; the frames as returned). Prints each push's latency percentiles (for each,
    the best of ``repeat`` passes) and the share of real time spent in the engine."""
    t = events["t"]
    edges = np.searchsorted(t, np.arange(int(t[0]), int(t[-1]) + 1_001, 1_000))
    chunks = [events[a:b] for a, b in zip(edges[:-1], edges[1:])]
    seconds = (int(t[-1]) - int(t[0])) / 1e6
    config = astw.Config(width=width, height=height)
    streams: list[tuple[str, Callable[[], Any], Callable[[Any], int]]] = [
        ("Partitioner.push, each window's indices read", lambda: astw.Partitioner(config), read_indices),
        ("FrameStream count", lambda: astw.FrameStream(config, "count"), lambda out: len(out[0])),
        (
            "FrameStream stacked_histogram",
            lambda: astw.FrameStream(config, "stacked_histogram"),
            lambda out: len(out[0]),
        ),
    ]
    print(f"\nlive: {len(chunks):,} pushes of 1 ms ({len(events) / len(chunks):,.0f} events each on average)")
    print("\n| stream | windows | p50 (us) | p99 (us) | max (us) | engine time / real time |")
    print("|---|---:|---:|---:|---:|---:|")
    for label, make, use in streams:
        passes = []
        for _ in range(repeat):
            stream, latencies, windows = make(), [], 0
            for chunk in chunks:
                start = time.perf_counter()
                windows += use(stream.push(chunk))
                latencies.append(time.perf_counter() - start)
            stream.flush()
            p50, p99 = np.percentile(latencies, [50, 99]) * 1e6
            passes.append((p50, p99, max(latencies) * 1e6, sum(latencies) / seconds))
        p50, p99, peak, share = (min(values) for values in zip(*passes))
        print(f"| {label} | {windows:,} | {p50:.0f} | {p99:.0f} | {peak:.0f} | {share:.1%} |")


def decoding(repeat: int) -> None:
    """astw.read against expelliarmus' Wizard.read on each sample file, ns per event of that file."""
    try:
        import expelliarmus
    except ImportError:
        print("(expelliarmus is not installed: pip install expelliarmus for the decoding table)")
        return
    print("\n| file | events | astw ns / event | expelliarmus ns / event |\n|---|---:|---:|---:|")
    # N-CARS .dat files carry no geometry: its samples are 120 x 100.
    for name, encoding, geometry in (
        ("sparklers_evt2.raw", "evt2", {}),
        ("driving_evt3.raw", "evt3", {}),
        ("ncars_sample.dat", "dat", {"width": 120, "height": 100}),
    ):
        path = SPARKLERS.parent / name
        if not path.is_file():
            continue
        wizard = expelliarmus.Wizard(encoding=encoding)
        count = len(astw.read(path, **geometry))
        ours, _, _ = best(lambda path=path, geometry=geometry: astw.read(path, **geometry), repeat)
        theirs, _, _ = best(lambda path=path, wizard=wizard: wizard.read(str(path)), repeat)
        print(f"| {name} | {count:,} | {ours * 1e9 / count:.1f} | {theirs * 1e9 / count:.1f} |")


def scaling(repeat: int) -> None:
    """Time against stream length (1, 2, 4, 8 copies) and against grid size (patch side 16,
    8, 4, 2, i.e. 1,200 to 76,800 patches), each with its least-squares slope."""
    lengths, times = [], []
    for copies in (1, 2, 4, 8):
        events, width, height, _ = looped(copies)
        config = astw.Config(width=width, height=height)

        def job(events: np.ndarray = events, config: astw.Config = config) -> int:
            return sum(len(w.indices) for w in astw.partition(events, config))

        seconds, _, _ = best(job, repeat)
        lengths.append(len(events))
        times.append(seconds)
    per_event, _ = slope(lengths, times)
    print("\n| events | partition + indices (ms) |\n|---:|---:|")
    for length, seconds in zip(lengths, times):
        print(f"| {length:,} | {seconds * 1e3:.1f} |")
    print(f"\nslope: {per_event * 1e9:.1f} ns per event")
    events, width, height, _ = looped(2)
    patch_ticks, times = [], []
    print("\n| patch side | patches | ticks | clock and grid, all ticks (ms) |\n|---:|---:|---:|---:|")
    for side in (16, 8, 4, 2):
        config = astw.Config(width=width, height=height, patch_size=side)
        # The clock and grid over every tick, rendering one frame at the end: no per-window objects.
        last = [int(events["t"][-1])]
        seconds, _, _ = best(
            lambda c=config, at=last: astw.frames(events, c, "binary", at=at, threads=1), repeat
        )
        ticks = sum(1 for _ in astw.partition(events, config))
        patches = config.grid[0] * config.grid[1]
        patch_ticks.append(patches * ticks)
        times.append(seconds)
        print(f"| {side} | {patches:,} | {ticks} | {seconds * 1e3:.1f} |")
    per_patch_tick, _ = slope(patch_ticks, times)
    print(f"\nslope: {per_patch_tick * 1e9:.2f} ns per patch-tick (ticks only, events fixed)")


if __name__ == "__main__":
    main()
