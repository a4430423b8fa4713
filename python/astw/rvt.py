"""A detection dataset on disk to RVT-ready inputs: ``astw.preprocess`` and ``astw preprocess``.

The Gen1 (304 x 240) and 1Mpx (gen4, 1280 x 720) automotive datasets hold, in ``train/``,
``val/`` and ``test/``, recordings (``NAME_td.dat``, or RVT's and 1Mpx's HDF5
``NAME_td.dat.h5`` / ``NAME_td.h5``) beside their boxes (``NAME_bbox.npy``). This module
writes, per sequence, the layout RVT's loaders read unchanged::

    OUT/SPLIT/NAME/labels_v2/labels.npz                  labels, objframe_idx_2_label_idx
    OUT/SPLIT/NAME/labels_v2/timestamps_us.npy           one per label frame
    OUT/SPLIT/NAME/event_representations_v2/REPR/event_representations[_ds2_nearest].h5
    OUT/SPLIT/NAME/event_representations_v2/REPR/timestamps_us.npy
    OUT/SPLIT/NAME/event_representations_v2/REPR/objframe_idx_2_repr_idx.npy

with RVT's label rules (the filters of its ``filter_gen1.yaml`` / ``filter_gen4.yaml``, the
label frames on the 250 ms or 30/60 Hz base with 2 ms of jitter, representations every 50 ms
aligned to them), stated in ``docs/algorithm.md``. ``REPR`` is ``astw`` (the latest ASTW window
at or before each representation time, as a per-patch stacked histogram) or ``fixed`` (RVT's
own 50 ms stacked histogram, bit for bit), uint8, one frame per HDF5 chunk, Blosc-compressed
as RVT writes it.

>>> root = astw.synthetic.detection_dataset("gen1_demo", "gen1", duration=400_000)  # or your Gen1 copy
>>> print(astw.preprocess(root, "gen1_astw", dataset="gen1", workers=1))  # doctest: +ELLIPSIS
3 sequences written (436,903 events, ... Mev/s per worker), 0 already complete with these settings, ...
>>> sorted(path.name for path in Path("gen1_astw/val/val_0").rglob("*.h5"))
['event_representations.h5']
"""

from __future__ import annotations

import dataclasses
import os
import time
import uuid
import zlib
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from . import _astw
from ._astw import Config, __version__
from ._frames import FrameStream, rvt_stacked_histogram
from ._io import stream
from ._outputs import (
    SETTINGS,
    commit,
    folder_to_write,
    hdf5_partial,
    remove_partials,
    settings_of,
    temporary,
    whole,
    written_settings,
)
from ._readers import load_npy
from ._workers import each

SPLITS = ("train", "val", "test")
#: (height, width) of each dataset's sensor.
SIZES = {"gen1": (240, 304), "gen4": (720, 1280)}
#: Sequences RVT leaves out, since filtering removes every label of them.
IGNORED = {
    "gen1": (
        "17-04-06_09-57-37_6344500000_6404500000",
        "17-04-13_19-17-27_976500000_1036500000",
        "17-04-06_15-14-36_1159500000_1219500000",
        "17-04-11_15-13-23_122500000_182500000",
    ),
    "gen4": (),
}
#: RVT's filter configs: (Prophesee's box filter, the faulty huge box filter on train).
FILTERS = {"gen1": (True, True), "gen4": (False, True)}
#: RVT's representation: 10 bins, counts clipped at 10, a window of 50 ms every 50 ms.
BINS, CUTOFF, STEP_US, WINDOW_US = 10, 10, 50_000, 50_000
#: Label frames are taken from the first label at or after this time.
ALIGN_US = 100_000
#: Jitter a label time may have around the base step and still start a label frame.
JITTER_US = 2_000
#: RVT's Blosc filter: zstd, level 1, byte shuffle (its ``_blosc_opts``).
BLOSC = {"compression": 32001, "compression_opts": (0, 0, 0, 0, 1, 1, 5), "shuffle": False}


