"""The ``astw`` command: ``info``, ``partition``, ``render``, ``demo``.

Errors print one line on stderr and exit with status 2 (for a folder, one line per recording
that failed, after the others were written).

>>> np.save("scene.npy", astw.synthetic.bars(640, 480, duration=50_000).events)
>>> main(["info", "scene.npy", "--width", "640", "--height", "480"])
scene.npy
  format npy, 640 x 480
  100,800 events over 49.8 ms
  mean rate 2.024 Mev/s, peak 2.400 Mev/s (1 ms bins)
0
>>> main(["partition", "scene.npy", "--width", "640", "--height", "480", "-o", "scene.h5", "--quiet"])
8 frames of count written to scene.h5
0
"""

from __future__ import annotations

import argparse
import contextlib
import io
import itertools
import os
import signal
import sys
import uuid
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from . import _astw
from ._astw import Config, __version__
from ._events import times
from ._frames import KINDS, FrameStream, channels
from ._io import FORMATS, EventStream, stream
from ._outputs import (
    SETTINGS,
    as_text,
    commit,
    file_to_write,
    folder_to_write,
    hdf5_partial,
    locked,
    refuse_unsafe,
    remove_partials,
    settings_of,
    temporary,
    written_settings,
)
from ._readers import load_npy
from ._workers import each

#: Files a folder given to ``partition`` is searched for.
RECORDING_SUFFIXES = (".raw", ".dat", ".h5", ".hdf5", ".aedat4", ".npy")


def _reader_options(args: argparse.Namespace) -> dict[str, Any]:
    return {
        "format": args.format,
        "width": args.width,
        "height": args.height,
        "t_start": args.t_start,
        "t_end": args.t_end,
        "monotonic": args.monotonic,
    }


def _add_reader_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--format", choices=FORMATS, help="file format (default: from content and extension)")
    parser.add_argument("--width", type=int, help="sensor width in pixels, when the file does not say")
    parser.add_argument("--height", type=int, help="sensor height in pixels, when the file does not say")
    parser.add_argument("--t-start", type=int, help="keep events with t >= T_START (µs)")
    parser.add_argument("--t-end", type=int, help="keep events with t < T_END (µs)")
    parser.add_argument(
        "--monotonic", choices=("error", "clamp"), default="error", help="out-of-order timestamps"
    )
    parser.add_argument("--chunk-events", type=int, default=1_000_000, help="events read at a time")


#: What each ASTW parameter's option means, with its unit.
_PARAMETER_HELP = {
    "patch_size": "side of the square patches (pixels)",
    "t_ref": "reference window of the density (µs)",
    "dt_min": "shortest window (µs)",
    "dt_max": "longest window (µs)",
    "kernel": "neighbourhood the density is smoothed over (patches, odd)",
    "gamma": "target events per pixel in a window",
    "alpha": "weight of the newest density in its running mean (0 < alpha <= 1)",
}


def _add_parameter_options(parser: argparse.ArgumentParser) -> None:
    defaults = Config(width=1, height=1)
    for name, help in _PARAMETER_HELP.items():
        kind = float if name in ("gamma", "alpha") else int
        default = getattr(defaults, name)
        # Window lengths default to None, so that --fixed can tell them given from not.
        given = None if name in ("dt_min", "dt_max") else default
        parser.add_argument(
            f"--{name.replace('_', '-')}", type=kind, default=given, help=f"{help}; default {default}"
        )


def _add_filter_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--hot-pixels", action="store_true", help="drop hot pixels' events (astw.filters.HotPixels)"
    )
    parser.add_argument(
        "--refractory", type=int, metavar="PERIOD", help="drop events within PERIOD µs on a pixel"
    )
    parser.add_argument(
        "--denoise", type=int, metavar="WINDOW", help="keep events with a neighbour within WINDOW µs"
    )


def _cleaning(args: argparse.Namespace, width: int, height: int) -> Any:
    """The filters the options ask for, as one function of a chunk (None for none): hot
    pixels, then refractory periods, then background activity, each a stream over chunks."""
    from . import filters

    chain: list[Any] = []
    if getattr(args, "hot_pixels", False):
        chain.append(filters.HotPixels(width, height))
    if getattr(args, "refractory", None) is not None:
        chain.append(filters.Refractory(width, height, args.refractory))
    if getattr(args, "denoise", None) is not None:
        chain.append(filters.BackgroundActivity(width, height, args.denoise))
    if not chain:
        return None

    def clean(events: np.ndarray) -> np.ndarray:
        for step in chain:
            events = step.apply(events)
        return events

    return clean


