"""SPEC.md sections 1, 2 and 4: accepted layouts, refused input, config rules, lifecycle."""

from __future__ import annotations

import copy
import os
import pickle
import subprocess
import sys
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import window_record

import astw
from astw.synthetic import bars
from astw.tonic import ToASTWFrames

CONFIG = astw.Config(width=32, height=24, dt_min=200, dt_max=5_000, t_ref=5_000)


def scene_events() -> np.ndarray:
    return bars(32, 24, speeds=(300, 3000), duration=30_000, noise_rate=20.0, seed=2).events


def records(events: Any) -> list[tuple[Any, ...]]:
    return [window_record(w) for w in astw.partition(events, CONFIG)]


# --- accepted layouts ---------------------------------------------------------------------


def test_every_layout_gives_the_same_windows(tmp_path: Path) -> None:
    events = scene_events()
    expected = records(events)
    assert len(expected) > 5
    x, y, t, p = (events[name] for name in "xytp")
    tonic = np.zeros(len(events), dtype=[("x", "<i8"), ("y", "<i8"), ("t", "<i8"), ("p", "<i8")])
    metavision = np.zeros(
        len(events),
        dtype={
            "names": ["x", "y", "p", "t"],
            "formats": ["<u2", "<u2", "<i2", "<i8"],
            "offsets": [0, 2, 4, 8],
            "itemsize": 16,
        },
    )
    expelliarmus = np.zeros(len(events), dtype=[("t", "<i8"), ("x", "<i2"), ("y", "<i2"), ("p", "u1")])
    faery = np.zeros(len(events), dtype=[("t", "<u8"), ("x", "<u2"), ("y", "<u2"), (("p", "on"), "?")])
    for layout in (tonic, metavision, expelliarmus):
        for name in "xytp":
            layout[name] = events[name]
    faery["t"], faery["x"], faery["y"], faery["on"] = t, x, y, p.astype(bool)
    signed = np.where(p > 0, 1, -1).astype(np.int8)
    big_endian = events.astype([("x", ">u2"), ("y", ">u2"), ("t", ">i8"), ("p", "u1")])
    layouts: list[Any] = [
        tonic,
        metavision,
        expelliarmus,
        faery,
        big_endian,
        (x, y, t, p),
        (x.copy(), y.copy(), t.copy(), p.copy()),
        {"x": x.astype(np.int32), "y": y.astype(np.uint32), "t": t.astype(np.uint64), "p": signed},
        (x.astype(np.int64), y.astype(np.int16), t, p.astype(bool)),
        # ndarray subclasses: a record array, and a file mapped by np.load (read in place).
        events.view(np.recarray),
    ]
    np.save(tmp_path / "events.npy", events)
    np.save(tmp_path / "expelliarmus.npy", expelliarmus)
    layouts += [np.load(tmp_path / name, mmap_mode="r") for name in ("events.npy", "expelliarmus.npy")]
    for layout in layouts:
        assert records(layout) == expected
    # The caller's arrays are never modified (no in-place polarity mapping).
    assert np.array_equal(signed, np.where(p > 0, 1, -1))


def test_window_accessors_agree() -> None:
    events = scene_events()
    windows = list(astw.partition(events, CONFIG))
    assert sum(len(w) for w in windows) > len(events)  # windows overlap
    for window in windows:
        indices = window.indices
        assert len(window) == len(indices)
        assert np.all(np.diff(indices) > 0)
        # Made once and shared: read-only, so no caller can change what the next one sees.
        assert window.indices is indices and not indices.flags.writeable
        with pytest.raises(ValueError):
            indices[:1] = 0
        selected = window.events
        assert selected.dtype == astw.EVENT_DTYPE and len(selected) == len(indices)
        for name in "xyt":
            assert np.array_equal(selected[name], events[name][indices])


def test_windows_pickle_and_copy() -> None:
    # A DataLoader worker or a process pool hands windows over by pickling them; kept ones
    # (copied out of the buffer) and young ones alike, and what they render is unchanged.
    windows = list(astw.partition(scene_events(), CONFIG))
    for window in windows:
        restored = pickle.loads(pickle.dumps(window))
        assert window_record(restored) == window_record(window)
        assert restored.events.tobytes() == window.events.tobytes() and len(restored) == len(window)
        assert repr(restored) == repr(window)
    for kind in astw.KINDS:
        assert copy.deepcopy(windows[7]).to_frame(kind).tobytes() == windows[7].to_frame(kind).tobytes()
    empty = astw.Partitioner(CONFIG, t0=0).advance(200)[0]
    assert len(pickle.loads(pickle.dumps(empty))) == 0


