"""The slow oracle: SPEC.md section 3 (and the occupancy controller of docs/algorithm.md) as
plain Python loops, for checking the engine only.

Nothing here is clever on purpose: counts are recounted every tick, neighbourhoods are summed
cell by cell, and each window's events are found by testing every candidate event. It is
O(ticks x events) and meant for short streams.

>>> from astw import Config
>>> windows = reference_windows([5], [3], [123456], [1], Config(width=16, height=12))
>>> windows[0]["t_end"], windows[0]["indices"]
(124456, [0])
"""

from __future__ import annotations

import math
from bisect import bisect_left
from collections.abc import Iterable
from typing import Any

import numpy as np

from ._astw import Config


def reference_windows(
    x: Iterable[Any],
    y: Iterable[Any],
    t: Iterable[Any],
    p: Iterable[Any],
    config: Config,
    t0: int | None = None,
) -> list[dict[str, Any]]:
    """Every window of the stream as a dict: ``index``, ``t_end``, ``t_prev``, ``lookback``
    and ``density`` (lists of rows), ``indices`` (ascending)."""
    x, y, t = [int(v) for v in x], [int(v) for v in y], [int(v) for v in t]
    if not t:
        return []
    s = config.patch_size
    rows, cols = -(-config.height // s), -(-config.width // s)
    area = [
        [min(s, config.height - i * s) * min(s, config.width - j * s) for j in range(cols)]
        for i in range(rows)
    ]
    r = (config.kernel - 1) // 2

    def neighbourhood_sum(grid: list[list[int]], i: int, j: int) -> int:
        total = 0
        for a in range(max(0, i - r), min(rows, i + r + 1)):
            for b in range(max(0, j - r), min(cols, j + r + 1)):
                total += grid[a][b]
        return total

    area_sum = [[neighbourhood_sum(area, i, j) for j in range(cols)] for i in range(rows)]
    patch_of = [(y[e] // s, x[e] // s) for e in range(len(t))]
    t_start = t[0] if t0 is None else t0
    occupancy = config.controller == "occupancy"
    # Pixels a patch must light: half of its own, rounded up.
    need = [[-(-a // 2) for a in row] for row in area]
    counted = config.controller == "events"
    if occupancy:
        first = _occupancy_start(x, y, t, config, need, t_start)
    elif counted:
        first = _counted_tick(t, config, t_start)
    else:
        first = t_start + config.dt_min
    t_prev, t_end, k = t_start, first, 0
    smoothed: list[list[float]] = []
    windows = []
    while True:
        reference = min(config.t_ref, t_end - t_start)
        counts = [[0] * cols for _ in range(rows)]
        for e in range(bisect_left(t, t_end - reference), bisect_left(t, t_end)):
            i, j = patch_of[e]
            counts[i][j] += 1
        density = [[0.0] * cols for _ in range(rows)]
        steps = [[0] * cols for _ in range(rows)]
        for i in range(rows):
            for j in range(cols):
                c = neighbourhood_sum(counts, i, j)
                a = area_sum[i][j]
                instant = float(c) / float(reference * a)
                if k == 0:
                    d = instant
                else:
                    d = config.alpha * instant + (1.0 - config.alpha) * smoothed[i][j]
                density[i][j] = d
                if d * float(config.dt_max) <= config.gamma:
                    steps[i][j] = config.dt_max
                else:
                    window = min(max(config.gamma / d, float(config.dt_min)), float(config.dt_max))
                    steps[i][j] = int(math.floor(window))
        if occupancy:
            steps = _occupancy_steps(x, y, t, config, need, t_end)
        lookback = [[max(g, t_end - t_prev) for g in row] for row in steps]
        if counted:
            # One window for all, [t_prev, t_end); the next tick counts events from t_end.
            lookback = [[t_end - t_prev] * cols for _ in range(rows)]
            steps = [[_counted_tick(t, config, t_end) - t_end] * cols for _ in range(rows)]
        longest = max(max(row) for row in lookback)
        indices = []
        for e in range(bisect_left(t, t_end - longest), bisect_left(t, t_end)):
            i, j = patch_of[e]
            if t[e] >= t_end - lookback[i][j]:
                indices.append(e)
        windows.append(
            {
                "index": k,
                "t_end": t_end,
                "t_prev": t_prev,
                "lookback": lookback,
                "density": density,
                "indices": indices,
            }
        )
        if t_end > t[-1]:
            return windows
        smoothed = density
        t_prev, t_end, k = t_end, t_end + min(min(row) for row in steps), k + 1


def _occupancy_steps(
    x: list[int], y: list[int], t: list[int], config: Config, need: list[list[int]], t_end: int
) -> list[list[int]]:
    """Each patch's window at ``t_end``: back to the latest event of its ``need``-th most
    recently fired pixel (``t_end`` minus that time, clamped), ``dt_max`` with fewer pixels."""
    s = config.patch_size
    latest: dict[tuple[int, int], int] = {}
    for e in range(len(t)):
        if t[e] < t_end:
            latest[(x[e], y[e])] = t[e]
    per_patch: dict[tuple[int, int], list[int]] = {}
    for (px, py), time in latest.items():
        per_patch.setdefault((py // s, px // s), []).append(time)
    steps: list[list[int]] = []
    for i, row in enumerate(need):
        steps.append([])
        for j, m in enumerate(row):
            times = sorted(per_patch.get((i, j), []), reverse=True)
            if len(times) < m:
                steps[i].append(config.dt_max)
            else:
                steps[i].append(min(max(t_end - times[m - 1], config.dt_min), config.dt_max))
    return steps


def _counted_tick(t: list[int], config: Config, start: int) -> int:
    """With ``controller="events"``, the tick after ``start``: just after its ``events``-th
    event at or after ``start``, clamped to ``start + dt_min ..= start + dt_max``."""
    at = bisect_left(t, start) + (config.events or 1) - 1
    if at < len(t):
        return min(max(t[at] + 1, start + config.dt_min), start + config.dt_max)
    return start + config.dt_max


def _occupancy_start(
    x: list[int], y: list[int], t: list[int], config: Config, need: list[list[int]], t_start: int
) -> int:
    """``T_0`` of the occupancy controller: just after the event after which the patches with
    ``need`` distinct pixels hold at least half of the events (and no earlier than ``t_start +
    dt_min``), or ``t_start + dt_max`` if no event before then gets there."""
    s = config.patch_size
    cap = t_start + config.dt_max
    fired: dict[tuple[int, int], set[tuple[int, int]]] = {}
    events: dict[tuple[int, int], int] = {}
    for e in range(len(t)):
        if t[e] >= cap:
            break
        patch = (y[e] // s, x[e] // s)
        fired.setdefault(patch, set()).add((x[e], y[e]))
        events[patch] = events.get(patch, 0) + 1
        in_filled = sum(events[(i, j)] for (i, j), pixels in fired.items() if len(pixels) >= need[i][j])
        if in_filled and 2 * in_filled >= e + 1:
            return max(t[e] + 1, t_start + config.dt_min)
    return cap


def reference_frame(
    window: dict[str, Any],
    x: Iterable[Any],
    y: Iterable[Any],
    t: Iterable[Any],
    p: Iterable[Any],
    config: Config,
    kind: str,
    bins: int | None = None,
    cutoff: int = 10,
    tau: int | None = None,
) -> list[list[list[float]]]:
    """SPEC.md section 5 for one window of :func:`reference_windows`: ``(C, height, width)``
    as nested lists, each event placed by plain loops over the window's ``indices``."""
    x, y, t = [int(v) for v in x], [int(v) for v in y], [int(v) for v in t]
    on = [1 if int(v) > 0 else 0 for v in p]
    s, t_end = config.patch_size, window["t_end"]
    bins = bins if bins is not None else {"voxel": 5, "stacked_histogram": 10}.get(kind, 0)
    channels = {"count": 2, "binary": 1, "time_surface": 2, "exp_time_surface": 2, "voxel": bins}.get(
        kind, 2 * bins
    )
    frame = [[[0.0] * config.width for _ in range(config.height)] for _ in range(channels)]
    for e in window["indices"]:
        lookback = window["lookback"][y[e] // s][x[e] // s]
        start = t_end - lookback
        if kind == "count":
            frame[on[e]][y[e]][x[e]] += 1.0
        elif kind == "binary":
            frame[0][y[e]][x[e]] = 1.0
        elif kind == "time_surface":
            value = (t[e] - start + 1) / lookback
            frame[on[e]][y[e]][x[e]] = max(frame[on[e]][y[e]][x[e]], value)
        elif kind == "exp_time_surface":
            assert tau is not None
            value = math.exp(-(t_end - t[e]) / tau)  # the latest event's is the largest
            frame[on[e]][y[e]][x[e]] = max(frame[on[e]][y[e]][x[e]], float(np.float32(value)))
        elif kind == "voxel":
            sign = 1.0 if on[e] else -1.0
            tau = (bins - 1) * (t[e] - start) / lookback
            b = math.floor(tau)
            frame[b][y[e]][x[e]] += sign * (1.0 - (tau - b))
            if b + 1 < bins:
                frame[b + 1][y[e]][x[e]] += sign * (tau - b)
        elif kind == "stacked_histogram":
            b = (bins * (t[e] - start)) // lookback
            cell = frame[on[e] * bins + b][y[e]]
            cell[x[e]] = min(cell[x[e]] + 1.0, float(cutoff))
        else:
            raise ValueError(f"unknown kind {kind!r}")
    return frame


def reference_refractory(events: np.ndarray, period: int) -> np.ndarray:
    """The refractory filter of docs/algorithm.md, event by event: positions kept."""
    last: dict[tuple[int, int], int] = {}
    kept = []
    for i, (x, y, t) in enumerate(zip(events["x"].tolist(), events["y"].tolist(), events["t"].tolist())):
        previous = last.get((x, y))
        if previous is None or t - previous > period:
            kept.append(i)
        last[(x, y)] = t
    return np.asarray(kept, dtype=np.int64)


def reference_background_activity(events: np.ndarray, width: int, height: int, window: int) -> np.ndarray:
    """The background-activity filter of docs/algorithm.md: positions kept."""
    last: dict[tuple[int, int], int] = {}
    kept = []
    for i, (x, y, t) in enumerate(zip(events["x"].tolist(), events["y"].tolist(), events["t"].tolist())):
        neighbours = [(x - 1, y), (x + 1, y), (x, y - 1), (x, y + 1)]
        if any(
            n in last and t - last[n] < window for n in neighbours if 0 <= n[0] < width and 0 <= n[1] < height
        ):
            kept.append(i)
        last[(x, y)] = t
    return np.asarray(kept, dtype=np.int64)


def reference_hot_pixels(
    events: np.ndarray, width: int, height: int, period: int, factor: float, min_events: int
) -> tuple[np.ndarray, set[tuple[int, int]]]:
    """The hot-pixel filter of docs/algorithm.md: positions kept, and the pixels dropped."""
    counts: dict[int, dict[tuple[int, int], int]] = {}
    for x, y, t in zip(events["x"].tolist(), events["y"].tolist(), events["t"].tolist()):
        bin_counts = counts.setdefault(t // period, {})
        bin_counts[(x, y)] = bin_counts.get((x, y), 0) + 1

    def hot_after(bin_index: int) -> set[tuple[int, int]]:
        bin_counts = counts.get(bin_index, {})
        hot = set()
        for (x, y), count in bin_counts.items():
            around = [
                bin_counts.get((nx, ny), 0)
                for ny in range(max(y - 1, 0), min(y + 1, height - 1) + 1)
                for nx in range(max(x - 1, 0), min(x + 1, width - 1) + 1)
                if (nx, ny) != (x, y)
            ]
            mean = sum(around) / len(around) if around else 0.0
            if count >= min_events and count >= factor * max(mean, 1.0):
                hot.add((x, y))
        return hot

    judged: dict[int, set[tuple[int, int]]] = {}
    kept, dropped = [], set()
    for i, (x, y, t) in enumerate(zip(events["x"].tolist(), events["y"].tolist(), events["t"].tolist())):
        previous = t // period - 1
        if previous not in judged:
            judged[previous] = hot_after(previous)
        if (x, y) in judged[previous]:
            dropped.add((x, y))
        else:
            kept.append(i)
    return np.asarray(kept, dtype=np.int64), dropped
