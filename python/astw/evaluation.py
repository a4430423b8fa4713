"""Does ASTW help? Window quality of ASTW (the paper's rule and the closed loop) against fixed,
global, event-count and mixed windows.

Per strategy, on the same events: the mean patch entropy of the binary frame (what ASTW
maximizes), the share of active patches with occupancy in [0.3, 0.7], window overlap (windows
each event appears in), windows per second and events per window; on synthetic scenes with
ground truth also each object's motion blur and events per window; and how hot pixels change
the clock. ``evaluate`` writes ``report.md`` (with a summary table across the recordings) and
plots.

>>> events = astw.synthetic.bars(160, 120, duration=100_000, noise_rate=1.0).events
>>> cfg = astw.Config(width=160, height=120)
>>> closed_loop = quality(events, cfg, cfg.replace(controller="occupancy")).entropy
>>> fixed = [quality(events, cfg, astw.Config.fixed(160, 120, w)).entropy for w in (1_000, 10_000, 50_000)]
>>> round(closed_loop, 3), round(max(fixed), 3)
(0.762, 0.503)
"""

from __future__ import annotations

import dataclasses
import inspect
import math
import os
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from . import _astw
from ._astw import EVENT_DTYPE, Config
from ._io import read
from ._outputs import as_text, folder_to_write, whole
from ._partition import partition
from .synthetic import Scene, bars

#: Fixed windows compared, in microseconds.
FIXED_WINDOWS = (1_000, 5_000, 10_000, 20_000, 50_000)
#: Events per window of the fixed-count strategy.
EVENT_COUNT = 50_000
#: Metavision's mixed slicing compared: this many events or this long, whichever comes first.
MIXED = (20_000, 10_000)


@dataclasses.dataclass(frozen=True)
class Slice:
    """One window of any strategy: its end, its events (stream indices) and, per patch, how far
    it looks back (a full grid; fixed strategies look back the same everywhere)."""

    t_end: int
    indices: np.ndarray
    lookback: np.ndarray
    #: The side of the patches ``lookback`` is given for.
    patch_size: int


def binary_entropy(q: np.ndarray) -> np.ndarray:
    """H(q) in bits, with H(0) = H(1) = 0.

    >>> binary_entropy(np.array([0.0, 0.25, 0.5, 1.0])).round(4).tolist()
    [0.0, 0.8113, 1.0, 0.0]
    """
    q = np.asarray(q, dtype=np.float64)
    inner = (q > 0) & (q < 1)
    h = np.zeros_like(q)
    qi = q[inner]
    h[inner] = -qi * np.log2(qi) - (1 - qi) * np.log2(1 - qi)
    return h


