"""Sustained live rate: a stream pushed in 1 ms chunks at rising rates, engine time over the
stream's real time for each rate, on 1 and 2 threads; the highest rate kept up with (ratio < 1).

    OPENBLAS_NUM_THREADS=1 python benches/sustained.py [--seconds 1] [--rates 5 10 20 30 40]

Streams: a uniform 1280 x 720 stream (IMX636-sized) at each rate, and the looped sparklers
recording of ``compare.py`` replayed at each rate (its timestamps scaled). Two jobs per chunk:
every completed window's indices read (``Partitioner.push``, then ``w.indices``), and 1 ms
count frames in int16 into a ring of reused buffers (``FrameStream(ring=4)``). The events are
made before the clock starts. Each run first pushes ``WARM_SPANS * max(t_ref, dt_max)`` of
the stream untimed, so that the buffer has grown to what it holds in steady state (a live
camera runs for minutes; its first second or so only faults in the buffer's pages), then
times ``--seconds`` of pushes and reads. Page faults are those of the timed part.
"""

from __future__ import annotations

import argparse
import resource
import time
from collections.abc import Callable

import numpy as np
from compare import looped

import astw

#: The untimed lead-in, in spans of the longest lookback: the buckets keep up to two spans of
#: events (a bucket is trimmed once half of it is dead), leases hold back another, and the
#: process's memory (the buffer's pages, its allocator's heap) settles only after about five.
WARM_SPANS = 6


def uniform(width: int, height: int, rate: float, seconds: float, seed: int = 5) -> np.ndarray:
    """Uniformly random events at `rate` events per second for `seconds`."""
    n = int(rate * seconds)
    rng = np.random.default_rng(seed)
    events = np.zeros(n, dtype=astw.EVENT_DTYPE)
    events["x"] = rng.integers(0, width, n)
    events["y"] = rng.integers(0, height, n)
    events["t"] = (np.arange(n) * (1e6 / rate)).astype(np.int64)
    events["p"] = rng.integers(0, 2, n)
    return events


def replayed(recording: np.ndarray, rate: float, seconds: float) -> np.ndarray:
    """`recording` looped and its timestamps scaled so that it runs at `rate` for `seconds`."""
    n = int(rate * seconds)
    copies = -(-n // len(recording))
    events = np.concatenate([recording] * copies)[:n].copy()
    events["t"] = (np.arange(n) * (1e6 / rate)).astype(np.int64)
    return events


def chunks(events: np.ndarray, width_us: int = 1_000) -> list[np.ndarray]:
    """Consecutive 1 ms chunks."""
    edges = np.searchsorted(events["t"], np.arange(0, int(events["t"][-1]) + width_us + 1, width_us))
    return [events[a:b] for a, b in zip(edges[:-1], edges[1:])]


def timed(job: Callable[[], None]) -> tuple[float, int]:
    faults = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    start = time.perf_counter()
    job()
    return time.perf_counter() - start, resource.getrusage(resource.RUSAGE_SELF).ru_minflt - faults


def with_indices(config: astw.Config, threads: int) -> Callable[[np.ndarray], None]:
    partitioner = astw.Partitioner(config, threads=threads)

    def push(part: np.ndarray) -> None:
        for window in partitioner.push(part):
            window.indices  # noqa: B018  (reading them is the job)

    return push


def count_frames(config: astw.Config, threads: int) -> Callable[[np.ndarray], None]:
    # The partitioner's buffer on `threads` threads; the frames render on the calling thread.
    stream = astw.FrameStream(config, "count", dtype="int16", ring=4, threads=threads)
    return lambda part: stream.push(part)


def run(job: Callable[[np.ndarray], None], parts: list[np.ndarray], warm: int) -> tuple[float, int]:
    """Pushes the first `warm` parts untimed, then times the rest."""
    for part in parts[:warm]:
        job(part)
    return timed(lambda: [job(part) for part in parts[warm:]])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seconds", type=float, default=1.0)
    parser.add_argument("--rates", type=float, nargs="+", default=[5, 10, 20, 30, 40])
    args = parser.parse_args()
    recording, width, height, name = looped(1)
    streams = {
        "uniform 1280 x 720": (
            astw.Config(width=1280, height=720),
            lambda rate, span: uniform(1280, 720, rate, span),
        ),
        f"{name} replayed": (
            astw.Config(width=width, height=height),
            lambda rate, span: replayed(recording, rate, span),
        ),
    }
    jobs = {"indices": with_indices, "count frames 1 ms int16 (ring)": count_frames}
    print(f"{args.seconds} s of stream per rate after a warm-up, 1 ms chunks; ratio = engine / stream time\n")
    print("| stream | job | threads | " + " | ".join(f"{r:g} Mev/s" for r in args.rates) + " | kept up to |")
    print("|---|---|---:|" + "---:|" * len(args.rates) + "---:|")
    for label, (config, make) in streams.items():
        warm_ms = WARM_SPANS * max(config.t_ref, config.dt_max) // 1_000
        span = args.seconds + warm_ms / 1e3
        parts_by_rate = {rate: chunks(make(rate * 1e6, span)) for rate in args.rates}
        for job_name, job in jobs.items():
            for threads in (1, 2):
                cells, kept = [], 0.0
                for rate, parts in parts_by_rate.items():
                    seconds, faults = run(job(config, threads), parts, warm_ms)
                    ratio = seconds / args.seconds
                    cells.append(f"{ratio:.2f} ({faults:,} pf)")
                    if ratio < 1:
                        kept = max(kept, rate)
                print(f"| {label} | {job_name} | {threads} | " + " | ".join(cells) + f" | {kept:g} Mev/s |")


if __name__ == "__main__":
    main()
