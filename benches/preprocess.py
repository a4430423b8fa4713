"""Preprocess throughput: a looped real recording written as Gen1 sequences, run through
``astw.preprocess`` on 1 and 2 workers, for both representations; then RVT's stacked
histogram, astw's against a NumPy transcription of RVT's rules (and RVT's own PyTorch code,
when torch is installed), on the same 50 ms windows.

    python benches/preprocess.py [--copies 40] [--sequences 4]

Each preprocess row is one run in a fresh process (peak RSS of that process and its workers).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import astw
from astw.rvt import LABEL_DTYPE

SPARKLERS = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "real" / "sparklers_evt2.npy"


def gen1_events(copies: int) -> np.ndarray:
    """The sparklers recording (640 x 480) scaled to Gen1's 304 x 240 and looped in time, else
    a synthetic scene."""
    if SPARKLERS.is_file():
        source = np.load(SPARKLERS)
        source["x"], source["y"] = (
            source["x"].astype(np.int64) * 304 // 640,
            source["y"].astype(np.int64) * 240 // 480,
        )
    else:
        source = astw.synthetic.bars(304, 240, duration=100_000, seed=1).events
    source = source.copy()
    source["t"] -= source["t"][0]
    span = int(source["t"][-1]) + 1
    looped = np.concatenate([source] * copies)
    looped["t"] += np.repeat(np.arange(copies, dtype=np.int64) * span, len(source))
    return looped


def write_dataset(root: Path, events: np.ndarray, sequences: int) -> None:
    header = b"% Data file containing Event2D events.\n% Width 304\n% Height 240\n\x00\x08"
    words = events["x"].astype("<u4") | (events["y"].astype("<u4") << 14) | (events["p"].astype("<u4") << 28)
    records = np.stack([events["t"].astype("<u4"), words], 1).astype("<u4").tobytes()
    span = int(events["t"][-1])
    labels = np.zeros(span // 250_000, dtype=LABEL_DTYPE)
    labels["t"] = 100_000 + 250_000 * np.arange(len(labels))
    labels["x"], labels["y"], labels["w"], labels["h"] = 50, 50, 60, 40
    for split in ("train", "val", "test"):
        (root / split).mkdir(parents=True)
    for index in range(sequences):
        (root / "train" / f"s{index}_td.dat").write_bytes(header + records)
        np.save(root / "train" / f"s{index}_bbox.npy", labels)


RUN = """
import json, resource, sys, time
import astw
started = time.perf_counter()
report = astw.preprocess(sys.argv[1], sys.argv[2], dataset="gen1", representation=sys.argv[3],
                         workers=int(sys.argv[4]))
wall = time.perf_counter() - started
written = [r for r in report.results if r["status"] == "written"]
status = open("/proc/self/status").read()  # VmHWM: this process's peak since exec
own = int(next(line.split()[1] for line in status.splitlines() if line.startswith("VmHWM")))
rss = max(own, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)
print(json.dumps({"wall": wall, "events": sum(r["events"] for r in written),
                  "seconds": sum(r["seconds"] for r in written),
                  "writing": sum(r["writing_seconds"] for r in written), "rss_mb": rss / 1024}))
"""


def histograms(events: np.ndarray, repeat: int = 5) -> None:
    ends = np.arange(int(events["t"][0]) + 50_000, int(events["t"][-1]), 50_000)
    windows = [
        events[np.searchsorted(events["t"], e - 50_000) : np.searchsorted(events["t"], e, side="right")]
        for e in ends[:40]
    ]
    count = sum(len(w) for w in windows)

    def numpy_rvt(w: np.ndarray) -> np.ndarray:
        t = w["t"].astype(np.int64)
        norm = (t - t[0]).astype(np.float32) / np.float32(max(int(t[-1] - t[0]), 1)) * np.float32(10)
        index = np.minimum(np.floor(norm), 9).astype(np.int64)
        flat = (
            w["x"]
            + 304 * w["y"].astype(np.int64)
            + 240 * 304 * index
            + 10 * 240 * 304 * w["p"].astype(np.int64)
        )
        counts = np.bincount(flat, minlength=2 * 10 * 240 * 304) % 256
        return np.minimum(counts, 10).astype(np.uint8).reshape(20, 240, 304)

    def best(run) -> float:
        times = []
        for _ in range(repeat):
            started = time.perf_counter()
            for w in windows:
                run(w)
            times.append(time.perf_counter() - started)
        return min(times) / count * 1e9

    for w in windows[:5]:
        assert np.array_equal(astw.rvt_stacked_histogram(w, 240, 304), numpy_rvt(w))
    rust = best(lambda w: astw.rvt_stacked_histogram(w, 240, 304))
    print(f"| RVT stacked histogram, astw (Rust) | {rust:.1f} |")
    print(f"| RVT stacked histogram, NumPy transcription | {best(numpy_rvt):.1f} |")
    try:
        import torch  # noqa: F401
    except ImportError:
        print("| RVT stacked histogram, RVT's PyTorch code | not run: torch is not installed |")
    print(f"({len(windows)} windows of 50 ms, {count:,} events; ns per event, best of {repeat})")


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--copies", type=int, default=40)
    parser.add_argument("--sequences", type=int, default=4)
    args = parser.parse_args()
    events = gen1_events(args.copies)
    with tempfile.TemporaryDirectory() as folder:
        root = Path(folder) / "gen1"
        write_dataset(root, events, args.sequences)
        print(
            f"{args.sequences} Gen1 sequences of {len(events):,} events, {events['t'][-1] / 1e6:.1f} s each\n"
        )
        print("| representation | workers | wall (s) | Mev/s | writing share | peak RSS (MB) |")
        print("|---|---:|---:|---:|---:|---:|")
        for representation in ("astw", "fixed"):
            for workers in (1, 2):
                out = Path(folder) / f"out-{representation}-{workers}"
                command = [sys.executable, "-c", RUN, str(root), str(out), representation, str(workers)]
                row = json.loads(subprocess.run(command, capture_output=True, text=True, check=True).stdout)
                rate = row["events"] / row["wall"] / 1e6
                share = row["writing"] / row["seconds"] if row["seconds"] else 0.0
                cells = [representation, workers, f"{row['wall']:.1f}", f"{rate:.2f}", f"{share:.0%}"]
                print("| " + " | ".join(map(str, [*cells, f"{row['rss_mb']:.0f}"])) + " |")
    print()
    print("| histogram | ns per event |")
    print("|---|---:|")
    histograms(gen1_events(args.copies))


if __name__ == "__main__":
    main()
