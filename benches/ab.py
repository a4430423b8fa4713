"""A/B rows of astw against another build of it, one process per build, on the looped
sparklers recording (3 copies, 1.56 M events). Run it with each build's interpreter in turn,
interleaved; each row is the best of 5, in ns per event:

    python benches/ab.py            # prints "row<TAB>ns per event"
"""

import time
from pathlib import Path

import numpy as np

import astw

RAW = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "real" / "sparklers_evt2.raw"
rec = astw.read(str(RAW))
ev0 = rec.events
span = int(ev0["t"][-1] - ev0["t"][0]) + 1
ev = np.concatenate([ev0.copy() for _ in range(3)])
for k in range(3):
    ev["t"][k * len(ev0) : (k + 1) * len(ev0)] += k * span
W, H = rec.width, rec.height
cfg = astw.Config(width=W, height=H)
fixed = astw.Config.fixed(W, H, 1000)


def best(f, n=5):
    ts = []
    for _ in range(n):
        t = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t)
    return min(ts)


rows = {
    "partition, windows only": lambda: sum(1 for _ in astw.partition(ev, cfg)),
    "partition, with indices": lambda: sum(len(w.indices) for w in astw.partition(ev, cfg)),
    "count frames adaptive, 1 thread": lambda: astw.frames(ev, cfg, "count", threads=1),
    "count frames adaptive, 2 threads": lambda: astw.frames(ev, cfg, "count", threads=2),
    "count frames fixed 1 ms, 1 thread": lambda: astw.frames(ev, fixed, "count", threads=1),
    "count frames fixed 1 ms, 2 threads": lambda: astw.frames(ev, fixed, "count", threads=2),
    "decode EVT2": lambda: astw.read(str(RAW)),
}
for name, f in rows.items():
    f()
    n = len(ev0) if name.startswith("decode") else len(ev)
    print(f"{name}\t{best(f) / n * 1e9:.1f}")