WRONG_PARTS: dict[str, Callable[[tuple[Any, ...]], tuple[Any, ...]]] = {
    "no sensor": lambda p: (p[0], (0, 24, 4), *p[2:]),
    "another grid": lambda p: (p[0], (64, 24, 4), *p[2:]),
    "a ragged grid": lambda p: (*p[:2], p[2][:-1], *p[3:]),
    "unordered indices": lambda p: (*p[:4], p[4][8:] + p[4][:8], p[5]),
    "a record short": lambda p: (*p[:5], p[5][:-13]),
    "events outside": lambda p: (*p[:2], np.full(48, 1, np.int64).tobytes(), *p[3:]),
    "empty windows": lambda p: (*p[:2], np.zeros(48, np.int64).tobytes(), *p[3:]),
}


@pytest.mark.parametrize("wrong", WRONG_PARTS.values(), ids=WRONG_PARTS.keys())
def test_parts_no_window_could_have_are_refused(wrong: Callable[[tuple[Any, ...]], tuple[Any, ...]]) -> None:
    restore, parts = first_window().__reduce__()
    assert restore is astw._astw._restore_window and len(parts[4]) > 16
    with pytest.raises(ValueError, match="not the parts of an astw Window"):
        restore(*wrong(parts))


def test_strided_and_reversed_views() -> None:
    events = scene_events()
    wide = np.zeros((len(events), 2), dtype=np.int64)
    wide[:, 0] = events["x"]
    every_other = (wide[:, 0], events["y"].copy(), events["t"].copy(), events["p"].copy())
    assert records(every_other) == records(events)


# --- refused input -------------------------------------------------------------------------


def bad_chunks() -> list[tuple[str, Callable[[np.ndarray], Any], type[Exception], str]]:
    def with_value(field: str, index: int, value: Any, dtype: Any = None) -> Callable[[np.ndarray], Any]:
        def make(chunk: np.ndarray) -> Any:
            columns = {name: chunk[name].astype(dtype or chunk[name].dtype) for name in "xytp"}
            columns[field][index] = value
            return columns

        return make

    return [
        ("x too large", with_value("x", 3, 32), ValueError, r"x\[3\] = 32 is outside the sensor"),
        ("y too large", with_value("y", 2, 24), ValueError, r"y\[2\] = 24 is outside"),
        ("negative x", with_value("x", 1, -1, np.int32), ValueError, r"x\[1\] = -1 is outside"),
        ("huge y", with_value("y", 4, 70_000, np.int64), ValueError, r"y\[4\] = 70000 is outside"),
        (
            "decreasing t",
            with_value("t", 5, -(10**9)),
            ValueError,
            r"t\[5\] = -1000000000 is below t\[4\]",
        ),
        (
            "uint64 t",
            with_value("t", 0, 2**63, np.uint64),
            ValueError,
            r"t\[0\] = 9223372036854775808 is above the int64",
        ),
        (
            "float t",
            lambda c: {**{n: c[n] for n in "xyp"}, "t": c["t"].astype(float)},
            TypeError,
            r"t must be an integer array.*\(t \* 1e6\)\.astype\('int64'\)",
        ),
        (
            "object t",
            lambda c: {**{n: c[n] for n in "xyp"}, "t": c["t"].astype(object)},
            TypeError,
            "t must be an integer",
        ),
        (
            "float x",
            lambda c: {**{n: c[n] for n in "ytp"}, "x": c["x"].astype(float)},
            TypeError,
            "x must be an integer",
        ),
        (
            "bool x",  # p may be bool (on/off); a coordinate may not: it would read as 0 and 1
            lambda c: {**{n: c[n] for n in "ytp"}, "x": c["x"] > 0},
            TypeError,
            r"x must be an integer array \(pixel column\), got bool",
        ),
        (
            "unequal lengths",
            lambda c: (c["x"], c["y"][:-1], c["t"], c["p"]),
            ValueError,
            "same length",
        ),
        ("missing field", lambda c: c[["x", "y", "t"]], ValueError, "no field 'p'"),
        ("missing key", lambda c: {n: c[n] for n in "xyt"}, ValueError, "no key 'p'"),
        ("list input", lambda c: [list(c[n]) for n in "xytp"], TypeError, "structured NumPy array"),
        (
            "list column",
            lambda c: (list(c["x"]), c["y"], c["t"], c["p"]),
            TypeError,
            "x must be a NumPy array",
        ),
        ("plain array", lambda c: np.zeros((len(c), 4)), TypeError, "structured NumPy array"),
        # The engine would read the data beneath a mask: masked events would count silently.
        ("masked records", lambda c: np.ma.masked_array(c), TypeError, "events is a masked array"),
        (
            "masked column",
            lambda c: (c["x"], c["y"], np.ma.masked_array(c["t"], mask=c["t"] % 2 == 0), c["p"]),
            TypeError,
            "t is a masked array",
        ),
        (
            "2-D column",
            lambda c: (c["x"][:, None], c["y"], c["t"], c["p"]),
            ValueError,
            "x must be 1-D",
        ),
    ]