def _add_config_options(parser: argparse.ArgumentParser) -> None:
    _add_parameter_options(parser)
    _add_filter_options(parser)
    parser.add_argument(
        "--fixed", type=int, metavar="WINDOW", help="fixed windows of WINDOW µs (the baseline)"
    )
    parser.add_argument(
        "--controller",
        choices=("paper", "occupancy"),
        default="paper",
        help="each patch's window: the paper's rule γ / D, or the closed loop lighting half of "
        "the patch (docs/algorithm.md); default paper",
    )
    parser.add_argument(
        "--mixed",
        type=int,
        metavar="EVENTS",
        help="Metavision's mixed slicing: one window for all, closed after EVENTS events or "
        "--dt-max µs (default 10000)",
    )
    kinds = (*KINDS, "exp_time_surface")
    parser.add_argument("--kind", choices=kinds, default="count", help="frame representation")
    parser.add_argument("--bins", type=int, help="time bins (voxel: 5, stacked_histogram: 10)")
    parser.add_argument("--cutoff", type=int, help="stacked_histogram: counts clipped at CUTOFF (default 10)")
    parser.add_argument("--tau", type=int, help="exp_time_surface: the decay time (µs), required there")


def _config(args: argparse.Namespace, width: int, height: int) -> Config:
    values = {name: getattr(args, name) for name in ("patch_size", "t_ref", "kernel", "gamma", "alpha")}
    chosen = [
        option
        for option, given in (
            ("--fixed", args.fixed is not None),
            ("--mixed", getattr(args, "mixed", None) is not None),
            ("--controller occupancy", getattr(args, "controller", "paper") != "paper"),
        )
        if given
    ]
    if len(chosen) > 1:
        raise ValueError(f"{' and '.join(chosen)} choose the windows each their own way; give one of them")
    if getattr(args, "mixed", None) is not None:
        if args.dt_min is not None:
            raise ValueError("--mixed windows close on their events or --dt-max; drop --dt-min")
        window = 10_000 if args.dt_max is None else args.dt_max
        return Config.mixed(width, height, args.mixed, window, **values)
    if getattr(args, "controller", "paper") != "paper":
        values["controller"] = args.controller
    if args.fixed is not None:
        given = [
            f"--{name.replace('_', '-')}" for name in ("dt_min", "dt_max") if getattr(args, name) is not None
        ]
        if given:
            raise ValueError(f"--fixed sets both window lengths; drop {' and '.join(given)} or drop --fixed")
        return Config.fixed(width, height, args.fixed, **values)
    windows = {name: getattr(args, name) for name in ("dt_min", "dt_max") if getattr(args, name) is not None}
    return Config(width=width, height=height, **values, **windows)


def _representation(args: argparse.Namespace) -> dict[str, Any]:
    """``--bins``, ``--cutoff`` and ``--tau`` as the representation takes them (the keywords
    of ``FrameStream`` and ``channels`` beside ``--kind``), refused where they mean nothing
    (``--cutoff`` is the stacked histogram's)."""
    if args.cutoff is not None and args.kind != "stacked_histogram":
        raise ValueError(f"--cutoff applies to --kind stacked_histogram only, not to {args.kind}")
    options = {"bins": args.bins, "cutoff": 10 if args.cutoff is None else args.cutoff, "tau": args.tau}
    channels(args.kind, **options)
    return options


