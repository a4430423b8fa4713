"""Synthetic event scenes with ground truth: bars moving at chosen speeds, for demos, tests
and benchmarks.

A bar is a vertical strip sweeping horizontally through its own lane of rows. Whenever one of
its two edges crosses a pixel column, each pixel of that column inside the lane fires once:
ON at the leading edge, OFF at the trailing edge. So a bar's event rate is
``2 x speed x lane height`` (events per second), growing with speed and edge length as a real
sensor's does. Optional uniform noise adds background activity.

>>> scene = bars(128, 96, speeds=(200, 4000), duration=100_000, seed=1)
>>> scene.events.dtype == EVENT_DTYPE, scene.object.shape == scene.events.shape
(True, True)
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import numpy.typing as npt

from . import _astw
from ._astw import EVENT_DTYPE, Config
from ._partition import partition


@dataclasses.dataclass(frozen=True)
class Lane:
    """Rows ``[top, bottom)`` where one bar moves at ``speed`` px/s.

    >>> bars(128, 96, speeds=(200, 4000)).lanes[1]
    Lane(top=48, bottom=96, speed=4000.0, bar_width=4, start=94)
    """

    top: int
    bottom: int
    speed: float
    bar_width: int
    #: The column the bar's leading edge starts from (it wraps round at the sensor's width).
    start: int = 0

    def boxes_at(self, t: int, width: int, t_start: int = 0) -> list[tuple[int, int]]:
        """``[(x, w), ...]``: the columns the bar covers at time ``t``, one piece, or two while
        it wraps round the sensor's edge (its part at the right edge first).

        >>> Lane(0, 10, speed=1_000.0, bar_width=4, start=20).boxes_at(5_000, 64)  # lead at 25
        [(21, 4)]
        >>> Lane(0, 10, speed=1_000.0, bar_width=4, start=62).boxes_at(3_000, 64)  # lead at 1
        [(61, 3), (0, 1)]
        """
        lead = (self.start + int(self.speed * (t - t_start) / 1e6)) % width
        left = lead - self.bar_width
        if left >= 0:
            return [(left, self.bar_width)]
        return [(width + left, -left)] + ([(0, lead)] if lead else [])


@dataclasses.dataclass(frozen=True)
class Scene:
    """Events in time order with per-event ground truth.

    ``object``: index of the lane's bar that made the event, -1 for noise.
    ``speed``: that bar's speed in px/s (0 for noise).

    >>> scene = bars(128, 96, speeds=(200, 4000), duration=50_000, seed=0)
    >>> fast = scene.events[scene.speed == 4000]
    """

    width: int
    height: int
    events: np.ndarray
    object: npt.NDArray[np.int16]
    speed: npt.NDArray[np.float64]
    lanes: tuple[Lane, ...]

    def rows_of(self, lane: int) -> slice:
        """The rows of a lane, for slicing frames or masks.

        >>> scene = bars(128, 96, speeds=(200, 4000), duration=50_000)
        >>> frame = astw.frames(scene.events, astw.Config(width=128, height=96))[1][-1]
        >>> frame[:, scene.rows_of(1)].shape  # the fast bar's lane of a (C, H, W) frame
        (2, 48, 128)
        """
        return slice(self.lanes[lane].top, self.lanes[lane].bottom)


#: Bytes a scene takes per event while it is made: its columns, their concatenation, the sort.
_BYTES_PER_EVENT = 128


def _check_room(events: int) -> None:
    """Refuses a scene the machine has no memory for, before the kernel stops the process."""
    try:
        with open("/proc/meminfo") as meminfo:
            fields = dict(line.split(":", 1) for line in meminfo)
        available = int(fields["MemAvailable"].split()[0]) * 1024
    except (OSError, KeyError, ValueError):
        return
    need = events * _BYTES_PER_EVENT
    if need > available:
        raise MemoryError(
            f"this scene would hold {events:,} events, about {need / 2**30:,.1f} GiB while it is made, "
            f"more than the {available / 2**30:,.1f} GiB this machine has available: lower speeds, "
            "duration, the sensor's height or noise_rate"
        )


def _seed(seed: int | None, optional: bool = True) -> int | None:
    """A scene's ``seed=``: a whole number >= 0 as NumPy takes it, or (``optional``) None for
    fresh entropy."""
    rule = "a whole number >= 0" + " (or None)" * optional
    if seed is None and optional:
        return None
    if _astw._integer("seed", seed, rule) < 0:
        raise ValueError(f"seed must be {rule}, got {seed}")
    return seed


def bars(
    width: int,
    height: int,
    speeds: Sequence[float] = (200.0, 4000.0),
    *,
    duration: int = 100_000,
    bar_width: int = 4,
    noise_rate: float = 0.0,
    jitter: int = 50,
    t_start: int = 0,
    seed: int | None = 0,
) -> Scene:
    """Bars at ``speeds`` (px/s), one per horizontal lane of equal height, for ``duration``
    microseconds. ``noise_rate`` is in events per pixel per second; ``jitter`` (µs) spreads the
    events of one edge crossing, as a sensor's latency does. Seeded: same arguments, same events.

    >>> scene = bars(64, 48, speeds=(100, 1000), duration=50_000, noise_rate=5.0, seed=3)
    >>> int((scene.object == 1).sum()) > int((scene.object == 0).sum())
    True
    """
    width, height = _astw._pixels("width", width), _astw._pixels("height", height)
    speeds = [_astw._real("speeds", speed) for speed in speeds]
    if not speeds or height < len(speeds):
        raise ValueError(f"speeds must give 1 to height = {height} bars (one lane each), got {len(speeds)}")
    if not all(0 < speed < math.inf for speed in speeds):
        raise ValueError(f"speeds must be finite and > 0 px/s, got {speeds}")
    duration, bar_width = _astw._count("duration", duration), _astw._count("bar_width", bar_width)
    if not 0 <= (noise_rate := _astw._real("noise_rate", noise_rate)) < math.inf:
        raise ValueError(f"noise_rate must be finite and >= 0 (events per pixel per s), got {noise_rate}")
    if (jitter := _astw._integer("jitter", jitter, "a whole number >= 0 (µs)")) < 0:
        raise ValueError(f"jitter must be a whole number >= 0 (µs), got {jitter}")
    # The last event's time, t_start + duration + jitter, must be one the engine takes.
    _astw._time("t_start + duration + jitter", _astw._time("t_start", t_start) + duration + jitter)
    rng = np.random.default_rng(_seed(seed))
    edges = np.linspace(0, height, len(speeds) + 1).astype(int)
    lanes = [
        Lane(int(edges[i]), int(edges[i + 1]), float(speed), bar_width) for i, speed in enumerate(speeds)
    ]
    per_lane = [int(lane.speed * duration / 1e6) for lane in lanes]
    edge_events = sum(2 * count * (lane.bottom - lane.top) for count, lane in zip(per_lane, lanes))
    _check_room(edge_events + int(noise_rate * width * height * duration / 1e6))
    parts: list[tuple[np.ndarray, ...]] = []
    for index, (lane, crossings) in enumerate(zip(lanes, per_lane)):
        if crossings == 0:
            continue
        lane = lanes[index] = dataclasses.replace(lane, start=int(rng.integers(0, width)))
        step = np.arange(crossings)
        # Crossing m happens when the leading edge reaches column start + m.
        times = t_start + np.floor(step * 1e6 / lane.speed).astype(np.int64)
        lead = (lane.start + step) % width
        trail = (lane.start + step - lane.bar_width) % width
        rows = np.arange(lane.top, lane.bottom)
        for columns, polarity in ((lead, 1), (trail, 0)):
            x = np.repeat(columns, len(rows))
            y = np.tile(rows, crossings)
            t = np.repeat(times, len(rows)) + rng.integers(0, jitter + 1, size=len(x))
            p = np.full(len(x), polarity)
            parts.append((x, y, t, p, np.full(len(x), index), np.full(len(x), lane.speed)))
    noise = int(rng.poisson(noise_rate * width * height * duration / 1e6)) if noise_rate else 0
    if noise:
        parts.append(
            (
                rng.integers(0, width, noise),
                rng.integers(0, height, noise),
                t_start + rng.integers(0, duration, noise),
                rng.integers(0, 2, noise),
                np.full(noise, -1),
                np.zeros(noise),
            )
        )
    if parts:
        x, y, t, p, obj, speed = (np.concatenate(column) for column in zip(*parts))
    else:
        x = y = t = p = obj = speed = np.zeros(0, dtype=np.int64)
    order = np.argsort(t, kind="stable")
    events = np.empty(len(order), dtype=EVENT_DTYPE)
    events["x"], events["y"], events["t"], events["p"] = x[order], y[order], t[order], p[order]
    return Scene(
        width=width,
        height=height,
        events=events,
        object=obj[order].astype(np.int16),
        speed=speed[order].astype(np.float64),
        lanes=tuple(lanes),
    )


def write_dat(path: str | os.PathLike[str], events: np.ndarray, width: int, height: int) -> Path:
    """Writes ``events`` (``EVENT_DTYPE``, times in ``[0, 2^32)`` µs) as a Prophesee DAT file
    of 2D events, the layout of Gen1's and 1Mpx's ``_td.dat`` recordings.

    >>> path = write_dat("bars_td.dat", bars(64, 48).events, 64, 48)
    >>> len(astw.read(path)), astw.read(path).format
    (20160, 'dat')
    """
    fields = getattr(getattr(events, "dtype", None), "names", None) or ()
    if not isinstance(events, np.ndarray) or not {"x", "y", "t", "p"} <= set(fields):
        got = getattr(events, "dtype", type(events).__name__)
        raise TypeError(f"events must be a structured array with fields x, y, t, p (EVENT_DTYPE), got {got}")
    width, height = _astw._pixels("width", width), _astw._pixels("height", height)
    if not (width <= 1 << 14 and height <= 1 << 14):
        raise ValueError(f"DAT holds sensors of up to 16384 x 16384 pixels, not {width} x {height}")
    t, x, y = (events[name].astype(np.int64) for name in ("t", "x", "y"))
    if len(t) and (t.min() < 0 or t.max() >= 1 << 32):
        raise ValueError("DAT holds timestamps 0 <= t < 2^32 µs; shift or cut the events first")
    if len(t) and (min(x.min(), y.min()) < 0 or x.max() >= width or y.max() >= height):
        raise ValueError(f"an event lies outside the {width} x {height} sensor; give the sensor's size")
    if np.any(np.diff(t) < 0):
        raise ValueError("events must be in time order; sort them by t (np.argsort(t, kind='stable'))")
    # p > 0 is ON (1), anything else OFF, as everywhere in astw: -1/+1 polarities included.
    words = x.astype("<u4") | (y.astype("<u4") << 14) | ((events["p"] > 0).astype("<u4") << 28)
    header = f"% Data file containing Event2D events.\n% Width {width}\n% Height {height}\n".encode()
    path = Path(path)
    path.write_bytes(header + b"\x00\x08" + np.stack([t.astype("<u4"), words], 1).tobytes())
    return path


def detection_dataset(
    root: str | os.PathLike[str],
    dataset: str = "gen1",
    *,
    per_split: int = 1,
    duration: int = 1_100_000,
    seed: int = 0,
) -> Path:
    """A generated detection dataset laid out as Gen1 (``dataset="gen1"``, 304 x 240) or 1Mpx
    (``"gen4"``, 1280 x 720) is on disk, to try ``astw.preprocess`` without the real one:
    ``per_split`` sequences in each of ``train/``, ``val/`` and ``test/``, each a recording
    ``NAME_td.dat`` of two bars with background noise (``duration`` µs) beside its boxes
    ``NAME_bbox.npy`` (Prophesee's layout), one box per bar at every label time (two, with
    the bar's track id, while it wraps round the sensor's edge; gen1 every 50 ms, gen4 at 60
    Hz, from 100 ms on; class 0 for the slow bar, 2 for the fast one).

    >>> root = detection_dataset("gen1_demo", "gen1", duration=400_000)
    >>> sorted(path.name for path in (root / "val").iterdir())
    ['val_0_bbox.npy', 'val_0_td.dat']
    >>> np.load(root / "val" / "val_0_bbox.npy")[["t", "x", "w", "class_id"]][:2].tolist()
    [(100000, 223.0, 25.0, 0), (100000, 146.0, 25.0, 2)]
    """
    from .rvt import LABEL_DTYPE, SIZES, SPLITS

    if dataset not in SIZES:
        raise ValueError(f"dataset must be 'gen1' or 'gen4', got {dataset!r}")
    per_split = _astw._count("per_split", per_split)
    if not 100_000 < _astw._count("duration", duration) < 1 << 32:
        raise ValueError(f"duration must be over 100 ms and under 2^32 µs (the DAT clock), got {duration}")
    _seed(seed, optional=False)
    height, width = SIZES[dataset]
    period = 50_000 if dataset == "gen1" else 16_667
    root = Path(root)
    for split_index, split in enumerate(SPLITS):
        (root / split).mkdir(parents=True, exist_ok=True)
        for index in range(per_split):
            scene = bars(
                width,
                height,
                speeds=(width / 2, 4 * width),
                duration=duration,
                bar_width=max(12, width // 12),
                noise_rate=0.5,
                seed=seed * 1_000 + split_index * 100 + index,
            )
            name = f"{split}_{index}"
            write_dat(root / split / f"{name}_td.dat", scene.events, width, height)
            boxes = [
                (t, x, lane.top, w, lane.bottom - lane.top, 2 * track, 1.0, track)
                for t in range(100_000, duration, period)
                for track, lane in enumerate(scene.lanes)
                for x, w in lane.boxes_at(t, width)
            ]
            np.save(root / split / f"{name}_bbox.npy", np.array(boxes, LABEL_DTYPE))
    return root


def summarize(seed: int = 7) -> str:
    """The README's quickstart: ASTW on a two-speed scene (a bar at 4000 px/s, one at 200 px/s,
    with noise, on a 128 x 96 sensor), summarized as a table of each lane's median lookback.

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