@pytest.mark.parametrize(("name", "make", "error", "message"), bad_chunks(), ids=[c[0] for c in bad_chunks()])
def test_bad_chunk_is_refused_and_changes_nothing(
    name: str, make: Callable[[np.ndarray], Any], error: type[Exception], message: str
) -> None:
    events = scene_events()
    half = len(events) // 2
    partitioner = astw.Partitioner(CONFIG)
    windows = [window_record(w) for w in partitioner.push(events[:half])]
    state = (partitioner.pushed, partitioner.buffered, partitioner.next_tick)
    with pytest.raises(error, match=message):
        partitioner.push(make(events[half : half + 10]))
    assert (partitioner.pushed, partitioner.buffered, partitioner.next_tick) == state
    windows += [window_record(w) for w in partitioner.push(events[half:])]
    windows += [window_record(w) for w in partitioner.flush()]
    assert windows == records(events)


def test_chunk_before_last_timestamp_names_both() -> None:
    events = scene_events()
    partitioner = astw.Partitioner(CONFIG)
    partitioner.push(events[:100])
    last = int(events["t"][99])
    with pytest.raises(ValueError, match=rf"t\[0\] = {last - 1} is below the last accepted timestamp {last}"):
        partitioner.push(
            {
                "x": events["x"][:1],
                "y": events["y"][:1],
                "t": np.array([last - 1]),
                "p": events["p"][:1],
            }
        )


def test_watermark_refuses_earlier_events() -> None:
    partitioner = astw.Partitioner(CONFIG, t0=0)
    partitioner.advance(1_000)
    chunk = np.zeros(2, dtype=astw.EVENT_DTYPE)
    chunk["t"] = [999, 1_000]
    with pytest.raises(ValueError, match=r"t\[0\] = 999 is below the watermark 1000"):
        partitioner.push(chunk)
    chunk["t"] = [1_000, 1_001]
    partitioner.push(chunk)
    assert partitioner.pushed == 2


def test_t0_after_first_event_is_refused() -> None:
    partitioner = astw.Partitioner(CONFIG, t0=500)
    chunk = np.zeros(1, dtype=astw.EVENT_DTYPE)
    chunk["t"] = 499
    with pytest.raises(ValueError, match=r"t\[0\] = 499 is below t0 = 500"):
        partitioner.push(chunk)
    with pytest.raises(ValueError, match="t0"):
        list(astw.partition(chunk, CONFIG, t0=500))


def test_time_arguments_must_be_integers() -> None:
    with pytest.raises(TypeError, match="t must be an integer timestamp"):
        astw.Partitioner(CONFIG).advance(1.5)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="t0 must be an integer"):
        astw.Partitioner(CONFIG, t0=0.5)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="astw.Config"):
        astw.Partitioner({"width": 3})  # type: ignore[arg-type]


HUGE = 2**70  # beyond 64 bits: Python's conversion would raise a bare OverflowError