def info(path: str, options: dict[str, Any], chunk_events: int) -> str:
    """One paragraph about an event file: format, geometry, events, span, mean and peak rate.

    >>> np.save("scene.npy", astw.synthetic.bars(640, 480, duration=50_000).events)
    >>> print(info("scene.npy", {"width": 640, "height": 480}, 1_000_000))
    scene.npy
      format npy, 640 x 480
      100,800 events over 49.8 ms
      mean rate 2.024 Mev/s, peak 2.400 Mev/s (1 ms bins)
    """
    events = stream(path, chunk_events, **options)
    count, first, last = 0, None, None
    # The chunks come in time order: only the last millisecond's count can still grow, so
    # memory stays flat however long the recording.
    most, open_ms, in_open = 0, None, 0
    for chunk in events:
        if len(chunk) == 0:
            continue
        t = chunk["t"]
        count += len(chunk)
        first = int(t[0]) if first is None else first
        last = int(t[-1])
        bins, counts = np.unique(t // 1000, return_counts=True)
        if bins[0] == open_ms:
            counts[0] += in_open
        else:
            most = max(most, in_open)
        most = max(most, int(counts[:-1].max(initial=0)))
        open_ms, in_open = int(bins[-1]), int(counts[-1])
    span = (last - first) if count and first is not None and last is not None else 0
    mean = count / span if span else 0.0
    peak = max(most, in_open) / 1000
    return (
        f"{path}\n  format {events.format}, {events.width} x {events.height}\n"
        f"  {count:,} events over {span / 1e3:,.1f} ms\n"
        f"  mean rate {mean:.3f} Mev/s, peak {peak:.3f} Mev/s (1 ms bins)"
    )


def info_command(args: argparse.Namespace) -> str:
    """``info`` of every file given: one that cannot be read is reported, the others still are."""
    reports, failures = [], []
    for path in args.files:
        try:
            reports.append(info(path, _reader_options(args), args.chunk_events))
        except _REPORTED as error:
            failures.append(str(error) if path in str(error) else f"{path}: {error}")
    if failures:
        raise FolderFailures("\n".join(reports), failures)
    return "\n".join(reports)


def _labels(path: str) -> np.ndarray:
    data = load_npy(path, "labels")
    if data.dtype.names:
        field = "t" if "t" in data.dtype.names else "ts" if "ts" in data.dtype.names else None
        if field is None:
            raise ValueError(f"{path}: labels need a 't' (or 'ts') field, e.g. a Gen1 _bbox.npy file")
        data = data[field]
    try:
        return np.unique(times(data))
    except (TypeError, ValueError) as error:
        raise ValueError(f"--at {path}: {error}") from None


def _settings(source: str, args: argparse.Namespace) -> str:
    """What made an output: the options that change it, the label file, the input, astw."""
    names = ("kind", "fixed", "patch_size", "t_ref", "dt_min", "dt_max", "kernel", "gamma", "alpha")
    values: dict[str, Any] = {name: getattr(args, name) for name in names}
    # Options added later are recorded only where given, so that older outputs stay current.
    values.update({name: value for name, value in args.representation.items() if name != "tau" or value})
    if args.dtype != "float32":
        values["dtype"] = args.dtype
    values.update(_reader_options(args), astw=__version__)
    if args.at:
        stat = os.stat(args.at)
        values["at"] = [os.path.abspath(args.at), stat.st_size, stat.st_mtime_ns]
    return settings_of(source, values)


def partition_file(
    source: str | EventStream,
    target: str,
    args: argparse.Namespace,
    progress: Any = None,
    token: str | None = None,
) -> int:
    """Frames of ``source`` (a path, or a stream already opened) written to HDF5 ``target``
    laid out like RVT's preprocessed data: ``data`` (K, C, H, W) of ``--dtype`` (float32), one
    frame per chunk, compressed; ``t_end`` (K,); ``lookback`` (K, gy, gx); the config, the representation and
    the settings that made it as attributes. Written under a temporary name (``token`` names
    the run), read back and only then renamed to ``target``. Returns K.

    The ``astw partition`` command's work for one file, after ``main`` checked and completed
    ``args``:

    >>> np.save("scene.npy", astw.synthetic.bars(640, 480, duration=50_000).events)
    >>> main(["partition", "scene.npy", "--width", "640", "--height", "480", "-o", "scene.h5", "--quiet"])
    8 frames of count written to scene.h5
    0
    """
    try:
        import hdf5plugin

        compression: dict[str, Any] = dict(hdf5plugin.Blosc(cname="zstd", clevel=5))
    except ImportError:
        compression = {"compression": "gzip", "compression_opts": 4}
    events = (
        source
        if isinstance(source, EventStream)
        else stream(source, args.chunk_events, **_reader_options(args))
    )
    config = _config(args, events.width, events.height)
    at = _labels(args.at) if args.at else None
    chunks = iter(events)
    first = next(chunks, None)
    t0 = _start(args, config, at, None if first is None or not len(first) else int(first["t"][0]))
    frames = FrameStream(config, args.kind, **args.representation, t0=t0, at=at, dtype=args.dtype)
    partial = temporary(Path(target), token)
    everything: Any = itertools.chain([] if first is None else [first], chunks)
    clean = _cleaning(args, config.width, config.height)
    if clean is not None:
        everything = (clean(chunk) for chunk in everything)
    try:
        written = _write_frames(
            partial, Path(target), everything, events, config, frames, at, compression, args, progress
        )
        commit(partial, Path(target))
    finally:
        partial.unlink(missing_ok=True)
    return written


def _start(args: argparse.Namespace, config: Config, at: np.ndarray | None, first: int | None) -> int | None:
    """Where the clock starts: ``--t0``; for fixed windows sampled at label times, the grid
    of windows that ends on the first label time (so that every label time a whole number of
    windows after it gets the window just before it, not one up to a window stale); else the
    first event."""
    given: int | None = args.t0
    if given is not None or at is None or not len(at) or config.dt_min != config.dt_max or first is None:
        return given
    window, label = config.dt_min, int(at[0])
    steps = max(1, -(-(label - first) // window))  # whole windows back to the first event or before
    return label - steps * window


def _write_frames(
    partial: Path,
    target: Path,
    chunks: Any,
    events: EventStream,
    config: Config,
    frames: FrameStream,
    at: np.ndarray | None,
    compression: dict[str, Any],
    args: argparse.Namespace,
    progress: Any,
) -> int:
    written = 0
    with hdf5_partial(partial, target) as (out, refused):
        gy, gx = config.grid
        shape = (channels(args.kind, **args.representation), config.height, config.width)
        data = out.create_dataset(
            "data",
            shape=(0, *shape),
            maxshape=(None, *shape),
            chunks=(1, *shape),
            dtype=args.dtype,
            **compression,
        )
        t_end = out.create_dataset("t_end", shape=(0,), maxshape=(None,), dtype="i8", chunks=(4096,))
        lookback = out.create_dataset(
            "lookback", shape=(0, gy, gx), maxshape=(None, gy, gx), dtype="i8", chunks=True
        )

        def append(batch: tuple[np.ndarray, np.ndarray]) -> None:
            nonlocal written
            times, frame = batch
            if not len(times):
                return
            for dataset, values in ((data, frame), (t_end, times), (lookback, frames.lookback)):
                dataset.resize(written + len(times), axis=0)
                dataset[written:] = values
            refused()
            written += len(times)

        for chunk in chunks:
            for batch in frames.batches(chunk):  # bounded, however many windows a chunk completes
                append(batch)
            if progress is not None:
                progress.update(len(chunk))
        append(frames.flush())
        if at is not None:
            out.create_dataset("at", data=at)
        if frames.t0 is not None:
            out.attrs["t0"] = frames.t0
        for name, value in config.to_dict().items():
            if not name.startswith("_"):
                out.attrs[name] = value
        out.attrs.update({"kind": args.kind, "source": as_text(events.path), "format": events.format})
        out.attrs.update({name: value for name, value in args.representation.items() if value is not None})
        out.attrs[SETTINGS] = _settings(events.path, args)
        out.attrs["complete"] = True
    return written


def _partition_job(job: tuple[str, str, argparse.Namespace, str]) -> tuple[str, int]:
    source, target, args, token = job
    return source, partition_file(source, target, args, token=token)


def _targets(files: list[Path], out_dir: Path) -> list[Path]:
    """One output per recording: ``STEM.h5``, or ``NAME.h5`` (extension kept) where two
    recordings share a stem, so that no output is written twice."""
    stems = [f.stem for f in files]
    return [out_dir / (f"{f.name}.h5" if stems.count(f.stem) > 1 else f"{f.stem}.h5") for f in files]


#: Errors reported as one line on stderr (exit status 2) rather than a traceback.
_REPORTED = (ValueError, TypeError, OSError, ImportError, RuntimeError, MemoryError)


class FolderFailures(Exception):
    """Some recordings of a folder failed; the others were written."""

    def __init__(self, summary: str, failures: list[str]) -> None:
        super().__init__(summary)
        self.summary = summary
        self.failures = failures


def _check_partition_arguments(args: argparse.Namespace, folder: bool) -> None:
    """Refuses bad options before any file is opened or any progress is shown: the config and
    the representation (on a stand-in sensor; the file's own geometry comes later) and where
    the output goes."""
    _config(args, 1, 1)
    _astw._workers("--workers", args.workers)
    if args.at:
        _labels(args.at)
    target = Path(args.output)
    if folder:
        folder_to_write(target, "the output of a folder of recordings (one .h5 file each)")
        return  # made below, parents included
    file_to_write(target)
    if target.is_dir():
        raise ValueError(f"cannot write {target}: it is a folder; give a file name, e.g. {target / 'out.h5'}")
    if target.suffix.lower() not in (".h5", ".hdf5"):
        raise ValueError(f"cannot write {target}: partition writes HDF5; give an output ending in .h5")


def partition(args: argparse.Namespace) -> str:
    try:
        from tqdm import tqdm
    except ImportError:
        raise ImportError('the partition command needs tqdm and h5py: pip install "astw[cli]"') from None
    source = Path(args.input)
    _check_partition_arguments(args, source.is_dir())
    if source.is_dir():
        out_dir = Path(args.output)
        files = sorted(p for p in source.iterdir() if p.suffix.lower() in RECORDING_SUFFIXES)
        # Subfolders are not searched: said, so that a tree is not taken for its top level.
        folders = sorted(p.name for p in source.iterdir() if p.is_dir())
        shown = ", ".join(folders[:3]) + ", ..." * (len(folders) > 3)
        unsearched = f"{len(folders)} subfolder{'s' * (len(folders) != 1)} not searched ({shown})"
        if not files:
            hint = f"; {unsearched}: give one, or astw preprocess for a detection dataset" if folders else ""
            raise ValueError(
                f"{source}: no recordings ({', '.join(RECORDING_SUFFIXES)}) in this folder{hint}"
            )
        out_dir.mkdir(parents=True, exist_ok=True)
        token = uuid.uuid4().hex
        jobs = [(str(f), str(target), args, token) for f, target in zip(files, _targets(files, out_dir))]
        for source_path, target_path, _, _ in jobs:
            refuse_unsafe(Path(target_path), [Path(source_path)], args.overwrite)
        complete = [written_settings(Path(job[1])) == _settings(job[0], args) for job in jobs]
        todo = [job for job, whole in zip(jobs, complete) if not whole]
        skipped = len(jobs) - len(todo)
        for job, whole in zip(jobs, complete):
            if whole:
                with locked(Path(job[1])):  # takes over a killed run's lock on it, if any
                    pass
        done, failed = 0, []
        # One bad recording does not stop the others: each failure is reported at the end, and
        # a rerun redoes just the failed ones and those whose settings changed.
        with (
            contextlib.ExitStack() as locks,
            tqdm(total=len(jobs), initial=skipped, unit="file", disable=args.quiet) as bar,
        ):
            for job in todo:
                locks.enter_context(locked(Path(job[1])))
            try:
                for job, outcome in each(_partition_job, todo, args.workers, _REPORTED):
                    if isinstance(outcome, BaseException):
                        name, message = job[0], str(outcome)
                        failed.append(message if name in message else f"{name}: {message}")
                    else:
                        done += outcome[1]
                    bar.update(1)
            finally:
                remove_partials(out_dir, token)  # of workers stopped part-way, if any
        summary = (
            f"{len(todo) - len(failed)} recordings partitioned ({done:,} frames), {skipped} already "
            f"complete with these settings, into {out_dir}" + f"; {unsearched}" * bool(folders)
        )
        if failed:
            raise FolderFailures(f"{summary}; {len(failed)} failed", sorted(failed))
        return summary
    refuse_unsafe(Path(args.output), [source], args.overwrite)
    # Opened first, so that a file that cannot be read fails before the progress bar shows.
    events = stream(str(source), args.chunk_events, **_reader_options(args))
    with locked(Path(args.output)), tqdm(unit="ev", unit_scale=True, disable=args.quiet) as bar:
        frames = partition_file(events, args.output, args, bar)
    return f"{frames:,} frames of {args.kind} written to {args.output}"


def render(args: argparse.Namespace) -> str:
    from .render import output_kind, render_file

    output_kind(args.output, args.fps)
    if args.max_frames < 1:
        raise ValueError(f"--max-frames must be >= 1, got {args.max_frames}")
    _config(args, 1, 1)

    count = render_file(args.input, args.output, args, _config, _reader_options(args), _cleaning)
    capped = " (the first windows only: --max-frames for more)" if count == args.max_frames else ""
    return f"{count} frames rendered to {args.output}{capped}"


def demo(args: argparse.Namespace) -> str:
    from .quickstart import summarize
    from .render import render_scene

    path = render_scene(args.output)
    return f"{summarize()}\n\nrendered the windows to {path}"


def evaluate_command(args: argparse.Namespace) -> str:
    from .evaluation import evaluate

    config = _config(args, 1, 1)
    options = {k: v for k, v in _reader_options(args).items() if v is not None and k != "monotonic"}
    options["monotonic"] = args.monotonic

    def clean(events: np.ndarray, width: int, height: int) -> np.ndarray:
        filtering = _cleaning(args, width, height)
        return events if filtering is None else filtering(events)

    filtered = _cleaning(args, 1, 1) is not None
    evaluate(
        args.inputs,
        args.output,
        config,
        synthetic=not args.no_synthetic,
        read_options=options,
        progress=not args.quiet,
        cleaning=clean if filtered else None,
    )
    return f"report written to {Path(args.output) / 'report.md'}"


def _shard(text: str | None) -> tuple[int, int] | None:
    if text is None:
        return None
    try:
        index, count = (int(part) for part in text.split("/"))
    except ValueError:
        raise ValueError(f"--shard must be I/N (e.g. 0/4 for the first of four), got {text!r}") from None
    return index, count


def preprocess_command(args: argparse.Namespace) -> str:
    from .rvt import preprocess

    client = None
    if args.scheduler:
        try:
            from dask.distributed import Client
        except ImportError:
            raise ImportError('--scheduler needs Dask: pip install "astw[dask]"') from None
        try:
            client = Client(args.scheduler)  # type: ignore[no-untyped-call]
        except (OSError, ValueError, TypeError) as error:
            raise OSError(f"--scheduler {args.scheduler}: {error}") from None
    values = {name: getattr(args, name) for name in _PARAMETER_HELP}
    config = None if args.representation == "fixed" else Config(width=1, height=1, **values)
    try:
        report = preprocess(
            args.dataset_dir,
            args.output,
            dataset=args.dataset,
            representation=args.representation,
            config=config,
            downsample=args.downsample,
            workers=args.workers,
            shard=_shard(args.shard),
            client=client,
            progress=not args.quiet,
        )
    finally:
        if client is not None:
            client.close()  # type: ignore[no-untyped-call]
    if report.failures:
        raise FolderFailures(str(report), report.failures)
    return str(report)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="astw", description="Adaptive Spatial-Temporal Windows for event cameras."
    )
    parser.add_argument("--version", action="version", version=f"astw {__version__}")
    commands = parser.add_subparsers(dest="command", required=True)
    p = commands.add_parser("info", help="format, geometry, events, span and rates of event files")
    p.add_argument("files", nargs="+")
    _add_reader_options(p)
    p = commands.add_parser("partition", help="frames of a recording (or a folder of them) into HDF5")
    p.add_argument("input")
    p.add_argument("-o", "--output", required=True, help="OUT.h5, or a folder when INPUT is a folder")
    p.add_argument("--at", help="label times: a .npy with a 't' field (e.g. a Gen1 _bbox.npy) or of ints")
    p.add_argument("--t0", type=int, help="start the clock at T0 µs (at or before the first event)")
    p.add_argument("--workers", type=int, default=1, help="processes for a folder")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--overwrite", action="store_true", help="replace outputs that astw did not write")
    p.add_argument(
        "--dtype",
        choices=("float32", "int16", "uint8"),
        default="float32",
        help="the frames' type: int16 and uint8 are rounded and saturated (RVT stores uint8); "
        "default float32",
    )
    _add_reader_options(p)
    _add_config_options(p)
    p = commands.add_parser(
        "preprocess", help="a Gen1 / 1Mpx dataset to RVT's layout (ASTW or RVT's own frames)"
    )
    p.add_argument(
        "dataset_dir", help="the dataset: train/, val/ and test/ of NAME_td.dat (or .h5) and NAME_bbox.npy"
    )
    p.add_argument("output", help="the folder RVT's layout is written to")
    p.add_argument(
        "--dataset", choices=("gen1", "gen4"), required=True, help="gen1 (304 x 240) or gen4 (1Mpx)"
    )
    p.add_argument("--representation", choices=("astw", "fixed"), default="astw", help="ASTW, or RVT's 50 ms")
    p.add_argument("--downsample", type=int, choices=(1, 2), help="2: RVT's _ds2_nearest (default for gen4)")
    p.add_argument("--workers", type=int, default=1, help="processes on this machine")
    p.add_argument("--shard", help="I/N: this run's share of the sequences (SLURM arrays)")
    p.add_argument("--scheduler", help="address of a dask.distributed scheduler to run the sequences on")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    _add_parameter_options(p)
    p = commands.add_parser("render", help="frames with the per-patch lookback as a colour overlay")
    p.add_argument("input")
    p.add_argument("-o", "--output", required=True, help="OUT.mp4, OUT.gif or FOLDER/ (PNG files)")
    p.add_argument("--max-frames", type=int, default=120, help="render the first MAX_FRAMES windows")
    p.add_argument("--fps", type=float, default=10.0, help="frames per second of the video")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    _add_reader_options(p)
    _add_config_options(p)
    p = commands.add_parser("evaluate", help="ASTW against fixed, global and event-count windows: a report")
    p.add_argument("inputs", nargs="*")
    p.add_argument("-o", "--output", required=True, help="REPORT_DIR (report.md and plots)")
    p.add_argument("--no-synthetic", action="store_true", help="skip the synthetic ground-truth scene")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    _add_reader_options(p)
    _add_config_options(p)
    p = commands.add_parser("demo", help="the README's main job on a generated scene: a GIF and a summary")
    p.add_argument("-o", "--output", default="astw-demo.gif")
    return parser


#: Python keywords the engine's messages name, and the options they are on the command line.
_OPTIONS = {
    "width=": "--width",
    "height=": "--height",
    'monotonic="clamp"': "--monotonic clamp",
    "an earlier t0": "an earlier --t0",
    "drop earlier times": "drop earlier label times",
}


def _worded_for_the_command_line(message: str) -> str:
    """An error's advice in the command's terms: ``give width=`` becomes ``give --width``."""
    for keyword, option in _OPTIONS.items():
        message = message.replace(keyword, option)
    return message


class _Terminated(KeyboardInterrupt):
    """SIGTERM (``kill``, a scheduler ending the job): stopped and cleaned up as Ctrl-C is."""


def _terminated(signum: int, frame: Any) -> None:
    raise _Terminated


@contextlib.contextmanager
def _sigterm_as_interrupt() -> Iterator[None]:
    try:
        previous = signal.signal(signal.SIGTERM, _terminated)
    except ValueError:  # not the main thread: signals stay the caller's
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_DFL if previous is None else previous)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``astw`` console script; returns the exit status."""
    for output in (sys.stdout, sys.stderr):
        # A file name that is not UTF-8 is shown escaped rather than failing the command.
        if isinstance(output, io.TextIOWrapper) and output.errors == "strict":
            output.reconfigure(errors="backslashreplace")
    args = build_parser().parse_args(argv)
    commands = {"info": info_command, "partition": partition, "render": render}
    commands.update(evaluate=evaluate_command, preprocess=preprocess_command, demo=demo)
    try:
        with _sigterm_as_interrupt():
            if hasattr(args, "kind"):
                args.representation = _representation(args)
            said = commands[args.command](args)
    except FolderFailures as failures:
        if failures.summary:
            print(failures.summary)
        for failure in failures.failures:
            print(f"astw: error: {_worded_for_the_command_line(failure)}", file=sys.stderr)
        return 2
    except _REPORTED as error:
        print(f"astw: error: {_worded_for_the_command_line(str(error))}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as interrupt:
        print("astw: interrupted; no partial output is left, and a rerun resumes", file=sys.stderr)
        return 143 if isinstance(interrupt, _Terminated) else 130
    try:
        print(said, flush=True)
    except BrokenPipeError:  # its reader stopped early (astw info FILE | head): nothing to say
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141  # 128 + SIGPIPE, as shells report a command whose reader went away
    return 0


if __name__ == "__main__":
    sys.exit(main())
