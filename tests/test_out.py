"""Frames into memory the caller owns: ``out=`` on ``frames``, ``FrameStream.push/advance/flush``
and ``Window.to_frame``, and a ``FrameStream`` ring of reused buffers."""

from __future__ import annotations

import pickle
from typing import Any

import numpy as np
import pytest

import astw
from astw.synthetic import bars

CONFIG = astw.Config(width=96, height=64, dt_max=20_000, t_ref=20_000)


def scene() -> np.ndarray:
    return bars(96, 64, speeds=(300, 3000), duration=120_000, noise_rate=30.0, seed=3).events


class DLPackOnly:
    """A tensor-like object that shares its memory through DLPack only, as a PyTorch tensor does."""

    def __init__(self, array: np.ndarray) -> None:
        self.array = array

    def __dlpack__(self, **kwargs: Any) -> Any:
        return self.array.__dlpack__(**kwargs)

    def __dlpack_device__(self) -> Any:
        return self.array.__dlpack_device__()


class Tensor(DLPackOnly):
    """DLPack and views by slicing, as a PyTorch tensor has: what comes back is a tensor too."""

    def __getitem__(self, item: Any) -> Tensor:
        return Tensor(self.array[item])


@pytest.mark.parametrize("dtype", ["float32", "int16", "uint8"])
@pytest.mark.parametrize("threads", [1, 2])
def test_frames_into_out_equal_new_frames_and_reuse_it(dtype: str, threads: int) -> None:
    events = scene()
    t_end, expected = astw.frames(events, CONFIG, "count", dtype=dtype, threads=threads)
    out = np.full((len(t_end) + 3, *expected.shape[1:]), 77, dtype=dtype)  # garbage, 3 to spare
    for _ in range(2):
        got_t, got = astw.frames(events, CONFIG, "count", threads=threads, out=out)  # dtype from out
        assert np.shares_memory(got, out) and got.shape == expected.shape
        np.testing.assert_array_equal(got_t, t_end)
        assert got.tobytes() == expected.tobytes()
    assert (out[len(t_end) :] == 77).all(), "frames past K are left alone"
    # Through DLPack (a tensor), written in place.
    shared = np.zeros_like(out)
    _, got = astw.frames(events, CONFIG, "count", threads=threads, out=DLPackOnly(shared))
    assert shared[: len(t_end)].tobytes() == expected.tobytes() and np.shares_memory(got, shared)
    # A tensor that slices comes back as itself, its first K frames.
    tensor = Tensor(np.zeros_like(out))
    _, got = astw.frames(events, CONFIG, "count", threads=threads, out=tensor)
    assert isinstance(got, Tensor) and got.array.shape == expected.shape
    assert np.shares_memory(got.array, tensor.array) and got.array.tobytes() == expected.tobytes()


def test_frames_out_is_checked_with_advice() -> None:
    events = scene()
    t_end, frames = astw.frames(events, CONFIG, "count")
    k = len(t_end)
    cases: list[tuple[Any, dict[str, Any], type[Exception], str]] = [
        (np.zeros((k - 1, 2, 64, 96), np.float32), {}, ValueError, rf"shape \(K, 2, 64, 96\) with K >= {k}"),
        (np.zeros((k, 1, 64, 96), np.float32), {}, ValueError, "must have shape"),
        (np.zeros((k, 2, 96, 64), np.float32).transpose(0, 1, 3, 2), {}, ValueError, "C-contiguous"),
        (
            np.zeros((k, 2, 64, 96), np.int16),
            {"dtype": "uint8"},
            ValueError,
            'out= is int16 but dtype="uint8"',
        ),
        (np.zeros((k, 2, 64, 96), np.float64), {}, TypeError, "float32, int16 or uint8"),
        ([0.0] * 10, {}, TypeError, "NumPy array, a tensor"),
    ]
    readonly = np.zeros((k, 2, 64, 96), np.float32)
    readonly.flags.writeable = False
    cases.append((readonly, {}, ValueError, "writable"))
    for out, options, error, message in cases:
        with pytest.raises(error, match=message):
            astw.frames(events, CONFIG, "count", out=out, **options)
    assert frames.sum() > 0


