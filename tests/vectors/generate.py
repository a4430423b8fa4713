"""Writes the occupancy controller's vectors (``occupancy_*.json``) from the pure-Python oracle.

Run from the repository root after a change of the rule in docs/algorithm.md (and of the
oracle with it): ``python tests/vectors/generate.py``. The files have the layout of the shared
spec vectors, with ``"controller": "occupancy"`` in the config.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from astw import EVENT_DTYPE, Config
from astw._reference import reference_windows
from astw.synthetic import bars

HERE = Path(__file__).resolve().parent


def scenes() -> dict[str, tuple[dict[str, object], np.ndarray]]:
    rng = np.random.default_rng(11)
    small = {"patch_size": 4, "t_ref": 20_000, "dt_min": 200, "dt_max": 10_000, "controller": "occupancy"}
    out = {}
    single = np.zeros(1, dtype=EVENT_DTYPE)
    single[0] = (5, 3, 123_456, 1)
    out["single"] = ({"width": 16, "height": 12, **small}, single)
    scene = bars(40, 30, speeds=(50.0, 500.0), duration=60_000, noise_rate=5.0, seed=1)
    out["bars"] = ({"width": 40, "height": 30, **small}, scene.events[:2_500])
    # Ragged edge patches (18 x 13 at patch 4), a hot pixel, ties and a burst.
    n = 900
    edges = np.zeros(n, dtype=EVENT_DTYPE)
    edges["x"], edges["y"] = rng.integers(0, 18, n), rng.integers(0, 13, n)
    edges["x"][::5], edges["y"][::5] = 17, 12
    edges["t"] = np.sort(rng.integers(0, 30_000, n) // 7 * 7)
    edges["t"][400:460] = edges["t"][400]
    edges["p"] = rng.integers(0, 2, n)
    out["edges"] = (
        {"width": 18, "height": 13, **small, "kernel": 1},
        np.sort(edges, order="t", kind="stable"),
    )
    # A pause longer than dt_max between two bursts; patch side 3 (m = 5 of 9 pixels).
    pause = np.zeros(400, dtype=EVENT_DTYPE)
    pause["x"], pause["y"] = rng.integers(0, 12, 400), rng.integers(0, 9, 400)
    pause["t"] = np.sort(np.concatenate([rng.integers(0, 3_000, 200), rng.integers(40_000, 41_000, 200)]))
    pause["p"] = 1
    out["pause"] = ({"width": 12, "height": 9, **small, "patch_size": 3}, pause)
    # Patch side 6 (m = 18 of 36 pixels): the wide lists, beyond the packed ones' 8 entries.
    wide = np.zeros(1_200, dtype=EVENT_DTYPE)
    wide["x"], wide["y"] = rng.integers(0, 20, 1_200), rng.integers(0, 14, 1_200)
    wide["t"] = np.sort(rng.integers(0, 40_000, 1_200))
    out["wide"] = ({"width": 20, "height": 14, **small, "patch_size": 6}, wide)
    return out


def main() -> None:
    for name, (config, events) in scenes().items():
        columns = {c: events[c].tolist() for c in "xytp"}
        full = Config(**config)  # type: ignore[arg-type]
        windows = reference_windows(columns["x"], columns["y"], columns["t"], columns["p"], full)
        vector = {
            "name": f"occupancy_{name}",
            "config": full.to_dict(),
            "events": columns,
            "windows": windows,
        }
        (HERE / f"occupancy_{name}.json").write_text(json.dumps(vector))
        print(f"occupancy_{name}: {len(events)} events, {len(windows)} windows")


if __name__ == "__main__":
    main()