def first_window() -> astw.Window:
    return next(astw.partition(scene_events(), CONFIG))


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: astw.Config(width=HUGE, height=24), rf"width must fit in 64 bits .* got {HUGE}"),
        (lambda: astw.Config(width=32, height=24, dt_max=HUGE), "dt_max must fit in 64 bits"),
        (lambda: astw.Config.fixed(32, 24, HUGE), "window must fit in 64 bits"),
        (lambda: astw.Partitioner(CONFIG, t0=HUGE), rf"t0 must lie in -2\^62 ..= 2\^62, got {HUGE}"),
        (lambda: astw.Partitioner(CONFIG).advance(-HUGE), r"t must lie in -2\^62 ..= 2\^62"),
        (lambda: astw.FrameStream(CONFIG, t0=HUGE), "t0 must lie in"),
        (lambda: astw.FrameStream(CONFIG, "voxel", bins=HUGE), "bins must fit in 64 bits"),
        (lambda: astw.frames(scene_events(), CONFIG, t0=HUGE), "t0 must lie in"),
        (lambda: astw.frames(scene_events(), CONFIG, threads=HUGE), "threads must fit in 64 bits"),
        (lambda: astw.channels("stacked_histogram", cutoff=HUGE), "cutoff must fit in 64 bits"),
        (lambda: first_window().to_frame("voxel", bins=HUGE), "bins must fit in 64 bits"),
        (lambda: first_window().to_frame("count", cutoff=-HUGE), "cutoff must fit in 64 bits"),
    ],
)
def test_integers_beyond_64_bits_are_refused_naming_them(call: Callable[[], Any], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        call()


MOST_THREADS = 256  # a pool of threads takes time growing with their square to start
# 4,096 patches: enough for a band per thread, so that an accepted count would start a pool.
BANDED = astw.Config(width=256, height=256, patch_size=4)


def threads_running() -> int:
    return len(os.listdir("/proc/self/task"))


@pytest.mark.parametrize(
    "call",
    [
        lambda threads: astw.Partitioner(BANDED, threads=threads),
        lambda threads: astw.partition(scene_events(), BANDED, threads=threads),
        lambda threads: astw.frames(scene_events(), BANDED, threads=threads),
        lambda threads: astw.FrameStream(BANDED, threads=threads),
        lambda threads: ToASTWFrames(sensor_size=(256, 256, 2), threads=threads),
    ],
)
def test_thread_counts_are_refused_past_the_most_before_any_thread_starts(call: Callable[[int], Any]) -> None:
    for threads in (MOST_THREADS + 1, 40_000):
        before = threads_running()
        message = rf"threads must be a whole number from 1 to 256 .*, got {threads}"
        with pytest.raises(ValueError, match=message):
            call(threads)
        assert threads_running() == before


def test_the_most_threads_give_the_same_windows() -> None:
    assert astw.Partitioner(CONFIG, threads=MOST_THREADS).threads == 1  # fewer patches than threads
    widest = astw.partition(scene_events(), CONFIG, threads=MOST_THREADS)
    assert records(scene_events()) == [window_record(w) for w in widest]


def test_window_to_frame_checks_argument_types() -> None:
    window = first_window()
    with pytest.raises(TypeError, match="bins must be an integer, got 2.5"):
        window.to_frame("voxel", bins=2.5)  # type: ignore[call-overload]
    with pytest.raises(TypeError, match="cutoff must be an integer, got True"):
        window.to_frame("stacked_histogram", cutoff=True)
    assert window.to_frame("stacked_histogram", bins=2, cutoff=np.int32(1)).shape == (4, 24, 32)  # type: ignore[call-overload]


def test_partition_checks_the_whole_stream_first() -> None:
    events = scene_events()
    events["t"][-1] = events["t"][0] - 1
    with pytest.raises(ValueError, match=rf"t\[{len(events) - 1}\]"):
        astw.partition(events, CONFIG)  # raises before the first window, not when iterated


@pytest.mark.parametrize(("field", "value"), [("x", 60_000), ("t", 0)])
def test_a_recording_changed_between_windows_is_refused_not_read_as_it_is_now(field: str, value: int) -> None:
    """Changing the arrays while ``partition`` iterates gave silently wrong windows (times) or
    a PanicException (an x past the sensor): each piece is checked again as it is taken."""
    events = scene_events()
    windows = astw.partition(events, CONFIG, chunk_events=1_000)
    next(windows)
    changed = len(events) // 2
    events[field][changed:] = value
    with pytest.raises(
        ValueError, match=rf"recording changed after it was checked \({field}\[{changed}\] = {value} "
    ):
        list(windows)
    stream, chunk = astw.FrameStream(CONFIG, "count"), scene_events()
    batches = stream.batches(chunk, max_bytes=0)
    next(batches)
    chunk["x"][len(chunk) // 2 :] = 60_000
    with pytest.raises(ValueError, match="the recording changed after it was checked"):
        list(batches)


def test_chunk_sizes_and_checks_take_what_push_takes() -> None:
    events = scene_events()
    sizes: list[tuple[Any, type[Exception]]] = [
        (0, ValueError),
        (-1, ValueError),
        (2**70, ValueError),
        (1.5, TypeError),
    ]
    for size, error in sizes:
        with pytest.raises(error, match="chunk_events must"):
            astw.partition(events, CONFIG, chunk_events=size)
    # check() takes any layout push takes (it took only the engine's prepared layout).
    for stream in (astw.Partitioner(CONFIG), astw.FrameStream(CONFIG, "count")):
        stream.check(events)
        stream.check({"x": events["x"], "y": events["y"], "t": events["t"], "p": events["p"]})
        with pytest.raises(ValueError, match="outside the sensor"):
            stream.check(np.array([(40, 0, 0, 1)], astw.EVENT_DTYPE))
        assert stream.pushed == 0


# --- lifecycle -----------------------------------------------------------------------------


#: A stream of each kind, which the lifecycle and threading tests below both run over.
STREAMS: list[Callable[[], Any]] = [
    lambda: astw.Partitioner(CONFIG),
    lambda: astw.FrameStream(CONFIG, "count"),
]


@pytest.mark.parametrize("make", STREAMS, ids=["windows", "frames"])
def test_a_finished_stream_refuses_more(make: Callable[[], Any]) -> None:
    stream = make()
    stream.push(scene_events()[:50])
    stream.flush()
    assert stream.finished
    calls: list[Callable[[], Any]] = [
        lambda: stream.push(np.zeros(1, astw.EVENT_DTYPE)),
        lambda: stream.advance(10**9),
        stream.flush,
    ]
    for call in calls:
        with pytest.raises(RuntimeError, match="stream is finished .* new Partitioner or FrameStream"):
            call()


@pytest.mark.parametrize("make", STREAMS, ids=["windows", "frames"])
def test_a_stream_says_what_it_holds_and_does_not_pickle(make: Callable[[], Any]) -> None:
    stream = make()
    stream.push(scene_events()[:50])
    name = type(stream).__name__
    assert repr(stream).startswith(f"{name}(Config(width=32") and "pushed=50" in repr(stream)
    with pytest.raises(TypeError, match=f"a {name} holds a live stream's state .* pickle its config"):
        pickle.dumps(stream)


def test_a_frame_streams_repr_names_what_its_frames_are_made_with() -> None:
    config = astw.Config(width=32, height=24)
    stream = astw.FrameStream(config, "stacked_histogram", bins=3, cutoff=4, t0=7, dtype="uint8", ring=2)
    assert repr(stream) == (
        f'FrameStream({config!r}, "stacked_histogram", bins=3, cutoff=4, t0=7, dtype="uint8", ring=2, '
        "pushed=0, buffered=0, finished=False)"
    )
    plain = repr(astw.FrameStream(config, "exp_time_surface", tau=300))
    assert (
        plain == f'FrameStream({config!r}, "exp_time_surface", tau=300, pushed=0, buffered=0, finished=False)'
    )


@pytest.mark.parametrize("make", STREAMS, ids=["windows", "frames"])
def test_a_monitoring_thread_may_read_while_another_pushes(make: Callable[[], Any]) -> None:
    events = scene_events()
    stream = make()
    seen: list[int] = []
    errors: list[BaseException] = []
    done = threading.Event()

    def monitor() -> None:
        try:
            while not done.is_set():
                seen.append(stream.buffered + stream.pushed)
        except BaseException as error:  # pragma: no cover - the failure this test looks for
            errors.append(error)

    watcher = threading.Thread(target=monitor)
    watcher.start()
    out = [stream.push(events[i : i + 97]) for i in range(0, len(events), 97)]
    out.append(stream.flush())
    done.set()
    watcher.join()
    assert not errors and seen
    if isinstance(stream, astw.Partitioner):
        assert [window_record(w) for part in out for w in part] == records(events)
    else:
        _, expected = astw.frames(events, CONFIG, "count")
        np.testing.assert_array_equal(np.concatenate([frames for _, frames in out]), expected)


def test_t0_runs_the_clock_before_events() -> None:
    partitioner = astw.Partitioner(CONFIG, t0=0)
    windows = partitioner.advance(1_000)
    # T_0 = t0 + dt_min; with no event the density is 0, so every patch asks for dt_max.
    assert [(w.t_prev, w.t_end, len(w)) for w in windows] == [(0, 200, 0)]
    assert np.all(windows[0].density == 0.0) and np.all(windows[0].lookback == CONFIG.dt_max)
    assert partitioner.next_tick == 200 + CONFIG.dt_max
    assert [w.t_end for w in partitioner.advance(10_200)] == [5_200, 10_200]
    chunk = np.zeros(1, dtype=astw.EVENT_DTYPE)
    chunk["t"] = 12_000
    partitioner.push(chunk)
    last = partitioner.flush()
    assert [w.t_end for w in last] == [15_200]
    assert last[0].indices.tolist() == [0]


def test_empty_stream_has_no_windows() -> None:
    empty = np.zeros(0, dtype=astw.EVENT_DTYPE)
    assert list(astw.partition(empty, CONFIG)) == []
    partitioner = astw.Partitioner(CONFIG)
    assert partitioner.push(empty) == []
    assert partitioner.advance(10**6) == []
    assert partitioner.flush() == []


@pytest.mark.parametrize("t0", [None, -5_000])
@pytest.mark.parametrize("layout", ["records", "columns"])
def test_partition_crosses_pauses_a_few_windows_at_a_time(t0: int | None, layout: str) -> None:
    """A recording with pauses (between chunks and inside them) and a sparse stretch: the
    iterator crosses them in steps of at most STEP_WINDOWS * dt_min of stream time (one
    push of a 100 s pause at 1 ms windows on 640 x 480 would return 100,000 windows with
    their grids, 30 GB), with the same windows, bit for bit, as one push of everything."""
    config = astw.Config(width=16, height=12, patch_size=4, dt_min=200, dt_max=2_000, t_ref=2_000)
    rng = np.random.default_rng(7)
    parts = [np.sort(rng.integers(0, 30_000, 900))]  # dense
    parts.append(np.sort(rng.integers(2_000_000, 2_030_000, 700)))  # after a 2 s pause
    parts.append(np.arange(3_000_000, 3_000_000 + 200 * 40_000, 40_000))  # sparse: 40 ms apart
    parts.append(np.sort(rng.integers(20_000_000, 20_010_000, 300)))  # after a 12 s pause
    events = np.zeros(sum(map(len, parts)), dtype=astw.EVENT_DTYPE)
    events["t"] = np.concatenate(parts)
    events["x"] = rng.integers(0, 16, len(events))
    events["y"] = rng.integers(0, 12, len(events))
    events["p"] = rng.integers(0, 2, len(events))
    whole = astw.Partitioner(config, t0=t0)
    expected = [window_record(w) for w in whole.push(events) + whole.flush()]
    assert len(expected) > 10_000
    stream = events if layout == "records" else (events["x"], events["y"], events["t"], events["p"])
    # chunk_events=500: pauses between chunks too. After each window the iterator holds what
    # the rest of its engine step returned, so one step's windows are pending + 1 at most.
    windows = astw.partition(stream, config, t0=t0, chunk_events=500)
    got, returned = [], []
    for window in windows:
        got.append(window_record(window))
        returned.append(windows.pending + 1)  # type: ignore[attr-defined]
    assert got == expected
    assert max(returned) <= 2 * astw._astw.STEP_WINDOWS + 1, max(returned)


def test_push_past_a_pause_too_long_for_memory_is_refused_unchanged() -> None:
    partitioner = astw.Partitioner(astw.Config.fixed(640, 480, 1_000))
    event = np.zeros(1, dtype=astw.EVENT_DTYPE)
    assert partitioner.push(event) == []
    late = event.copy()
    late["t"] = 10**12
    with pytest.raises(MemoryError, match=r"at least 1000000000 windows .* advance\(\) through the pause"):
        partitioner.push(late)
    with pytest.raises(MemoryError, match="in steps"):
        partitioner.advance(10**12)
    soon = event.copy()
    soon["t"] = 2_500
    assert [w.t_end for w in partitioner.push(soon)] == [1_000, 2_000]  # nothing had changed


def test_buffer_stays_bounded_on_a_long_stream() -> None:
    """400 copies of a 30 ms scene (1.1 M events): the buffer holds what max(t_ref, dt_max)
    plus one step needs (and the chunk pushed ahead of the clock), at most twice over (a patch's
    bucket is trimmed once half of it is dead), and does not grow with the stream."""
    scene = scene_events()
    span = int(scene["t"][-1] - scene["t"][0]) + 1
    partitioner = astw.Partitioner(CONFIG)
    horizon = max(CONFIG.t_ref, CONFIG.dt_max) + CONFIG.dt_max
    rate = len(scene) / span
    peaks = []
    for repeat in range(400):
        chunk = scene.copy()
        chunk["t"] += repeat * span
        peak = 0
        for part in np.array_split(chunk, 7):
            partitioner.push(part)
            peak = max(peak, partitioner.buffered)
        peaks.append(peak)
    assert partitioner.pushed == 400 * len(scene)
    bound = 2 * rate * horizon * 1.2 + len(scene) / 7
    assert max(peaks) <= bound
    assert max(peaks[300:]) <= max(peaks[:100])  # flat: no growth with the stream's length
    assert max(peaks) < partitioner.pushed / 10


# --- config rules --------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("changes", "name"),
    [
        ({"width": 0}, "width"),
        ({"width": 65536}, "width"),
        ({"height": -3}, "height"),
        ({"patch_size": 0}, "patch_size"),
        ({"gamma": 0.0}, "gamma"),
        ({"gamma": float("inf")}, "gamma"),
        ({"gamma": float("nan")}, "gamma"),
        ({"t_ref": 0}, "t_ref"),
        ({"dt_min": 0}, "dt_min"),
        ({"dt_max": 10, "dt_min": 11}, "dt_max"),
        ({"alpha": 0.0}, "alpha"),
        ({"alpha": 1.01}, "alpha"),
        ({"kernel": 4}, "kernel"),
        ({"kernel": -1}, "kernel"),
        ({"t_ref": 2**40, "kernel": 9, "patch_size": 64}, "t_ref"),
        # More than 2^24 patches: their state would not fit (it was an out-of-memory kill).
        ({"width": 65535, "height": 65535}, "patch_size"),
        ({"width": 4097, "height": 4096, "patch_size": 1}, "patch_size"),
    ],
)
def test_config_rules(changes: dict[str, Any], name: str) -> None:
    with pytest.raises(ValueError, match=rf"^{name} "):
        astw.Config(**{"width": 64, "height": 48, **changes})


def test_the_largest_grid_is_allowed() -> None:
    assert astw.Config(width=4096, height=4096, patch_size=1).grid == (4096, 4096)
    with pytest.raises(ValueError, match=r"at most 16777216 patches .* use a larger patch_size"):
        astw.Config(width=65535, height=65535)


def test_config_types_repr_equality() -> None:
    with pytest.raises(TypeError, match="width must be an integer"):
        astw.Config(width=64.0, height=48)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="gamma must be a real number"):
        astw.Config(width=64, height=48, gamma="1")  # type: ignore[arg-type]
    a, b = astw.Config(width=64, height=48), astw.Config(width=64, height=48, gamma=1.7)
    assert a == b and hash(a) == hash(b) and a != a.replace(kernel=1)
    assert repr(a).startswith("Config(width=64, height=48, patch_size=4")
    assert astw.Config(width=30, height=22).grid == (6, 8)
    with pytest.raises(AttributeError):
        a.width = 3  # type: ignore[misc]