def patch_occupancy(x: np.ndarray, y: np.ndarray, width: int, height: int, patch_size: int) -> np.ndarray:
    """Per patch, the share of its pixels that hold at least one of the events (x, y); patches
    with no event are NaN. Edge patches count their own (smaller) number of pixels.

    >>> patch_occupancy(np.array([0, 1]), np.array([0, 0]), 4, 2, 2).tolist()
    [0.5, nan]
    """
    s = patch_size
    rows, cols = -(-height // s), -(-width // s)
    pixels = np.unique(y.astype(np.int64) * width + x.astype(np.int64))
    py, px = pixels // width // s, pixels % width // s
    occupied = np.bincount(py * cols + px, minlength=rows * cols).astype(np.float64)
    heights = np.minimum(s, height - np.arange(rows) * s)
    widths = np.minimum(s, width - np.arange(cols) * s)
    area = np.outer(heights, widths).ravel()
    q: np.ndarray = occupied / area
    q[occupied == 0] = np.nan
    return q


def astw_slices(events: np.ndarray, config: Config) -> Iterator[Slice]:
    for window in partition(events, config):
        yield Slice(window.t_end, window.indices, window.lookback, config.patch_size)


def count_slices(events: np.ndarray, config: Config, count: int = EVENT_COUNT) -> Iterator[Slice]:
    """Windows of ``count`` consecutive events (the last may be shorter)."""
    t = events["t"]
    for start in range(0, len(events), count):
        stop = min(start + count, len(events))
        span = int(t[stop - 1] - t[start]) + 1
        yield Slice(
            int(t[stop - 1]) + 1,
            np.arange(start, stop),
            np.full(config.grid, span, dtype=np.int64),
            config.patch_size,
        )


def strategies(config: Config) -> dict[str, Any]:
    """The compared strategies: name -> Config (or "count" for fixed event counts)."""
    named: dict[str, Any] = {"ASTW": config, "ASTW closed loop": config.replace(controller="occupancy")}
    for window in FIXED_WINDOWS:
        named[f"fixed {window // 1000} ms"] = Config.fixed(
            config.width, config.height, window, patch_size=config.patch_size
        )
    named["global adaptive"] = Config.global_adaptive(
        config.width,
        config.height,
        gamma=config.gamma,
        t_ref=config.t_ref,
        dt_min=config.dt_min,
        dt_max=config.dt_max,
    )
    named[f"fixed {EVENT_COUNT:,} events"] = "count"
    count, window = MIXED
    named[f"mixed: {count:,} events or {window // 1000} ms"] = Config.mixed(
        config.width, config.height, count, window, patch_size=config.patch_size
    )
    named["ASTW kernel=1"] = config.replace(kernel=1)
    named["ASTW alpha=1"] = config.replace(alpha=1.0)
    return named


def slices_of(events: np.ndarray, config: Config, strategy: Any) -> Iterator[Slice]:
    return count_slices(events, config) if strategy == "count" else astw_slices(events, strategy)


@dataclasses.dataclass
class Quality:
    windows: int = 0
    per_second: float = 0.0
    events_median: float = 0.0
    events_p90: float = 0.0
    overlap: float = 0.0
    entropy: float = 0.0
    balanced: float = 0.0


def window_entropy(events: np.ndarray, indices: np.ndarray, config: Config) -> tuple[float, float] | None:
    """(mean H(q) over the active patches, share of them with q in [0.3, 0.7]) of one window's
    binary frame, patches of ``config.patch_size``; None for a window without events."""
    if not len(indices):
        return None
    q = patch_occupancy(
        events["x"][indices], events["y"][indices], config.width, config.height, config.patch_size
    )
    q = q[~np.isnan(q)]
    return float(binary_entropy(q).mean()), float(((q >= 0.3) & (q <= 0.7)).mean())


def quality(events: np.ndarray, config: Config, strategy: Any) -> Quality:
    """The quality figures of one strategy on ``events`` (entropy on ``config``'s patches)."""
    counts, entropies, balanced = [], [], []
    for piece in slices_of(events, config, strategy):
        counts.append(len(piece.indices))
        figures = window_entropy(events, piece.indices, config)
        if figures is not None:
            entropies.append(figures[0])
            balanced.append(figures[1])
    seconds = max(int(events["t"][-1] - events["t"][0]), 1) / 1e6 if len(events) else 1.0
    return Quality(
        windows=len(counts),
        per_second=len(counts) / seconds,
        events_median=float(np.median(counts)) if counts else 0.0,
        events_p90=float(np.percentile(counts, 90)) if counts else 0.0,
        overlap=float(np.sum(counts)) / max(len(events), 1),
        entropy=float(np.mean(entropies)) if entropies else 0.0,
        balanced=float(np.mean(balanced)) if balanced else 0.0,
    )


def object_figures(scene: Scene, config: Config, strategy: Any) -> dict[float, tuple[float, float]]:
    """Per object speed: (mean motion blur in px = speed x the mean lookback of the patches its
    events fall in, mean events of the object per window), over windows holding the object."""
    events = scene.events
    out = {}
    for index, lane in enumerate(scene.lanes):
        blurs, counts = [], []
        for piece in slices_of(events, config, strategy):
            mine = piece.indices[scene.object[piece.indices] == index]
            if not len(mine):
                continue
            s = piece.patch_size
            lookback = piece.lookback[events["y"][mine] // s, events["x"][mine] // s]
            blurs.append(lane.speed * float(lookback.mean()) / 1e6)
            counts.append(len(mine))
        out[lane.speed] = (float(np.mean(blurs)) if blurs else 0.0, float(np.mean(counts)) if counts else 0.0)
    return out


def with_hot_pixels(scene: Scene, pixels: int = 3, rate: float = 5_000.0, seed: int = 0) -> np.ndarray:
    """The scene's events plus ``pixels`` hot pixels firing at ``rate`` events per second."""
    rng = np.random.default_rng(seed)
    t0, t1 = int(scene.events["t"][0]), int(scene.events["t"][-1])
    extra = []
    for _ in range(pixels):
        n = int(rate * (t1 - t0) / 1e6)
        hot = np.zeros(n, dtype=EVENT_DTYPE)
        hot["x"], hot["y"] = rng.integers(0, scene.width), rng.integers(0, scene.height)
        hot["t"] = np.sort(rng.integers(t0, t1 + 1, n))
        hot["p"] = 1
        extra.append(hot)
    merged = np.concatenate([scene.events, *extra])
    return merged[np.argsort(merged["t"], kind="stable")]


def clock_figures(events: np.ndarray, config: Config) -> tuple[int, float, float]:
    """(minimum step, median step, overlap) of ASTW's clock on ``events``; steps from the
    second window on (the first is always dt_min after the start)."""
    steps, selected = [], 0
    for window in partition(events, config):
        if window.index:
            steps.append(window.t_end - window.t_prev)
        selected += len(window.indices)
    steps = steps or [config.dt_min]
    return int(min(steps)), float(np.median(steps)), selected / max(len(events), 1)


def synthetic_scene(seed: int = 3) -> Scene:
    """Objects at 20, 200 and 2000 px/s in one 160 x 120 view, with background noise."""
    return bars(160, 120, speeds=(20.0, 200.0, 2000.0), duration=1_000_000, noise_rate=2.0, seed=seed)


def _table(rows: dict[str, Quality]) -> list[str]:
    lines = [
        "| strategy | windows | windows/s | events/window (median, p90) | overlap | entropy (bits) "
        "| q in [0.3, 0.7] |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for name, q in rows.items():
        lines.append(
            f"| {name} | {q.windows:,} | {q.per_second:,.1f} | {q.events_median:,.0f}, {q.events_p90:,.0f} | "
            f"{q.overlap:.2f} | {q.entropy:.3f} | {q.balanced:.1%} |"
        )
    return lines


def _plots(events: np.ndarray, config: Config, name: str, rows: dict[str, Quality], out: Path) -> list[str]:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return []
    stem = "".join(c if c.isalnum() else "_" for c in name)
    files = []
    windows = list(partition(events, config))
    picks = [windows[i] for i in np.linspace(0, len(windows) - 1, min(8, len(windows))).astype(int)]
    # Two rows of four (or one row for fewer), each panel the sensor's shape, no margins left.
    columns = min(4, len(picks))
    panel_rows = -(-len(picks) // columns)
    aspect = config.height / config.width
    fig, axes = plt.subplots(
        panel_rows,
        columns,
        figsize=(2.4 * columns + 0.8, 2.4 * aspect * panel_rows + 0.35 * panel_rows),
        squeeze=False,
        layout="constrained",
    )
    for ax in axes.ravel():
        ax.set_axis_off()
    start = int(events["t"][0])
    for ax, window in zip(axes.ravel(), picks):
        image = ax.imshow(
            window.lookback / 1000, cmap="turbo", vmin=config.dt_min / 1000, vmax=config.dt_max / 1000
        )
        ax.set_title(f"+{(window.t_end - start) / 1000:.1f} ms", fontsize=8)
    fig.colorbar(image, ax=axes.ravel().tolist(), label="lookback (ms)", shrink=0.9)
    files.append(f"{stem}_lookback.png")
    with whole(out / files[-1]) as file:
        fig.savefig(file, format="png", dpi=110, bbox_inches="tight", pad_inches=0.05)
    plt.close(fig)
    instant = int(events["t"][0] + (events["t"][-1] - events["t"][0]) * 0.5)
    named = strategies(config)
    columns = 5
    rows_ = -(-len(named) // columns)
    aspect = config.height / config.width
    fig, axes = plt.subplots(
        rows_, columns, figsize=(2.6 * columns, 2.6 * aspect * rows_ + 0.4 * rows_), squeeze=False
    )
    for ax in axes.ravel():
        ax.set_axis_off()
    for ax, (label, strategy) in zip(axes.ravel(), named.items()):
        frame = np.zeros((config.height, config.width))
        for piece in slices_of(events, config, strategy):
            if piece.t_end > instant:
                frame[events["y"][piece.indices], events["x"][piece.indices]] = 1
                break
        ax.imshow(frame, cmap="gray")
        ax.set_title(label, fontsize=8)
    moment = (instant - int(events["t"][0])) / 1000
    fig.suptitle(f"binary frame of the window covering the first event + {moment:.1f} ms", fontsize=9)
    fig.tight_layout()
    files.append(f"{stem}_frames.png")
    with whole(out / files[-1]) as file:
        fig.savefig(file, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(7, 3))
    ax.bar(list(rows), [q.entropy for q in rows.values()], color=["C3"] + ["C0"] * (len(rows) - 1))
    ax.set_ylabel("mean patch entropy (bits)")
    ax.tick_params(axis="x", labelrotation=45, labelsize=7)
    fig.tight_layout()
    files.append(f"{stem}_entropy.png")
    with whole(out / files[-1]) as file:
        fig.savefig(file, format="png", dpi=110)
    plt.close(fig)
    return files


def _shown(items: Any, progress: bool, name: str) -> Any:
    """``items``, with a progress bar over them when asked for (the CLI's)."""
    if not progress:
        return items
    from tqdm import tqdm

    return tqdm(list(items), desc=name, unit="strategy")


def _read_options(given: Any) -> dict[str, Any]:
    """``read_options=`` as :func:`astw.read` takes them, refused before any work: a mapping
    of its own keywords, each by its rule."""
    keywords = [name for name in inspect.signature(read).parameters if name != "path"]
    if given is not None and not isinstance(given, Mapping):
        raise TypeError(
            f"read_options must be a dict of astw.read's keywords ({', '.join(keywords)}), got {given!r}"
        )
    options = dict(given or {})
    for name in options:
        if name not in keywords:
            raise TypeError(f"read_options has no {name!r}; astw.read takes {', '.join(keywords)}")
    _astw.check_options(**options)
    return options


def evaluate(
    inputs: Sequence[str | Path] | str | Path,
    output: str | Path,
    config: Config | None = None,
    *,
    synthetic: bool = True,
    read_options: dict[str, Any] | None = None,
    progress: bool = False,
    cleaning: Any = None,
) -> dict[str, Any]:
    """Compares the strategies on each input (a path or a list of paths) and on the synthetic
    scene, writes ``output/report.md`` and the plots, and returns the figures by recording
    name (by path where two share a name).

    ``config``: the ASTW config (its patch size is used for every strategy's entropy); the
    sensor size is taken from each input, the other parameters from ``config`` (defaults if None).
    ``cleaning(events, width, height)``: filters applied to each recording first (the CLI's
    ``--hot-pixels``, ``--refractory``, ``--denoise``).

    >>> np.save("scene.npy", astw.synthetic.bars(160, 120, duration=100_000, noise_rate=1.0).events)
    >>> sensor = {"width": 160, "height": 120}
    >>> figures = evaluate(["scene.npy"], "report", read_options=sensor, synthetic=False)
    >>> rows = figures["scene.npy"]
    >>> round(rows["ASTW closed loop"].entropy, 3), rows["fixed 1 ms"].windows
    (0.762, 100)
    >>> sorted(path.name for path in Path("report").iterdir())
    ['report.md', 'scene_npy_entropy.png', 'scene_npy_frames.png', 'scene_npy_lookback.png']
    """
    if isinstance(inputs, (str, bytes, os.PathLike)):
        inputs = [inputs]  # one recording, not the characters of its path
    if not inputs and not synthetic:
        raise ValueError("nothing to evaluate: give recordings, or keep the generated scene (synthetic=True)")
    if config is not None and not isinstance(config, Config):
        raise TypeError(f"config must be an astw.Config (or None for the defaults), got {config!r}")
    if cleaning is not None and not callable(cleaning):
        raise TypeError(f"cleaning must be a function (events, width, height) -> events, got {cleaning!r}")
    options = _read_options(read_options)
    names = [as_text(Path(os.fsdecode(source)).name) for source in inputs]
    # Recordings of one name in different folders are reported by their paths, not merged.
    names = [as_text(os.fsdecode(s)) if names.count(n) > 1 else n for s, n in zip(inputs, names)]
    out = Path(output)
    folder_to_write(out, "the report (report.md and plots)")
    base = config or Config(width=1, height=1)
    results: dict[str, Any] = {}
    lines = ["# ASTW against fixed, global, event-count and mixed windows", ""]
    for source, name in zip(inputs, names):
        recording = read(source, **options)
        if cleaning is not None:
            recording = dataclasses.replace(
                recording, events=cleaning(recording.events, recording.width, recording.height)
            )
        if not len(recording.events):
            kept = " after cleaning" if cleaning is not None else ""
            raise ValueError(f"{source}: no events{kept}, so no windows to compare; leave it out")
        cfg = base.replace(width=recording.width, height=recording.height)
        rows = {
            label: quality(recording.events, cfg, strategy)
            for label, strategy in _shown(strategies(cfg).items(), progress, name)
        }
        if cleaning is None:
            rows.update(filtered_rows(recording.events, cfg))
        results[name] = rows
        lines += [
            f"## {name}",
            "",
            f"{len(recording.events):,} events, {recording.width} x {recording.height}, ASTW {cfg}",
            "",
            *_table(rows),
            "",
        ]
        out.mkdir(parents=True, exist_ok=True)  # once a recording is read: a refused first one leaves nothing
        lines += [f"![{p}]({p})" for p in _plots(recording.events, cfg, name, rows, out)] + [""]
    if synthetic:
        scene = synthetic_scene()
        cfg = base.replace(width=scene.width, height=scene.height)
        named = strategies(cfg)
        rows = {
            label: quality(scene.events, cfg, strategy)
            for label, strategy in _shown(named.items(), progress, "synthetic scene")
        }
        rows.update(filtered_rows(scene.events, cfg))
        objects = {label: object_figures(scene, cfg, strategy) for label, strategy in named.items()}
        results["synthetic"] = {"quality": rows, "objects": objects}
        speeds = [lane.speed for lane in scene.lanes]
        lines += [
            "## Synthetic scene: bars at 20, 200 and 2000 px/s with noise",
            "",
            *_table(rows),
            "",
            "Motion blur (px) and events per window of each object:",
            "",
            "| strategy | "
            + " | ".join(f"blur @ {v:.0f} px/s" for v in speeds)
            + " | "
            + " | ".join(f"events @ {v:.0f} px/s" for v in speeds)
            + " | spread of blur (max/min) |",
            "|---|" + "---:|" * (2 * len(speeds) + 1),
        ]
        for label, figures in objects.items():
            blur = [figures[v][0] for v in speeds]
            count = [figures[v][1] for v in speeds]
            spread = max(blur) / min(blur) if min(blur) > 0 else math.inf
            lines.append(
                f"| {label} | "
                + " | ".join(f"{b:.1f}" for b in blur)
                + " | "
                + " | ".join(f"{c:,.0f}" for c in count)
                + f" | {spread:.1f} |"
            )
        from .filters import HotPixels

        clean = clock_figures(scene.events, cfg)
        noisy_events = with_hot_pixels(scene)
        noisy = clock_figures(noisy_events, cfg)
        filtered = clock_figures(HotPixels(scene.width, scene.height).apply(noisy_events), cfg)
        results["synthetic"]["clock"] = {
            "clean": clean,
            "hot pixels": noisy,
            "hot pixels, filtered": filtered,
        }
        lines += [
            "",
            "### Hot pixels",
            "",
            "| events | minimum step (µs) | median step (µs) | overlap |",
            "|---|---:|---:|---:|",
            f"| scene | {clean[0]:,} | {clean[1]:,.0f} | {clean[2]:.2f} |",
            f"| scene + 3 hot pixels at 5 kHz | {noisy[0]:,} | {noisy[1]:,.0f} | {noisy[2]:.2f} |",
            f"| the same through astw.filters.HotPixels | {filtered[0]:,} | {filtered[1]:,.0f} | "
            f"{filtered[2]:.2f} |",
            "",
        ]
        if noisy[1] <= cfg.dt_min:
            lines.append(
                f"**The hot pixels drag the whole clock to dt_min ({cfg.dt_min} µs): every patch is "
                "re-windowed at the hot pixels' pace, and overlap grows accordingly.**"
            )
        else:
            lines.append(
                f"The hot pixels do not pin the clock to dt_min ({cfg.dt_min} µs); the median step "
                f"changes from {clean[1]:,.0f} to {noisy[1]:,.0f} µs."
            )
        lines.append("")
    lines[2:2] = summary_table(results) + [""]
    out.mkdir(parents=True, exist_ok=True)
    with whole(out / "report.md") as file:
        file.write("\n".join(lines).encode())
    return results


#: The strategies filtered events are also compared with.
FILTERED = ("ASTW", "ASTW closed loop")


def filtered_rows(events: np.ndarray, config: Config) -> dict[str, Quality]:
    """The quality of the ASTW strategies on ``events`` through ``astw.filters.HotPixels``
    (with its defaults), as extra rows."""
    from .filters import HotPixels

    cleaned = HotPixels(config.width, config.height).apply(events)
    named = strategies(config)
    return {f"{label}, hot pixels filtered": quality(cleaned, config, named[label]) for label in FILTERED}


def summary_table(results: dict[str, Any]) -> list[str]:
    """Mean patch entropy (bits) of every strategy (rows) on every recording (columns), the
    best of each column in bold.

    >>> rows = {"ASTW": Quality(entropy=0.6), "fixed 1 ms": Quality(entropy=0.5)}
    >>> for line in summary_table({"a.raw": rows}):
    ...     print(line)
    Mean patch entropy of the binary frame (bits; the best of each column in bold):
    <BLANKLINE>
    | strategy | a.raw |
    |---|---:|
    | ASTW | **0.600** |
    | fixed 1 ms | 0.500 |
    """
    columns = {name: rows.get("quality", rows) for name, rows in results.items()}
    strategies_ = list(dict.fromkeys(label for rows in columns.values() for label in rows))
    best = {name: max(q.entropy for q in rows.values()) for name, rows in columns.items()}
    lines = [
        "| strategy | " + " | ".join(columns) + " |",
        "|---|" + "---:|" * len(columns),
    ]
    for label in strategies_:
        cells = []
        for name, rows in columns.items():
            q = rows.get(label)
            text = "" if q is None else f"{q.entropy:.3f}"
            cells.append(f"**{text}**" if q is not None and q.entropy == best[name] else text)
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return ["Mean patch entropy of the binary frame (bits; the best of each column in bold):", "", *lines]