@pytest.mark.parametrize("kind", ["count", "voxel", "stacked_histogram"])
def test_stream_frames_into_out_and_a_ring_equal_new_frames(kind: str) -> None:
    events = scene()
    t_end, expected = astw.frames(events, CONFIG, kind, dtype="int16")
    into = astw.FrameStream(CONFIG, kind, dtype="int16")
    ringed = astw.FrameStream(CONFIG, kind, dtype="int16", ring=2)
    got: list[np.ndarray] = []
    ring_frames: list[np.ndarray] = []
    cuts = np.linspace(0, len(events), 40).astype(int)
    for start, stop in zip(cuts[:-1], cuts[1:]):
        chunk = events[start:stop]
        out = np.full((into.most_frames(chunk), *expected.shape[1:]), -5, np.int16)
        got.append(into.push(chunk, out=out)[1].copy())
        ring_frames.append(ringed.push(chunk)[1].copy())
    out = np.zeros((64, *expected.shape[1:]), np.int16)
    got.append(into.flush(out=out)[1].copy())
    ring_frames.append(ringed.flush()[1].copy())
    assert np.concatenate(got).tobytes() == expected.tobytes()
    assert np.concatenate(ring_frames).tobytes() == expected.tobytes()


def test_a_ring_reuses_its_buffers_and_a_returned_frame_lasts_until_it_comes_round() -> None:
    events = scene()
    stream = astw.FrameStream(CONFIG, "count", ring=2)
    chunks = np.array_split(events, 30)
    calls = [stream.push(chunk)[1] for chunk in chunks]
    with_frames = [(i, frames) for i, frames in enumerate(calls) if len(frames)]
    bases = {id(frames.base) for _, frames in with_frames}
    assert len(bases) <= 4, "two buffers (each grown at most once)"
    # The latest call's frames are intact; one made N calls earlier shares its buffer.
    expected = astw.FrameStream(CONFIG, "count")
    fresh = [expected.push(chunk)[1] for chunk in chunks]
    last = with_frames[-1][0]
    assert calls[last].tobytes() == fresh[last].tobytes()
    assert np.shares_memory(calls[last], calls[last - 2]) or len(calls[last - 2]) == 0


def test_a_ring_buffer_too_small_for_a_call_is_made_anew_and_the_call_completes() -> None:
    events = scene()
    stream = astw.FrameStream(CONFIG, "count", ring=1)
    reference = astw.FrameStream(CONFIG, "count")
    cut = len(events) // 40
    small, large = events[:cut], events[cut:]
    first = stream.push(small)[1]
    assert first.tobytes() == reference.push(small)[1].tobytes() and len(first) > 0
    assert first.base is not None
    room = first.base.shape[0]
    expected_t, expected = reference.push(large)
    assert len(expected_t) > room, "the second call needs a larger buffer"
    t_end, frames = stream.push(large)
    np.testing.assert_array_equal(t_end, expected_t)
    assert frames.tobytes() == expected.tobytes()
    assert frames.base is not None and frames.base.shape[0] > room
    assert not np.shares_memory(frames, first)