def test_baseline_constructors() -> None:
    fixed = astw.Config.fixed(32, 24, 2_000)
    assert (fixed.dt_min, fixed.dt_max) == (2_000, 2_000)
    windows = list(astw.partition(scene_events(), fixed))
    assert all(np.all(w.lookback == 2_000) for w in windows)
    assert np.all(np.diff([w.t_end for w in windows]) == 2_000)
    with pytest.raises(ValueError, match="window must be >= 1"):
        astw.Config.fixed(32, 24, 0)
    with pytest.raises(TypeError, match="window must be an integer length of time"):
        astw.Config.fixed(32, 24, 1.5)  # type: ignore[arg-type]
    global_ = astw.Config.global_adaptive(32, 24, gamma=0.5)
    assert global_.grid == (1, 1) and global_.gamma == 0.5
    windows = list(astw.partition(scene_events(), global_))
    assert all(w.lookback.shape == (1, 1) for w in windows)
    # A preset's own parameters cannot be changed under its name: fixed(dt_min=5) made
    # adaptive windows from 5 µs to the window.
    presets: list[tuple[Callable[[], Any], str]] = [
        (
            lambda: astw.Config.fixed(32, 24, 1_000, dt_min=5),
            r"Config.fixed\(\) sets dt_min, dt_max; dt_min=",
        ),
        (lambda: astw.Config.global_adaptive(32, 24, kernel=3), r"sets patch_size, kernel; kernel="),
        (lambda: astw.Config.mixed(32, 24, 100, 1_000, controller="paper"), "controller= would change"),
    ]
    for made, message in presets:
        with pytest.raises(TypeError, match=message + ".* give the parameters to Config"):
            made()
    assert astw.Config.fixed(32, 24, 1_000, patch_size=8).grid == (3, 4)