#: The boxes of Gen1's and 1Mpx's ``NAME_bbox.npy`` files (Prophesee's layout, which RVT reads).
LABEL_DTYPE = np.dtype(
    [
        ("t", "<u8"),
        ("x", "<f4"),
        ("y", "<f4"),
        ("w", "<f4"),
        ("h", "<f4"),
        ("class_id", "u1"),
        ("class_confidence", "<f4"),
        ("track_id", "<u4"),
    ]
)


class NoLabels(Exception):
    """Filtering removed every label of a sequence: RVT drops it."""


def filter_labels(labels: np.ndarray, split: str, dataset: str) -> np.ndarray:
    """RVT's label filters, in its order: gen4 keeps pedestrians, two-wheelers and cars
    (``class_id <= 2``); boxes are cropped to the field of view and flat ones dropped; then
    Prophesee's size filter (gen1: diagonal >= 30 and sides >= 10; gen4 by RVT's config: the
    conservative sides >= 5 instead), and on ``train`` boxes wider than 9/10 of the sensor go.

    >>> root = astw.synthetic.detection_dataset("gen1_demo", "gen1", duration=400_000)
    >>> boxes = np.load(root / "train" / "train_0_bbox.npy")
    >>> len(boxes), len(filter_labels(boxes, "train", "gen1"))  # a wrapping bar's 7 px piece goes
    (13, 12)
    """
    height, width = SIZES[dataset]
    prophesee, faulty = FILTERS[dataset]
    labels = labels.copy()
    if dataset == "gen4":
        labels = labels[labels["class_id"] <= 2]
    left, top = labels["x"], labels["y"]
    right, bottom = left + labels["w"], top + labels["h"]
    left, right = np.clip(left, 0, width - 1), np.clip(right, 0, width - 1)
    top, bottom = np.clip(top, 0, height - 1), np.clip(bottom, 0, height - 1)
    labels["x"], labels["y"], labels["w"], labels["h"] = left, top, right - left, bottom - top
    labels = labels[(labels["w"] > 0) & (labels["h"] > 0)]
    w, h = labels["w"], labels["h"]
    if prophesee:
        diagonal, side = (60, 20) if dataset == "gen4" else (30, 10)
        labels = labels[(w**2 + h**2 >= diagonal**2) & (w >= side) & (h >= side)]
    else:
        labels = labels[(w >= 5) & (h >= 5)]
    if split == "train" and faulty:
        labels = labels[labels["w"] <= (9 * width) // 10]
    return labels


def base_step_us(unique_times: np.ndarray, dataset: str) -> int:
    """The step label frames lie on: 250 ms for gen1; for gen4, 6 or 3 label periods (about
    100 ms) of its 60 or 30 Hz labels.

    >>> base_step_us(np.arange(1, 100) * 16_667, "gen4")
    100002
    """
    if dataset == "gen1":
        return 250_000
    median = float(np.median(np.diff(unique_times)))
    hz = int(np.rint(10**6 / median))
    if hz not in (30, 60):
        raise ValueError(f"gen4 labels come at 30 or 60 Hz, these at {hz} Hz (median step {median} µs)")
    return int(6 * median if hz == 60 else 3 * median)


@dataclasses.dataclass
class LabelFrames:
    """One sequence's labels as RVT stores them."""

    labels: np.ndarray  # the kept labels, frame after frame
    objframe_idx_2_label_idx: np.ndarray  # first label of each frame
    frame_times: np.ndarray  # one per label frame (µs)
    repr_times: np.ndarray  # end of each representation (µs)
    objframe_idx_2_repr_idx: np.ndarray  # the representation ending at each label frame


def label_frames(labels: np.ndarray, split: str, dataset: str) -> LabelFrames:
    """RVT's label frames of one sequence's boxes and the representation times around them.

    Label frames start at the first label time at or after 100 ms; a later label time starts
    another when it lies within 2 ms of a whole number of base steps after the last frame.
    Representations end every 50 ms: back from the first frame (without it and without the
    earliest), then ``2 * steps`` evenly between consecutive frames (integer-truncated), the
    last frame included. Raises :class:`NoLabels` when filtering keeps no label.

    >>> root = astw.synthetic.detection_dataset("gen1_demo", "gen1", duration=400_000)
    >>> frames = label_frames(np.load(root / "val" / "val_0_bbox.npy"), "val", "gen1")
    >>> frames.frame_times.tolist(), frames.repr_times.tolist()
    ([100000, 350000], [100000, 225000, 350000])
    >>> bool(np.array_equal(frames.repr_times[frames.objframe_idx_2_repr_idx], frames.frame_times))
    True
    """
    if len(labels) == 0:
        raise NoLabels
    labels = filter_labels(labels, split, dataset)
    if labels.size == 0:
        raise NoLabels
    # Each frame's boxes are found by bisection over the times: a file not in time order
    # (Prophesee's are) would lose them. Stable, so a sorted file's order is kept.
    labels = labels[np.argsort(labels["t"], kind="stable")]
    unique = np.unique(np.asarray(labels["t"], dtype="int64"))
    base = base_step_us(unique, dataset)
    first = int(np.searchsorted(unique, ALIGN_US, side="left"))
    if first == len(unique):
        raise ValueError(f"no label at or after {ALIGN_US} µs, where RVT's label frames start")
    frames, steps = [unique[first]], []
    for stamp in unique[first + 1 :]:
        difference = stamp - frames[-1]
        count = round(difference / base)
        if np.abs(difference - count * base) <= JITTER_US:
            if count <= 0:
                raise ValueError(f"label times {frames[-1]} and {stamp} are closer than the jitter allowed")
            frames.append(stamp)
            steps.append(count * (100_000 // STEP_US))
    frame_times = np.asarray(frames, dtype="int64")
    if len(frame_times) > 1 and np.diff(frame_times).min() <= 98_000:
        raise ValueError(
            f"label frames {np.diff(frame_times).min()} µs apart, closer than RVT allows (98 ms)"
        )
    begin = np.searchsorted(labels["t"], frame_times, side="left")
    end = np.searchsorted(labels["t"], frame_times, side="right")
    per_frame = [labels[a:b] for a, b in zip(begin, end)]
    repr_times: list[int] = list(reversed(range(int(frame_times[0]), 0, -STEP_US)))[1:-1]
    for index, (count, start, stop) in enumerate(zip(steps, frame_times[:-1], frame_times[1:])):
        edges = np.asarray(np.linspace(start, stop, count + 1), dtype="int64").tolist()
        repr_times.extend(edges if index == len(steps) - 1 else edges[:-1])
    if len(frame_times) == 1:
        repr_times.append(int(frame_times[0]))
    times = np.asarray(repr_times, dtype="int64")
    starts = np.cumsum([0] + [len(frame) for frame in per_frame[:-1]]).astype("int64")
    return LabelFrames(
        labels=np.concatenate(per_frame),
        objframe_idx_2_label_idx=starts,
        frame_times=frame_times,
        repr_times=times,
        objframe_idx_2_repr_idx=np.searchsorted(times, frame_times, side="left"),
    )


@dataclasses.dataclass(frozen=True)
class Sequence:
    """One recording with its labels, and where its outputs go."""

    split: str
    name: str
    recording: Path
    labels: Path


def sequences(root: Path, dataset: str) -> list[Sequence]:
    """The labelled recordings of each split, by name (RVT's ignored sequences left out):
    ``NAME_bbox.npy`` with ``NAME_td.dat.h5``, ``NAME_td.h5`` or ``NAME_td.dat``.

    >>> root = astw.synthetic.detection_dataset("gen1_demo", "gen1", duration=400_000)
    >>> [(s.split, s.name, s.recording.name) for s in sequences(root, "gen1")][:2]
    [('train', 'train_0', 'train_0_td.dat'), ('val', 'val_0', 'val_0_td.dat')]
    """
    if not root.is_dir():
        raise ValueError(
            f"{root}: {'not a folder' if root.exists() else 'no such folder'}; a {dataset} dataset is "
            "a folder of train/, val/ and test/"
        )
    found = []
    for split in SPLITS:
        folder = root / split
        if not folder.is_dir():
            raise ValueError(f"{root}: no {split}/ folder; a {dataset} dataset has train/, val/ and test/")
        for labels in sorted(folder.glob("*_bbox.npy")):
            name = labels.name[: -len("_bbox.npy")]
            if name in IGNORED[dataset]:
                continue
            candidates = [folder / f"{name}_td.dat.h5", folder / f"{name}_td.h5", folder / f"{name}_td.dat"]
            recording = next((path for path in candidates if path.is_file()), None)
            if recording is None:
                raise ValueError(
                    f"{labels}: no recording beside it ({', '.join(p.name for p in candidates)})"
                )
            found.append(Sequence(split, name, recording, labels))
    return found


def _shard(shard: Any) -> tuple[int, int]:
    """``shard=(i, n)`` as two whole numbers with ``0 <= i < n``, else an error saying so."""
    rule = "shard must be a pair (i, n) of whole numbers with 0 <= i < n"
    if not isinstance(shard, (tuple, list)) or len(shard) != 2:
        raise TypeError(f"{rule}, got {shard!r}")
    index, count = (_astw._integer("shard", part, "a pair of whole numbers (i, n)") for part in shard)
    if not 0 <= index < count:
        raise ValueError(f"{rule}, got {tuple(shard)}")
    return index, count


def shard_of(sequence: Sequence, shards: int) -> int:
    """A sequence's shard: stable across runs and machines, whatever else the dataset holds.

    >>> shard_of(Sequence("train", "a", Path("a_td.dat"), Path("a_bbox.npy")), 4)
    1
    """
    return zlib.crc32(f"{sequence.split}/{sequence.name}".encode()) % shards


@dataclasses.dataclass(frozen=True)
class Job:
    """What one sequence's task needs: picklable, for process pools and Dask workers."""

    sequence: Sequence
    out: Path
    dataset: str
    representation: str
    config: Config | None
    downsample: int
    #: The partitioner's threads: one per core for a run in this process alone, one where
    #: processes or Dask workers already take a sequence each (more would oversubscribe).
    threads: int | None = None
    #: Names the run's temporary files, so that an interrupted run removes its own.
    token: str | None = None


def representation_name(representation: str, config: Config | None) -> str:
    """The representation folder: RVT's own name for ``fixed``; for ``astw`` every parameter.

    >>> representation_name("fixed", None)
    'stacked_histogram_dt=50_nbins=10'
    """
    if representation == "fixed":
        return f"stacked_histogram_dt={WINDOW_US // 1000}_nbins={BINS}"
    assert config is not None
    c = config
    return (
        f"astw_stacked_histogram_nbins={BINS}_cutoff={CUTOFF}_patch={c.patch_size}_gamma={c.gamma:g}_"
        f"dtmin={c.dt_min}_dtmax={c.dt_max}_tref={c.t_ref}_alpha={c.alpha:g}_kernel={c.kernel}"
    )


def _frames(job: Job, times: np.ndarray, events: Iterable[np.ndarray]) -> Iterator[np.ndarray]:
    """Each representation's uint8 frame ``(2 * BINS, H, W)``, in time order, from the chunks
    of one recording: memory bounded by a chunk and one window, never the recording."""
    height, width = SIZES[job.dataset]
    if job.representation == "fixed":
        yield from _fixed_frames(times, events, height, width)
        return
    assert job.config is not None
    config = job.config.replace(width=width, height=height)
    # Times before the first tick (the clock starts at 0, the start of these recordings) have
    # no window yet: their frames are empty.
    early = int(np.searchsorted(times, config.dt_min, side="left"))
    for _ in range(early):
        yield np.zeros((2 * BINS, height, width), np.uint8)
    stream = FrameStream(
        config,
        "stacked_histogram",
        bins=BINS,
        cutoff=CUTOFF,
        t0=0,
        at=times[early:],
        dtype="uint8",
        threads=job.threads,
    )
    for chunk in events:
        for _, batch in stream.batches(chunk):
            yield from batch
    yield from stream.flush()[1]


def _fixed_frames(
    times: np.ndarray, events: Iterable[np.ndarray], height: int, width: int
) -> Iterator[np.ndarray]:
    """RVT's frames: the events with ``T - 50 ms <= t <= T`` for each time ``T``."""
    held = np.zeros(0, dtype=np.dtype([("x", "<u2"), ("y", "<u2"), ("t", "<i8"), ("p", "u1")]))
    chunks, done, index = iter(events), False, 0
    while index < len(times):
        end = times[index]
        while not done and (len(held) == 0 or held["t"][-1] <= end):
            chunk = next(chunks, None)
            if chunk is None:
                done = True
            else:
                held = np.concatenate([held, chunk])
        low = int(np.searchsorted(held["t"], end - WINDOW_US, side="left"))
        high = int(np.searchsorted(held["t"], end, side="right"))
        yield rvt_stacked_histogram(held[low:high], height, width, bins=BINS, cutoff=CUTOFF)
        index += 1
        if index < len(times):
            held = held[int(np.searchsorted(held["t"], times[index] - WINDOW_US, side="left")) :]


def _settings(job: Job) -> str:
    values = {
        "dataset": job.dataset,
        "representation": job.representation,
        "config": None if job.config is None else job.config.to_dict(),
        "downsample": job.downsample,
        "labels": [job.sequence.labels.stat().st_size, job.sequence.labels.stat().st_mtime_ns],
        "astw": __version__,
    }
    return settings_of(str(job.sequence.recording), values)


def process(job: Job) -> dict[str, Any]:
    """One sequence: its labels, representation times and frames, written as RVT's layout.
    Returns what was done (``status``: written, skipped, dropped), with counts and timings.

    >>> root = astw.synthetic.detection_dataset("gen1_demo", "gen1", duration=400_000)
    >>> job = Job(sequences(root, "gen1")[0], Path("out"), "gen1", "fixed", None, 1)
    >>> process(job)["status"], process(job)["status"]  # the second finds it written
    ('written', 'skipped')
    """
    sequence, started = job.sequence, time.perf_counter()
    summary: dict[str, Any] = {"sequence": f"{sequence.split}/{sequence.name}", "events": 0, "frames": 0}
    labels = load_npy(sequence.labels, "labels")
    try:
        frames = label_frames(labels, sequence.split, job.dataset)
    except NoLabels:
        return {**summary, "status": "dropped", "reason": "no labels after filtering (RVT drops it)"}
    except (ValueError, KeyError) as error:
        raise ValueError(f"{sequence.labels}: {error}") from None
    base = job.out / sequence.split / sequence.name
    labels_dir = base / "labels_v2"
    repr_dir = base / "event_representations_v2" / representation_name(job.representation, job.config)
    suffix = "_ds2_nearest" if job.downsample == 2 else ""
    target = repr_dir / f"event_representations{suffix}.h5"
    settings = _settings(job)
    if written_settings(target) == settings:
        return {**summary, "status": "skipped", "reason": "complete with these settings"}
    labels_dir.mkdir(parents=True, exist_ok=True)
    repr_dir.mkdir(parents=True, exist_ok=True)
    labels, starts = frames.labels, frames.objframe_idx_2_label_idx
    with whole(labels_dir / "labels.npz", job.token) as file:
        np.savez(file, labels=labels, objframe_idx_2_label_idx=starts)
    for folder, name, values in (
        (labels_dir, "timestamps_us.npy", frames.frame_times),
        (repr_dir, "timestamps_us.npy", frames.repr_times),
        (repr_dir, "objframe_idx_2_repr_idx.npy", frames.objframe_idx_2_repr_idx),
    ):
        with whole(folder / name, job.token) as file:
            np.save(file, values)
    height, width = SIZES[job.dataset]
    counted = _Counted(
        stream(str(sequence.recording), 200_000, monotonic="clamp", width=width, height=height)
    )
    made = _frames(job, frames.repr_times, counted)
    seconds_writing = _write(target, made, settings, job.downsample, len(frames.repr_times), job.token)
    elapsed = time.perf_counter() - started
    return {
        **summary,
        "status": "written",
        "events": counted.events,
        "frames": len(frames.repr_times),
        "seconds": elapsed,
        "writing_seconds": seconds_writing,
    }


class _Counted:
    """Chunks passed through, counted."""

    def __init__(self, chunks: Iterable[np.ndarray]) -> None:
        self.chunks, self.events = chunks, 0

    def __iter__(self) -> Iterator[np.ndarray]:
        for chunk in self.chunks:
            self.events += len(chunk)
            yield chunk


def _write(
    target: Path, frames: Iterator[np.ndarray], settings: str, downsample: int, count: int, token: str | None
) -> float:
    """Writes the frames as RVT's ``data`` dataset (downsampled by 2 as RVT's nearest-exact
    interpolation does: every second pixel from the second); returns the seconds spent
    writing. Written under a temporary name, read back, then renamed into place."""
    try:
        import hdf5plugin  # noqa: F401  (the Blosc filter)
    except ImportError:
        raise ImportError('preprocess writes Blosc-compressed HDF5: pip install "astw[hdf5]"') from None
    partial = temporary(target, token)
    writing, written = 0.0, 0
    try:
        with hdf5_partial(partial, target) as (out, refused):
            data = None
            for frame in frames:
                if downsample == 2:
                    frame = np.ascontiguousarray(frame[:, 1::2, 1::2])
                started = time.perf_counter()
                if data is None:
                    shape = (1, *frame.shape)
                    data = out.create_dataset(
                        "data", shape=(count, *frame.shape), chunks=shape, dtype="u1", **BLOSC
                    )
                data[written] = frame
                refused()
                written += 1
                writing += time.perf_counter() - started
            if written != count:
                raise ValueError(f"{target}: {written} frames made for {count} representation times")
            out.attrs[SETTINGS] = settings
            out.attrs["complete"] = True
        commit(partial, target)
    finally:
        partial.unlink(missing_ok=True)
    return writing


@dataclasses.dataclass
class Report:
    """What a preprocess run did, per sequence."""

    results: list[dict[str, Any]]
    failures: list[str]

    def __str__(self) -> str:
        by = {
            status: [r for r in self.results if r["status"] == status]
            for status in ("written", "skipped", "dropped")
        }
        events = sum(r["events"] for r in by["written"])
        seconds = sum(r.get("seconds", 0.0) for r in by["written"])
        rate = f", {events / seconds / 1e6:.2f} Mev/s per worker" if seconds else ""
        lines = [
            f"{len(by['written'])} sequences written ({events:,} events{rate}), {len(by['skipped'])} already "
            f"complete with these settings, {len(by['dropped'])} dropped as RVT drops them, "
            f"{len(self.failures)} failed"
        ]
        lines += [f"  dropped {r['sequence']}: {r['reason']}" for r in by["dropped"]]
        return "\n".join(lines)


def preprocess(
    root: str | os.PathLike[str],
    out: str | os.PathLike[str],
    *,
    dataset: str = "gen1",
    representation: str = "astw",
    config: Config | None = None,
    downsample: int | None = None,
    workers: int = 1,
    shard: tuple[int, int] | None = None,
    client: Any = None,
    progress: bool = False,
) -> Report:
    """Writes RVT's layout for every labelled recording of a Gen1 (``dataset="gen1"``) or
    1Mpx (``"gen4"``) dataset at ``root`` into ``out`` (see the module's doc).

    ``representation``: ``"astw"`` (with ``config``, default ``Config`` on the dataset's
    sensor) or ``"fixed"`` (RVT's 50 ms stacked histogram). ``downsample``: 2 writes RVT's
    ``_ds2_nearest`` file (RVT's default for gen4), 1 the full resolution (gen1's). Sequences
    run on ``workers`` processes, or on a ``dask.distributed.Client``; ``shard=(i, n)`` takes
    this run's share of a SLURM array (disjoint, covering, stable). A rerun skips sequences
    already written with the same settings and redoes the others; failures are listed in the
    report and do not stop the run.

    >>> root = astw.synthetic.detection_dataset("gen1_demo", "gen1", duration=400_000)
    >>> print(astw.preprocess(root, "out", dataset="gen1", representation="fixed", workers=2))
    ... # doctest: +ELLIPSIS
    3 sequences written (436,903 events, ... Mev/s per worker), 0 already complete with these settings, ...
    >>> print(astw.preprocess(root, "out", dataset="gen1", representation="fixed"))  # a rerun
    0 sequences written (0 events), 3 already complete with these settings, 0 dropped as RVT drops them, ...
    """
    if dataset not in SIZES:
        raise ValueError(f"dataset must be 'gen1' or 'gen4', got {dataset!r}")
    if representation not in ("astw", "fixed"):
        raise ValueError(f"representation must be 'astw' or 'fixed', got {representation!r}")
    if representation == "fixed" and config is not None:
        raise ValueError("representation='fixed' is RVT's own histogram and takes no config")
    downsample = (2 if dataset == "gen4" else 1) if downsample is None else downsample
    if downsample not in (1, 2):
        raise ValueError(f"downsample must be 1 or 2, got {downsample}")
    workers = _astw._workers("workers", workers)
    if client is not None and not callable(getattr(client, "submit", None)):
        raise TypeError(f"client must be a dask.distributed.Client (or None), got {client!r}")
    if client is not None and workers != 1:
        raise ValueError(
            "workers= starts processes here, client= runs the sequences on the cluster; give one"
        )
    shard = None if shard is None else _shard(shard)
    height, width = SIZES[dataset]
    if representation == "astw":
        config = (
            Config(width=width, height=height)
            if config is None
            else config.replace(width=width, height=height)
        )
    found = sequences(Path(root), dataset)
    folder_to_write(Path(out), "RVT's layout")
    if shard is not None:
        found = [s for s in found if shard_of(s, shard[1]) == shard[0]]
    threads = None if workers == 1 and client is None else 1
    token = uuid.uuid4().hex
    jobs = [Job(s, Path(out), dataset, representation, config, downsample, threads, token) for s in found]
    Path(out).mkdir(parents=True, exist_ok=True)
    results, failures = [], []
    try:
        for job, outcome in _run(jobs, workers, client, progress):
            if isinstance(outcome, BaseException):
                failures.append(
                    str(outcome)
                    if str(job.sequence.recording) in str(outcome)
                    else f"{job.sequence.recording}: {outcome}"
                )
            else:
                results.append(outcome)
    finally:
        remove_partials(Path(out), token)  # of workers stopped part-way, if any
    return Report(sorted(results, key=lambda r: r["sequence"]), sorted(failures))


_REPORTED = (ValueError, OSError, RuntimeError, MemoryError, KeyError)


def _run(jobs: list[Job], workers: int, client: Any, progress: bool) -> Iterator[tuple[Job, Any]]:
    """Each job with its result (or its exception), as they finish: here, on a process pool,
    or on a Dask cluster. One bar over the sequences, with events per second."""
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(jobs), unit="seq")
    try:
        for job, outcome in _outcomes(jobs, workers, client):
            if bar is not None:
                bar.update(1)
                if isinstance(outcome, dict) and outcome.get("seconds"):
                    bar.set_postfix_str(f"{outcome['events'] / outcome['seconds'] / 1e6:.2f} Mev/s")
            yield job, outcome
    finally:
        if bar is not None:
            bar.close()


def _outcomes(jobs: list[Job], workers: int, client: Any) -> Iterator[tuple[Job, Any]]:
    if client is not None:
        from dask.distributed import as_completed

        futures = {client.submit(process, job, pure=False): job for job in jobs}
        for future in as_completed(list(futures)):  # type: ignore[no-untyped-call]
            try:
                yield futures[future], future.result()
            except _REPORTED as error:
                yield futures[future], error
        return
    if workers == 1:
        for job in jobs:
            try:
                yield job, process(job)
            except _REPORTED as error:
                yield job, error
        return
    yield from each(process, jobs, workers, _REPORTED)
