"""Hypothesis properties over random streams, configs and chunkings (SPEC.md section 3), for
every controller (the occupancy and event-count ones of docs/algorithm.md)."""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
from conftest import assert_same_as_reference, window_record
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import astw
from astw._reference import reference_windows

settings.register_profile("astw", deadline=None, suppress_health_check=[HealthCheck.too_slow])
settings.load_profile("astw")


CONTROLLERS: list[Literal["paper", "occupancy", "events"]] = ["paper", "occupancy", "events"]


@st.composite
def configs(draw: st.DrawFn) -> astw.Config:
    dt_min = draw(st.integers(1, 40))
    return astw.Config(
        width=draw(st.integers(1, 24)),
        height=draw(st.integers(1, 20)),
        patch_size=draw(st.integers(1, 6)),
        gamma=draw(st.sampled_from([0.05, 0.3, 1.0, 1.7, 4.0])),
        t_ref=draw(st.integers(1, 400)),
        dt_min=dt_min,
        dt_max=draw(st.integers(dt_min, dt_min * 30)),
        alpha=draw(st.sampled_from([0.2, 0.5, 0.9, 1.0])),
        kernel=draw(st.sampled_from([1, 3, 5])),
        controller=(controller := draw(st.sampled_from(CONTROLLERS))),
        events=draw(st.integers(1, 30)) if controller == "events" else None,
    )


@st.composite
def streams(draw: st.DrawFn, config: astw.Config, max_events: int = 150) -> np.ndarray:
    n = draw(st.integers(0, max_events))
    # Steps: mostly small, many ties, a few gaps longer than t_ref.
    step = st.one_of(
        st.just(0),
        st.integers(0, 5),
        st.integers(0, 60),
        st.integers(config.t_ref, 3 * config.t_ref),
    )
    steps = draw(st.lists(step, min_size=n, max_size=n))
    events = np.zeros(n, dtype=astw.EVENT_DTYPE)
    events["t"] = draw(st.integers(-1000, 1000)) + np.cumsum(np.array(steps, dtype=np.int64))
    events["x"] = draw(st.lists(st.integers(0, config.width - 1), min_size=n, max_size=n))
    events["y"] = draw(st.lists(st.integers(0, config.height - 1), min_size=n, max_size=n))
    events["p"] = draw(st.lists(st.integers(0, 1), min_size=n, max_size=n))
    return events


def oracle(events: np.ndarray, config: astw.Config, t0: int | None = None) -> list[dict[str, Any]]:
    return reference_windows(events["x"], events["y"], events["t"], events["p"], config, t0=t0)


@given(st.data())
def test_engine_equals_oracle(data: st.DataObject) -> None:
    config = data.draw(configs())
    events = data.draw(streams(config))
    t0 = None
    if len(events) and data.draw(st.booleans()):
        t0 = int(events["t"][0]) - data.draw(st.integers(0, 3 * config.dt_max))
    assert_same_as_reference(list(astw.partition(events, config, t0=t0)), oracle(events, config, t0))


@given(st.data())
def test_chunking_invariance(data: st.DataObject) -> None:
    """Any split into pushes (empty and one-event chunks, watermarks between them, ticks
    falling inside chunks) gives the one-shot windows bit for bit, whether each window is read
    at once or kept and read at the end (by then most hold copies of their events)."""
    config = data.draw(configs())
    events = data.draw(streams(config))
    whole = [window_record(w) for w in astw.partition(events, config)]
    cuts = sorted(data.draw(st.lists(st.integers(0, len(events)), max_size=12)))
    partitioner = astw.Partitioner(config)
    kept: list[astw.Window] = []
    early: list[tuple[Any, ...]] = []
    for start, stop in zip([0, *cuts], [*cuts, len(events)]):
        chunk = events[start:stop]
        kept += partitioner.push(chunk)
        if stop < len(events) and data.draw(st.booleans()):
            # A watermark no later than the next event keeps the stream the same.
            low = int(events["t"][stop - 1]) if stop else int(events["t"][0]) - 50
            watermark = data.draw(st.integers(low, int(events["t"][stop])))
            kept += partitioner.advance(watermark)
        if data.draw(st.booleans()):
            early = [window_record(w) for w in kept]  # read now: their indices are kept
    kept += partitioner.flush()
    assert [window_record(w) for w in kept] == whole
    assert early == whole[: len(early)]
    assert [w.events.tobytes() for w in kept] == [w.events.tobytes() for w in astw.partition(events, config)]


@given(st.data())
def test_coverage_and_determinism(data: st.DataObject) -> None:
    config = data.draw(configs())
    events = data.draw(streams(config))
    windows = list(astw.partition(events, config))
    again = list(astw.partition(events, config))
    assert [window_record(w) for w in windows] == [window_record(w) for w in again]
    ticks = np.array([w.t_end for w in windows], dtype=np.int64)
    for e, t in enumerate(events["t"]):
        first = int(np.searchsorted(ticks, t, side="right"))  # first tick exceeding t
        assert e in windows[first].indices
        assert windows[first].t_prev <= t < windows[first].t_end
    for window in windows:
        assert np.all(np.diff(window.indices) > 0)
        assert np.all(window.lookback >= window.t_end - window.t_prev)
        assert np.all((window.lookback >= config.dt_min) & (window.lookback <= config.dt_max))


