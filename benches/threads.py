"""`astw.frames` on 1 and 2 threads, per window kind, on the same events; best of ``--repeat``.

    OPENBLAS_NUM_THREADS=1 python benches/threads.py [--copies 3] [--repeat 5]

Events: the looped recording of ``compare.py``. Fixed 1 ms windows and the default adaptive
config, count and voxel frames (output-bound and render-bound kinds).
"""

from __future__ import annotations

import argparse
import time

from compare import looped

import astw


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--copies", type=int, default=3)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    events, width, height, name = looped(args.copies)
    configs = {
        "fixed 1 ms": astw.Config.fixed(width, height, 1_000),
        "adaptive": astw.Config(width=width, height=height),
    }
    astw.frames(events, configs["fixed 1 ms"], "count")  # the first call faults in fresh memory
    print(f"{name}: {len(events):,} events\n")
    print("| windows | kind | 1 thread (ms) | 2 threads (ms) | speedup |\n|---|---|---:|---:|---:|")
    for label, config in configs.items():
        for kind in ("count", "voxel"):
            best = {}
            for threads in (1, 2):
                runs = []
                for _ in range(args.repeat):
                    start = time.perf_counter()
                    astw.frames(events, config, kind, threads=threads)
                    runs.append(time.perf_counter() - start)
                best[threads] = min(runs)
            print(
                f"| {label} | {kind} | {best[1] * 1e3:.0f} | {best[2] * 1e3:.0f} | {best[1] / best[2]:.2f} |"
            )


if __name__ == "__main__":
    main()