def test_stream_out_too_small_is_refused_unchanged() -> None:
    events = scene()
    stream = astw.FrameStream(CONFIG, "count")
    reference = astw.FrameStream(CONFIG, "count")
    chunk = events[: len(events) // 2]
    expected_t, expected = reference.push(chunk)
    # Where out= is below the bound of a frame per dt_min, the frames are counted first.
    most, needed = stream.most_frames(chunk), len(expected_t)
    assert most >= needed >= 2
    with pytest.raises(
        ValueError, match=rf"out= holds {needed - 1} frames, and this call may complete up to {needed}"
    ):
        stream.push(chunk, out=np.zeros((needed - 1, 2, 64, 96), np.float32))
    assert stream.pushed == 0
    with pytest.raises(ValueError, match="out= must be float32 like the stream's frames"):
        stream.push(chunk, out=np.zeros((most, 2, 64, 96), np.int16))
    t_end, frames = stream.push(chunk, out=np.zeros((needed, 2, 64, 96), np.float32))
    np.testing.assert_array_equal(t_end, expected_t)
    assert frames.tobytes() == expected.tobytes()
    rest = events[len(events) // 2 :]
    _, expected = reference.push(rest)
    _, frames = stream.push(rest, out=Tensor(np.zeros((stream.most_frames(rest), 2, 64, 96), np.float32)))
    assert isinstance(frames, Tensor) and frames.array.tobytes() == expected.tobytes()
    # flush(out=) gives out's own type back (the stubs say so: mypy checks this line).
    tensor: Tensor = stream.flush(out=Tensor(np.zeros((8, 2, 64, 96), np.float32)))[1]
    assert isinstance(tensor, Tensor)
    with pytest.raises(ValueError, match="ring must be a number of buffers from 1 to 1024"):
        astw.FrameStream(CONFIG, "count", ring=0)


def test_an_out_overlapping_the_events_is_refused_unchanged() -> None:
    events = scene()
    _, expected = astw.frames(events, CONFIG, "count", dtype="int16")
    # One block of memory: the frames' room first, the events after it.
    room = expected.nbytes
    block = np.zeros(room + events.nbytes, np.uint8)
    inside = block[room:].view(astw.EVENT_DTYPE)
    inside[:] = events
    apart = block[:room].view(np.int16).reshape(expected.shape)
    overlapping = block[room : 2 * room].view(np.int16).reshape(expected.shape)
    advice = "out= overlaps an array this call reads .* pass an out= of its own memory"
    with pytest.raises(ValueError, match=advice):
        astw.frames(inside, CONFIG, "count", out=overlapping)
    stream = astw.FrameStream(CONFIG, "count", dtype="int16")
    with pytest.raises(ValueError, match=advice):
        stream.push(inside, out=overlapping[: stream.most_frames(inside)])
    assert stream.pushed == 0 and inside.tobytes() == events.tobytes()
    # Memory beside the events, not overlapping them, takes the frames.
    _, frames = astw.frames(inside, CONFIG, "count", out=apart)
    assert frames.tobytes() == expected.tobytes() and inside.tobytes() == events.tobytes()


@pytest.mark.parametrize("dtype", ["float32", "int16", "uint8"])
def test_window_to_frame_into_out(dtype: str) -> None:
    window = max(astw.partition(scene(), CONFIG), key=len)
    expected = window.to_frame("stacked_histogram", dtype=dtype)
    out = np.full(expected.shape, 9, dtype)
    got = window.to_frame("stacked_histogram", out=out)
    assert np.shares_memory(got, out) and out.tobytes() == expected.tobytes()
    tensor = Tensor(np.zeros_like(out))
    assert window.to_frame("stacked_histogram", out=tensor) is tensor
    assert tensor.array.tobytes() == expected.tobytes()
    with pytest.raises(ValueError, match=r"out= must have shape \(20, 64, 96\)"):
        window.to_frame("stacked_histogram", out=np.zeros((2, 64, 96), dtype))
    buffer = bytearray(expected.nbytes)  # any writable buffer, as uint8
    if dtype == "uint8":
        view = np.frombuffer(buffer, np.uint8).reshape(expected.shape)
        window.to_frame("stacked_histogram", out=view)
        assert bytes(buffer) == expected.tobytes()


def test_pinned_torch_tensor_takes_the_frames_in_place() -> None:
    torch = pytest.importorskip("torch")
    events = scene()
    t_end, expected = astw.frames(events, CONFIG, "count", dtype="int16")
    tensor = torch.zeros((len(t_end), *expected.shape[1:]), dtype=torch.int16)
    astw.frames(events, CONFIG, "count", out=tensor)
    assert tensor.numpy().tobytes() == expected.tobytes()


def test_a_refused_chunk_leaves_the_ring_where_it_was() -> None:
    events = scene()
    half = len(events) // 2
    ringed = astw.FrameStream(CONFIG, "count", ring=1)
    reference = astw.FrameStream(CONFIG, "count")
    first = ringed.push(events[:half])[1]
    kept = first.copy()
    late = events[half:].copy()
    late["t"][0] = late["t"][-1] + 10  # out of time order
    with pytest.raises(ValueError, match="time order|below"):
        ringed.push(late)
    assert first.tobytes() == kept.tobytes(), "the refused call wrote nothing"
    assert reference.push(events[:half])[1].tobytes() == kept.tobytes()
    assert ringed.push(events[half:])[1].tobytes() == reference.push(events[half:])[1].tobytes()


def test_an_out_given_to_a_ring_stream_is_written_and_the_ring_left_as_it_was() -> None:
    events = scene()
    first, second, third = np.array_split(events, 3)
    ringed = astw.FrameStream(CONFIG, "count", ring=2)
    reference = astw.FrameStream(CONFIG, "count")
    ring_frames = ringed.push(first)[1]
    kept = ring_frames.copy()
    out = np.full((ringed.most_frames(second), 2, 64, 96), 7.0, np.float32)
    t_end, given = ringed.push(second, out=out)
    assert len(given) and np.shares_memory(given, out)
    third_frames = ringed.push(third)[1]
    assert ring_frames.tobytes() == kept.tobytes() == reference.push(first)[1].tobytes()
    assert given.tobytes() == reference.push(second)[1].tobytes()
    assert third_frames.tobytes() == reference.push(third)[1].tobytes()
    # The ring's next buffer was still the second: the first call's frames are intact.
    assert len(third_frames) and not np.shares_memory(third_frames, ring_frames)


def test_a_batch_budget_that_is_not_a_byte_count_is_refused_naming_it() -> None:
    """PyO3's conversion raised a bare OverflowError for a negative or a 70-bit budget."""
    stream, events = astw.FrameStream(CONFIG, "count"), scene()
    refused: list[tuple[Any, type[Exception], str]] = [
        (-1, ValueError, "max_bytes must be >= 0"),
        (2**70, ValueError, "max_bytes must fit in 64 bits"),
        (1.5, TypeError, "max_bytes must be a whole number of bytes, got 1.5"),
    ]
    for budget, error, message in refused:
        with pytest.raises(error, match=message):
            stream.batches(events, max_bytes=budget)
    assert stream.pushed == 0
    assert sum(len(frames) for _, frames in stream.batches(events, max_bytes=0)) > 1


def test_batches_come_in_the_streams_dtype() -> None:
    events = scene()
    batched = astw.FrameStream(CONFIG, "count", dtype="uint8")
    pushed = astw.FrameStream(CONFIG, "count", dtype="uint8")
    budget = 9 * 2 * 64 * 96  # nine uint8 count frames
    frames = [x for _, x in batched.batches(events, max_bytes=budget)]
    assert len(frames) > 1 and all(x.dtype == np.uint8 and x.nbytes <= budget for x in frames)
    assert np.concatenate(frames).tobytes() == pushed.push(events)[1].tobytes()
    assert batched.dtype == np.uint8
    # The budget counts the stream's own bytes: nine frames batch alike in any dtype.
    wide = astw.FrameStream(CONFIG, "count").batches(events, max_bytes=budget * 4)
    assert [len(x) for _, x in wide] == [len(x) for x in frames]


@pytest.mark.parametrize("threads", [1, 2])
def test_indices_into_a_reused_buffer_equal_each_windows_indices(threads: int) -> None:
    events = scene()
    partitioner = astw.Partitioner(CONFIG, threads=threads)
    out = np.full(len(events) + 5, -7, np.int64)
    windows = []
    for chunk in np.array_split(events, 37):
        for window in partitioner.push(chunk):
            got = window.indices_into(out)
            assert got.base is out and got.tobytes() == window.indices.tobytes()
            assert (out[len(window) :] == -7).all(), "slots past the window's indices are left alone"
            out[: len(window)] = -7
            windows.append(window)
    windows += partitioner.flush()
    # Windows read after later ticks, and restored ones, read alike.
    for window in windows[::7] + [pickle.loads(pickle.dumps(windows[-3]))]:
        np.testing.assert_array_equal(window.indices_into(out), window.indices)
    tensor = Tensor(np.zeros(len(events), np.int64))
    got = windows[-1].indices_into(tensor)
    assert isinstance(got, Tensor) and got.array.tobytes() == windows[-1].indices.tobytes()
    assert sum(len(window) for window in windows) > len(events)


def test_indices_into_is_checked_with_advice_and_writes_nothing_it_refuses() -> None:
    window = max(astw.partition(scene(), CONFIG), key=len)
    short = np.full(len(window) - 1, 5, np.int64)
    with pytest.raises(
        ValueError, match=f"holds {len(window) - 1} indices but this window selects {len(window)}"
    ):
        window.indices_into(short)
    assert (short == 5).all()
    readonly = np.zeros(len(window), np.int64)
    readonly.flags.writeable = False
    cases: list[tuple[Any, type[Exception], str]] = [
        (np.zeros(len(window), np.int32), TypeError, "must be int64 for indices, got int32"),
        (np.zeros((2, len(window)), np.int64), ValueError, r"one-dimensional, got shape \[2, "),
        (np.zeros(2 * len(window), np.int64)[::2], ValueError, "C-contiguous"),
        (readonly, ValueError, "writable"),
        ([0] * len(window), TypeError, "NumPy array, a tensor"),
    ]
    for out, error, message in cases:
        with pytest.raises(error, match=message):
            window.indices_into(out)
    buffer = memoryview(bytearray(8 * len(window))).cast("q")  # a writable int64 buffer
    assert window.indices_into(buffer).tobytes() == window.indices.tobytes() == bytes(buffer)