@given(st.data())
def test_causality(data: st.DataObject) -> None:
    """Window k depends only on events with t < T_k: rewrite everything from T_k on."""
    config = data.draw(configs())
    events = data.draw(streams(config))
    windows = list(astw.partition(events, config))
    if not windows:
        return
    k = data.draw(st.integers(0, len(windows) - 1))
    t_end = windows[k].t_end
    changed = events.copy()
    later = changed["t"] >= t_end
    rng = np.random.default_rng(data.draw(st.integers(0, 2**32 - 1)))
    changed["x"][later] = rng.integers(0, config.width, later.sum())
    changed["y"][later] = rng.integers(0, config.height, later.sum())
    changed["t"][later] += np.sort(rng.integers(0, 500, later.sum()))
    rewritten = list(astw.partition(changed, config))
    assert window_record(rewritten[k]) == window_record(windows[k])


@given(st.data())
def test_fixed_windows_are_fixed_slices(data: st.DataObject) -> None:
    """dt_min = dt_max = w: window k is exactly [t_start + k w, t_start + (k + 1) w)."""
    base = data.draw(configs())
    w = data.draw(st.integers(1, 200))
    # Counted windows close early by design; the other controllers are fixed at one length.
    config = base.replace(
        dt_min=w, dt_max=w, controller="paper" if base.controller == "events" else base.controller
    )
    events = data.draw(streams(config))
    windows = list(astw.partition(events, config))
    if not len(events):
        assert windows == []
        return
    t = events["t"]
    t_start = int(t[0])
    assert len(windows) == (int(t[-1]) - t_start) // w + 1
    for k, window in enumerate(windows):
        lo, hi = t_start + k * w, t_start + (k + 1) * w
        assert (window.t_prev, window.t_end) == (lo, hi)
        assert np.all(window.lookback == w)
        expected = np.arange(np.searchsorted(t, lo), np.searchsorted(t, hi))
        np.testing.assert_array_equal(window.indices, expected)
        assert len(window) == len(expected) and window.events.tobytes() == events[expected].tobytes()


@given(st.data())
def test_refused_chunk_changes_nothing(data: st.DataObject) -> None:
    config = data.draw(configs())
    events = data.draw(streams(config))
    whole = [window_record(w) for w in astw.partition(events, config)]
    cut = data.draw(st.integers(0, len(events)))
    partitioner = astw.Partitioner(config)
    streamed = [window_record(w) for w in partitioner.push(events[:cut])]
    bad = events[cut:].copy()
    if len(bad):
        bad["x"][data.draw(st.integers(0, len(bad) - 1))] = config.width  # off the sensor
    else:
        bad = np.zeros(1, dtype=astw.EVENT_DTYPE)
        bad["y"] = config.height
    before = (partitioner.pushed, partitioner.buffered, partitioner.next_tick)
    try:
        partitioner.push(bad)
    except ValueError:
        pass
    else:
        raise AssertionError("an event off the sensor was accepted")
    assert (partitioner.pushed, partitioner.buffered, partitioner.next_tick) == before
    streamed += [window_record(w) for w in partitioner.push(events[cut:])]
    streamed += [window_record(w) for w in partitioner.flush()]
    assert streamed == whole


@given(st.data())
def test_frames_agree_on_every_thread_count(data: st.DataObject) -> None:
    # One thread renders from the streaming buckets, several from the recording grouped by
    # patch (windows planned by the counting pass, or handed out by a second clock run when
    # their lookbacks are too large to keep): all must give the same frames, bit for bit,
    # and equal the windows' own to_frame.
    config = data.draw(configs())
    events = data.draw(streams(config))
    if not len(events):
        return
    kind = data.draw(st.sampled_from(astw.KINDS))
    at = None
    if data.draw(st.booleans()):
        first, last = int(events["t"][0]) + config.dt_min, int(events["t"][-1]) + 2 * config.dt_max
        at = np.array(data.draw(st.lists(st.integers(first, last), min_size=1, max_size=8)), dtype=np.int64)
    one = astw.frames(events, config, kind, at=at, threads=1)
    for threads in (2, 3):
        other = astw.frames(events, config, kind, at=at, threads=threads)
        np.testing.assert_array_equal(one[0], other[0])
        assert one[1].tobytes() == other[1].tobytes()
    if at is None:
        windows = list(astw.partition(events, config))
        np.testing.assert_array_equal(one[1], np.stack([w.to_frame(kind) for w in windows]))


