"""The README's quickstart: ASTW on a synthetic two-speed scene, summarized as a table.

Run it with ``python -m astw.quickstart``. A fast bar (4000 px/s) and a slow one (200 px/s)
move through two lanes of a 128 x 96 sensor with some noise; ASTW should give the fast lane
short windows and the slow lane long ones.

>>> from astw.quickstart import summarize
>>> print(summarize())  # doctest: +ELLIPSIS
astw quickstart...
"""

from __future__ import annotations

import numpy as np

from ._astw import Config
from ._partition import partition
from .synthetic import bars


def summarize(seed: int = 7) -> str:
    """Partitions the scene and returns the summary table as text.

    >>> "median lookback" in summarize()
    True
    """
    scene = bars(128, 96, speeds=(4000, 200), duration=200_000, noise_rate=1.0, seed=seed)
    config = Config(width=scene.width, height=scene.height, dt_min=1_000, dt_max=100_000, t_ref=50_000)
    s = config.patch_size
    lane_rows = [
        slice(lane.top // s + 1, max(lane.top // s + 2, lane.bottom // s - 1)) for lane in scene.lanes
    ]
    lookbacks: list[list[float]] = [[] for _ in scene.lanes]
    counts = []
    for window in partition(scene.events, config):
        counts.append(len(window))
        for lane, rows in enumerate(lane_rows):
            lookbacks[lane].append(float(np.median(window.lookback[rows])))
    lines = [
        f"astw quickstart: {scene.width} x {scene.height} sensor, {len(scene.events):,} events "
        f"over {200} ms, bars at 4000 and 200 px/s",
        "",
        f"{'region':<22}{'median lookback (ms)':>22}",
    ]
    for bar, values in zip(scene.lanes, lookbacks):
        lines.append(f"{f'bar at {bar.speed:.0f} px/s':<22}{np.median(values) / 1000:>22.1f}")
    lines += [
        "",
        f"ticks: {len(counts)}   events per window: median {int(np.median(counts)):,}, max {max(counts):,}",
    ]
    return "\n".join(lines)


if __name__ == "__main__":
    print(summarize())