def test_config_pickles_and_is_checked_again_when_unpickled() -> None:
    import pickle

    config = astw.Config(width=64, height=48, gamma=0.25, kernel=5)
    restored = pickle.loads(pickle.dumps(config))
    assert restored == config and hash(restored) == hash(config) and repr(restored) == repr(config)
    assert config.to_dict()["gamma"] == 0.25 and astw.Config(**config.to_dict()) == config
    # A tampered pickle (width -5) is refused as the constructor refuses it, naming the field.
    cls, arguments = config.__reduce__()
    with pytest.raises(ValueError, match="^width must be between 1 and 65535 pixels, got -5"):
        cls(-5, *arguments[1:])
    tampered = pickle.dumps(config).replace(pickle.dumps(64)[2:-1], pickle.dumps(-5)[2:-1], 1)
    with pytest.raises(ValueError, match="^width "):
        pickle.loads(tampered)
    with pytest.raises(TypeError, match='Config has no parameter "colour"; the parameters are width, height'):
        config.replace(colour=1)
    with pytest.raises(ValueError, match="^dt_max must be <= 2\\^61"):
        config.replace(dt_max=2**62)


def test_release_memory_gives_back_the_kept_buffers() -> None:
    events = scene_events()
    for _ in range(3):  # dropped windows and partitioners leave their buffers to the pools
        kept = [w.events for w in astw.partition(events, CONFIG)]
    assert kept and astw.pooled_bytes() > 0
    held = astw.pooled_bytes()
    assert astw.release_memory() >= held > 0
    assert astw.pooled_bytes() == 0
    # Streams work as before after a release, and refill the pools.
    assert [w.t_end for w in astw.partition(events, CONFIG)] == [
        w.t_end for w in astw.partition(events, CONFIG)
    ]