def large_stream(seed: int, width: int, height: int, n: int) -> np.ndarray:
    """A uniform stream over a large sensor with a dense moving bar, 8 Mev/s."""
    rng = np.random.default_rng(seed)
    events = np.zeros(n, dtype=astw.EVENT_DTYPE)
    events["t"] = np.sort(rng.integers(0, n // 8, n))
    bar = rng.random(n) < 0.3
    events["x"] = np.where(
        bar, (events["t"] // 50 + rng.integers(0, 16, n)) % width, rng.integers(0, width, n)
    )
    events["y"] = rng.integers(0, height, n)
    events["p"] = rng.integers(0, 2, n)
    return events


@settings(max_examples=6)
@given(st.data())
def test_threads_change_no_window(data: st.DataObject) -> None:
    """On 2 and 3 threads (bands of patches, large enough chunks and grids for the workers to
    take them) the windows, their indices and events equal one thread's, however the stream
    is split, read at once or kept to the end."""
    patch_size = data.draw(st.sampled_from([2, 4]))
    config = astw.Config(width=1280, height=720, patch_size=patch_size, dt_max=8_000, t_ref=8_000)
    events = large_stream(data.draw(st.integers(0, 2**32)), 1280, 720, 240_000)
    one = [window_record(w) for w in astw.partition(events, config, threads=1)]
    assert len(one) >= 4
    cuts = sorted(data.draw(st.lists(st.integers(0, len(events)), max_size=6)))
    for threads in (2, 3):
        assert [window_record(w) for w in astw.partition(events, config, threads=threads)] == one
        partitioner = astw.Partitioner(config, threads=threads)
        assert partitioner.threads == threads
        kept: list[astw.Window] = []
        for start, stop in zip([0, *cuts], [*cuts, len(events)]):
            kept += partitioner.push(events[start:stop])
        kept += partitioner.flush()
        assert [window_record(w) for w in kept] == one


FILTERS = {
    "refractory": astw.filters.Refractory,
    "hot_pixels": astw.filters.HotPixels,
    "background": astw.filters.BackgroundActivity,
}


def chain_of(config: astw.Config, chain: list[tuple[str, int]]) -> list[Any]:
    """Fresh filters of the chain `(name, period)`, each holding no state yet."""
    return [FILTERS[name](config.width, config.height, period) for name, period in chain]


@given(st.data())
def test_frame_stream_equals_frames_however_split(data: st.DataObject) -> None:
    """A `FrameStream` of any kind, dtype, filter chain, sampling (`at`), ring and thread
    count gives `frames`' frames on the whole stream bit for bit, however the stream is split
    and taken (`push`, `batches` of any size, `advance` to the last event between chunks)."""
    config = data.draw(configs())
    events = data.draw(streams(config))
    kind = data.draw(st.sampled_from(astw.KINDS))
    options: dict[str, Any] = {"dtype": data.draw(st.sampled_from(["float32", "int16", "uint8"]))}
    if kind in ("voxel", "stacked_histogram"):
        options["bins"] = data.draw(st.integers(1, 4))
    if kind == "exp_time_surface":
        options["tau"] = data.draw(st.integers(1, 3 * config.dt_max))
    chain = data.draw(st.lists(st.tuples(st.sampled_from(sorted(FILTERS)), st.integers(1, 80)), max_size=2))
    kept = astw.filters.through(chain_of(config, chain), events)
    if len(kept) and data.draw(st.booleans()):
        # At or after the first tick, which comes within dt_max of the first kept event.
        first = int(kept["t"][0]) + config.dt_max
        at = data.draw(st.lists(st.integers(first, first + 2 * config.dt_max), min_size=1, max_size=6))
        options["at"] = np.array(sorted(at), dtype=np.int64)
    threads = data.draw(st.sampled_from([1, 2]))
    whole = astw.frames(
        events,
        config,
        kind,
        **options,
        threads=threads,
        filters=chain_of(config, chain),
    )
    stream = astw.FrameStream(
        config,
        kind,
        **options,
        ring=data.draw(st.sampled_from([None, 1, 3])),
        threads=3 - threads,
        filters=chain_of(config, chain),
    )
    cuts = sorted(data.draw(st.lists(st.integers(0, len(events)), max_size=8)))
    taken: list[tuple[np.ndarray, np.ndarray]] = []
    for start, stop in zip([0, *cuts], [*cuts, len(events)]):
        chunk = events[start:stop]
        if data.draw(st.booleans()):
            max_bytes = data.draw(st.integers(0, 4 * config.width * config.height * 4))
            taken += [(t.copy(), f.copy()) for t, f in stream.batches(chunk, max_bytes=max_bytes)]
        else:
            t_end, frames = stream.push(chunk)
            taken.append((t_end.copy(), frames.copy()))  # a ring's buffer is reused
        # A watermark no later than a kept event still to come keeps the stream the same.
        if len(chunk) and len(kept) and kept["t"][-1] >= chunk["t"][-1] and data.draw(st.booleans()):
            t_end, frames = stream.advance(int(chunk["t"][-1]))
            taken.append((t_end.copy(), frames.copy()))
    t_end, frames = stream.flush()
    taken.append((t_end, frames))
    np.testing.assert_array_equal(np.concatenate([t for t, _ in taken]), whole[0])
    streamed = np.concatenate([f for _, f in taken])
    assert streamed.dtype == whole[1].dtype and streamed.tobytes() == whole[1].tobytes()