TAMPERED_INDICES = """
import pickle, resource, sys
import numpy as np
import astw
resource.setrlimit(resource.RLIMIT_AS, (1 << 31, 1 << 31))
sys.path.insert(0, {tests!r})
from test_input import first_window
window = first_window()
restore, parts = window.__reduce__()
indices = np.frombuffer(parts[4], np.int64).copy()
indices[-1] = {last}
restored = restore(*parts[:4], indices.tobytes(), parts[5])
assert restored.indices.tolist() == indices.tolist()
assert restored.events.tobytes() == window.events.tobytes() and len(restored) == len(window)
print("ok")
"""


@pytest.mark.parametrize("last", [2**34, 2**40, 2**62])
def test_a_window_restored_with_a_huge_span_of_indices_stays_small(last: int) -> None:
    """Tampered parts whose indices span 2^40 positions used to size a bitmap over the span
    when `.indices` was read (137 GB: the interpreter aborted); a restored window answers with
    the indices it was given, under a 2 GiB address-space limit."""
    code = TAMPERED_INDICES.format(tests=str(Path(__file__).parent), last=last)
    command = [sys.executable, "-c", code]
    result = subprocess.run(command, capture_output=True, text=True, timeout=120, check=False)
    assert result.returncode == 0 and result.stdout.strip() == "ok", result.stderr[-2000:]
