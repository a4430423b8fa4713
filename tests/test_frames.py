"""Representations (SPEC.md section 5): vectors, oracle, frames vs to_frame, label times."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import load_vector, needs_vectors, real_events, vector_events, vector_paths

import astw
from astw._reference import reference_frame, reference_windows
from astw.synthetic import bars

FRAME_VECTORS = [p for p in vector_paths() if p.stem in ("hvs", "edges")] or [Path("absent")]
SCENE = bars(48, 32, speeds=(300, 3000), duration=40_000, noise_rate=30.0, seed=11).events
CONFIG = astw.Config(width=48, height=32, dt_min=300, dt_max=8_000, t_ref=8_000)


@pytest.mark.parametrize("path", FRAME_VECTORS, ids=[p.stem for p in FRAME_VECTORS])
@pytest.mark.parametrize("kind", astw.KINDS)
def test_vector_frames(path: Path, kind: str) -> None:
    needs_vectors()
    vector = load_vector(path)
    events = vector_events(vector)
    config = astw.Config(**vector["config"])
    windows = list(astw.partition(events, config))
    t_end, frames = astw.frames(events, config, kind)
    checked = 0
    for index, want in enumerate(vector["windows"]):
        if "frames" not in want:
            continue
        expected = np.array(want["frames"][kind], dtype=np.float32)
        np.testing.assert_allclose(windows[index].to_frame(kind), expected, atol=1e-6, rtol=0)
        np.testing.assert_allclose(frames[index], expected, atol=1e-6, rtol=0)
        assert t_end[index] == want["t_end"]
        checked += 1
    assert checked >= 2


REAL = [
    ("ncars_sample", 120, 100, 1, {"dt_min": 500, "dt_max": 20_000, "gamma": 0.01}),
    (
        "sparklers_evt2",
        640,
        480,
        20,
        {"patch_size": 8, "dt_min": 1_000, "dt_max": 20_000, "gamma": 0.1},
    ),
    (
        "driving_evt3",
        1280,
        720,
        8,
        {"patch_size": 16, "dt_min": 500, "dt_max": 3_000, "gamma": 0.003},
    ),
]


@pytest.mark.parametrize(("name", "width", "height", "every", "changes"), REAL)
@pytest.mark.parametrize("kind", astw.KINDS)
def test_real_frames_equal_oracle(
    name: str, width: int, height: int, every: int, changes: dict[str, Any], kind: str
) -> None:
    events = real_events(name)[::every]
    config = astw.Config(width=width, height=height, **changes)
    reference = reference_windows(events["x"], events["y"], events["t"], events["p"], config)
    t_end, frames = astw.frames(events, config, kind)
    assert len(frames) == len(reference)
    # A few windows spread over the recording, including the first and the last.
    picks = sorted({0, len(reference) // 3, (2 * len(reference)) // 3, len(reference) - 1})
    for index in picks:
        expected = reference_frame(
            reference[index], events["x"], events["y"], events["t"], events["p"], config, kind
        )
        np.testing.assert_allclose(frames[index], np.array(expected, dtype=np.float32), atol=1e-6, rtol=0)
        assert t_end[index] == reference[index]["t_end"]


@pytest.mark.parametrize("kind", astw.KINDS)
def test_frames_stack_to_frame(kind: str) -> None:
    windows = list(astw.partition(SCENE, CONFIG))
    t_end, frames = astw.frames(SCENE, CONFIG, kind, threads=2)
    assert frames.dtype == np.float32 and frames.flags.c_contiguous
    assert frames.shape[0] == len(windows) and frames.shape[2:] == (32, 48)
    np.testing.assert_array_equal(t_end, [w.t_end for w in windows])
    np.testing.assert_array_equal(frames, np.stack([w.to_frame(kind) for w in windows]))


@pytest.mark.parametrize(
    ("kind", "bins", "channels"),
    [
        ("count", None, 2),
        ("binary", None, 1),
        ("time_surface", None, 2),
        ("voxel", None, 5),
        ("voxel", 3, 3),
        ("stacked_histogram", None, 20),
        ("stacked_histogram", 4, 8),
    ],
)
def test_channels(kind: str, bins: int | None, channels: int) -> None:
    _, frames = astw.frames(SCENE, CONFIG, kind, bins=bins)
    assert frames.shape[1:] == (channels, 32, 48)
    assert astw.channels(kind, bins=bins) == channels


def test_threads_give_identical_output() -> None:
    for kind in astw.KINDS:
        one = astw.frames(SCENE, CONFIG, kind, threads=1)
        for threads in (2, 256):  # more threads than frames: only as many start
            many = astw.frames(SCENE, CONFIG, kind, threads=threads)
            np.testing.assert_array_equal(one[0], many[0])
            assert one[1].tobytes() == many[1].tobytes()


ADAPTIVE = astw.Config(width=640, height=480, dt_min=500, dt_max=30_000, t_ref=30_000)


@pytest.mark.parametrize(
    ("kind", "config"),
    [
        ("count", ADAPTIVE),
        ("voxel", ADAPTIVE),
        ("time_surface", astw.Config.fixed(640, 480, 2_000)),
        ("voxel", astw.Config.global_adaptive(640, 480)),
    ],
)
def test_threads_agree_on_a_real_recording_with_label_times(kind: str, config: astw.Config) -> None:
    # Each window's own to_frame; one thread partitions and renders from the streaming
    # buckets; more group the recording by patch and render from that (fixed windows and one
    # patch, on any number of threads: each window's range of the stream, grouped on the
    # spot): every frame must come out the same, bit for bit, for every window and for
    # unsorted, repeated label times between and on the ticks.
    events = real_events("sparklers_evt2")[::4]
    one = astw.frames(events, config, kind, threads=1)
    windows = list(astw.partition(events, config))
    np.testing.assert_array_equal(one[0], [w.t_end for w in windows])
    assert one[1].tobytes() == np.stack([w.to_frame(kind) for w in windows]).tobytes()
    for threads in (2, 3):
        other = astw.frames(events, config, kind, threads=threads)
        np.testing.assert_array_equal(one[0], other[0])
        assert one[1].tobytes() == other[1].tobytes()
    ticks = one[0]
    at = np.concatenate([ticks[::-7], ticks[5:40] + 1, ticks[10:12], [int(events["t"][-1]) + 10**6]])
    sampled = astw.frames(events, config, kind, at=at, threads=1)
    for threads in (2, 3):
        other = astw.frames(events, config, kind, at=at, threads=threads)
        np.testing.assert_array_equal(sampled[0], other[0])
        assert sampled[1].tobytes() == other[1].tobytes()


def test_values_are_in_range() -> None:
    _, surface = astw.frames(SCENE, CONFIG, "time_surface")
    assert surface.max() <= 1.0 and surface.min() >= 0.0 and (surface > 0).any()
    _, count = astw.frames(SCENE, CONFIG, "count")
    # One bin spans the whole window: the histogram is the count clipped at the cutoff.
    _, histogram = astw.frames(SCENE, CONFIG, "stacked_histogram", bins=1, cutoff=2)
    assert count.max() > 2
    np.testing.assert_array_equal(histogram, np.minimum(count, 2.0))
    _, binary = astw.frames(SCENE, CONFIG, "binary")
    np.testing.assert_array_equal(binary[:, 0], (count.sum(axis=1) > 0).astype(np.float32))
    _, voxel = astw.frames(SCENE, CONFIG, "voxel")
    # Each event adds its sign split between bins: the bins sum to ON minus OFF counts.
    np.testing.assert_allclose(voxel.sum(axis=1), count[:, 1] - count[:, 0], atol=1e-4)


def test_label_times() -> None:
    windows = list(astw.partition(SCENE, CONFIG))
    ticks = np.array([w.t_end for w in windows])
    k = len(ticks) // 2
    at = np.array([ticks[k], ticks[k] - 1, ticks[k] + 1, ticks[0], ticks[-1] + 10**6, ticks[k]])
    t_end, frames = astw.frames(SCENE, CONFIG, "count", at=at)
    # The latest window with t_end <= time; ties take the window ending exactly there.
    np.testing.assert_array_equal(t_end, [ticks[k], ticks[k - 1], ticks[k], ticks[0], ticks[-1], ticks[k]])
    assert frames.shape == (6, 2, 32, 48)
    for row, time in enumerate(t_end):
        np.testing.assert_array_equal(
            frames[row], windows[int(np.searchsorted(ticks, time))].to_frame("count")
        )
    with pytest.raises(
        ValueError, match=rf"requested time {ticks[0] - 1} \(at\[1\]\) is before the first tick"
    ):
        astw.frames(SCENE, CONFIG, "count", at=[ticks[0], ticks[0] - 1])
    empty_t, empty = astw.frames(SCENE, CONFIG, "count", at=np.array([], dtype=np.int64))
    assert empty.shape == (0, 2, 32, 48) and empty_t.shape == (0,)
    with pytest.raises(TypeError, match="at must be integer timestamps"):
        astw.frames(SCENE, CONFIG, at=[0.5])


@pytest.mark.parametrize(
    "config",
    [CONFIG.replace(controller="occupancy"), astw.Config.mixed(CONFIG.width, CONFIG.height, 400, 20_000)],
    ids=["occupancy", "events"],
)
def test_times_before_a_waiting_first_tick_take_empty_frames(config: astw.Config) -> None:
    """A controller whose first tick waits for its events (docs/algorithm.md) answers a time
    between t_start + dt_min and that tick with an empty frame ending at t_start, never with a
    later window (which would hold events from after the time), whoever renders it."""
    windows = list(astw.partition(SCENE, config, t0=0))
    first = windows[0].t_end
    assert first > config.dt_min + 1, "the scene must make the first tick wait"
    at = np.array([config.dt_min, first - 1, first, windows[1].t_end + 5])
    expected_t = [0, 0, first, windows[1].t_end]
    expected = np.stack(
        [np.zeros_like(windows[0].to_frame("count"))] * 2
        + [windows[0].to_frame("count"), windows[1].to_frame("count")]
    )
    garbage = np.full((len(at), *expected.shape[1:]), 7, np.float32)
    for threads in (1, 2):
        for out in (None, garbage.copy()):
            t_end, frames = astw.frames(SCENE, config, "count", t0=0, at=at, threads=threads, out=out)
            np.testing.assert_array_equal(t_end, expected_t)
            assert frames.tobytes() == expected.tobytes()
    for ring in (None, 2):
        stream = astw.FrameStream(config, "count", t0=0, at=at, ring=ring)
        pieces = [stream.push(chunk) for chunk in np.array_split(SCENE, 7)] + [stream.flush()]
        np.testing.assert_array_equal(np.concatenate([t for t, _ in pieces]), expected_t)
        assert np.concatenate([f for _, f in pieces]).tobytes() == expected.tobytes()
    stream = astw.FrameStream(config, "count", t0=0, at=at)
    t_end, frames = stream.push(SCENE, out=garbage.copy())
    assert t_end.tolist() == expected_t[: len(t_end)] and len(t_end) >= 3
    assert frames.tobytes() == expected[: len(t_end)].tobytes()


def test_empty_windows_are_zero_frames() -> None:
    events = np.zeros(2, dtype=astw.EVENT_DTYPE)
    events["t"] = [0, 100_000]
    config = astw.Config(width=20, height=10, dt_min=1_000, dt_max=1_000)
    t_end, frames = astw.frames(events, config, "voxel")
    assert frames.shape == (101, 5, 10, 20)
    assert np.count_nonzero(frames[1:-1]) == 0
    t_end, frames = astw.frames(np.zeros(0, dtype=astw.EVENT_DTYPE), config, "count")
    assert frames.shape == (0, 2, 10, 20)  # (K, C, H, W): never swapped, even when empty
    with pytest.raises(ValueError, match="the stream is empty"):
        astw.frames(np.zeros(0, dtype=astw.EVENT_DTYPE), config, "count", at=[5])


def test_last_event_is_kept() -> None:
    """An event exactly on the last boundary is in the final window (Tonic drops it)."""
    events = np.zeros(3, dtype=astw.EVENT_DTYPE)
    events["t"] = [0, 500, 1_000]
    config = astw.Config(width=4, height=4, dt_min=1_000, dt_max=1_000)
    t_end, frames = astw.frames(events, config, "count")
    assert list(t_end) == [1_000, 2_000]
    assert frames.sum() == 3


def test_polarity_by_value_leaves_input_alone() -> None:
    events = np.zeros(4, dtype=[("x", "<i8"), ("y", "<i8"), ("t", "<i8"), ("p", "?")])
    events["t"] = [0, 1, 2, 3]
    events["p"] = [True, False, True, True]
    before = events.copy()
    _, voxel = astw.frames(events, astw.Config(width=4, height=4), "voxel", bins=1)
    assert voxel.sum() == 2.0  # three ON (+1) and one OFF (-1)
    assert events.tobytes() == before.tobytes()


def test_bad_representation_arguments() -> None:
    with pytest.raises(ValueError, match='unknown frame kind "histogram"'):
        astw.frames(SCENE, CONFIG, "histogram")
    with pytest.raises(ValueError, match='bins applies to .* not to "time_surface"'):
        astw.frames(SCENE, CONFIG, "time_surface", bins=3)
    with pytest.raises(ValueError, match="bins must be between 1 and 1024"):
        astw.frames(SCENE, CONFIG, "voxel", bins=0)
    with pytest.raises(ValueError, match="cutoff must be >= 1"):
        astw.frames(SCENE, CONFIG, "stacked_histogram", cutoff=0)
    with pytest.raises(ValueError, match="threads must be"):
        astw.frames(SCENE, CONFIG, threads=0)
    window = next(iter(astw.partition(SCENE, CONFIG)))
    with pytest.raises(ValueError, match="unknown frame kind"):
        window.to_frame("nope")
    # astw.channels checks the same arguments the same way, without any events.
    with pytest.raises(ValueError, match='bins applies to .* not to "count"'):
        astw.channels("count", bins=2)
    with pytest.raises(ValueError, match="cutoff must be >= 1"):
        astw.channels("stacked_histogram", cutoff=-1)
    with pytest.raises(TypeError, match="bins must be an integer"):
        astw.channels("voxel", bins=2.5)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="kind must be one of"):
        astw.channels(None)  # type: ignore[arg-type]


@pytest.mark.parametrize("threads", [1, 2])
def test_frames_too_large_for_memory_are_refused_before_any_work(threads: int) -> None:
    events = np.zeros(2, dtype=astw.EVENT_DTYPE)
    events["t"] = [0, 10**12]  # 10^9 windows of 1 ms: 2.5 PB of count frames
    for config in (astw.Config.fixed(640, 480, 1_000), astw.Config(width=640, height=480)):
        with pytest.raises(MemoryError, match=r"at least \d+ x 2457600 bytes.*sample fewer times with at="):
            astw.frames(events, config, "count", threads=threads)
    # The same stream sampled at a few times is fine, and sparse frames stay out of memory.
    at = [1_000, 10**12 + 1_000]  # the windows of the two events
    t_end, frames = astw.frames(events, astw.Config.fixed(640, 480, 1_000), at=at, threads=threads)
    assert t_end.tolist() == at and frames.sum() == 2.0


def test_one_frame_too_large_for_memory_raises_memory_error() -> None:
    # 20 channels of 65535 x 65535 float32: 343 GB for a single frame.
    huge = astw.Config(width=65_535, height=65_535, patch_size=256)
    with pytest.raises(MemoryError, match="rendering one frame would take 343586898000 bytes.* fewer bins"):
        astw.FrameStream(huge, "stacked_histogram")
    events = np.zeros(2, dtype=astw.EVENT_DTYPE)
    events["t"] = [0, 5_000]
    window = next(iter(astw.partition(events, huge)))
    with pytest.raises(MemoryError, match="rendering one frame would take 343586898000 bytes.* fewer bins"):
        window.to_frame("stacked_histogram")
    with pytest.raises(MemoryError, match="rendering one frame would take 343586898000 bytes.* fewer bins"):
        astw.frames(events, huge, "stacked_histogram", threads=1)


def test_frame_stream_refuses_a_pause_too_long_for_memory_and_goes_on() -> None:
    stream = astw.FrameStream(astw.Config.fixed(640, 480, 1_000), "count")
    event = np.zeros(1, dtype=astw.EVENT_DTYPE)
    assert len(stream.push(event)[0]) == 0
    late = event.copy()
    late["t"] = 10**12
    with pytest.raises(MemoryError, match="at least 1000000000 x 2457600 bytes"):
        stream.push(late)
    with pytest.raises(MemoryError, match="sample fewer times"):
        stream.advance(10**12)
    soon = event.copy()
    soon["t"] = 2_500
    t_end, frames = stream.push(soon)  # refused calls changed nothing
    assert t_end.tolist() == [1_000, 2_000] and frames.sum() == 1.0


def burst_then(pause: int, width: int, height: int, per_ms: int) -> tuple[np.ndarray, np.ndarray]:
    """50 ms of uniform events at `per_ms` per millisecond, then a few after `pause` µs."""
    rng = np.random.default_rng(8)
    n = 50 * per_ms
    busy = np.zeros(n, astw.EVENT_DTYPE)
    busy["x"], busy["y"] = rng.integers(0, width, n), rng.integers(0, height, n)
    busy["t"], busy["p"] = np.sort(rng.integers(0, 50_000, n)), rng.integers(0, 2, n)
    late = busy[:5].copy()
    late["t"] = 50_000 + pause + np.arange(5)
    return busy, late


def test_a_push_after_a_minute_without_events_fits_the_frames_it_completes() -> None:
    """A camera that saw nothing for a minute: the bound of a frame per dt_min (59,989) is
    far above the 512 frames of out=, so the push counts the frames it completes (an empty
    stretch's windows grow to dt_max) and takes them: the frames of a stream that advanced
    through the pause in steps."""
    config = astw.Config(width=64, height=48)
    busy, late = burst_then(60_000_000, 64, 48, 300)
    into, stepped = (astw.FrameStream(config, "count", dtype="int16") for _ in range(2))
    out = np.zeros((512, 2, 48, 64), np.int16)
    expected: list[tuple[np.ndarray, np.ndarray]] = []
    for part in np.array_split(busy, 50):
        into.push(part, out=out)
        expected.append(stepped.push(part))
    assert into.most_frames(late) > 59_000
    expected = [stepped.advance(t) for t in range(1_000_000, 60_050_000, 1_000_000)]
    expected.append(stepped.push(late))
    t_end, frames = into.push(late, out=out)
    assert 60 < len(t_end) < 512 and frames.base is out
    np.testing.assert_array_equal(t_end, np.concatenate([t for t, _ in expected]))
    assert frames.tobytes() == np.concatenate([x for _, x in expected]).tobytes()


def test_a_push_after_ten_minutes_without_events_is_taken_on_a_large_sensor() -> None:
    """1280 x 720: the bound (600,001 windows of 0.9 MB grids) cannot be reserved, so the push
    counts its windows first; they are few (dt_max = 10 s) and the push takes them."""
    config = astw.Config(width=1280, height=720, dt_max=10_000_000)
    busy, late = burst_then(600_000_000, 1280, 720, 20_000)
    direct, stepped = astw.Partitioner(config), astw.Partitioner(config)
    for part in np.array_split(busy, 50):
        direct.push(part)
        stepped.push(part)
    ends = [w.t_end for t in range(10_000_000, 600_050_000, 10_000_000) for w in stepped.advance(t)]
    ends += [w.t_end for w in stepped.push(late)]
    assert [w.t_end for w in direct.push(late)] == ends and 60 < len(ends) < 200


def test_torch_takes_frames_without_copy() -> None:
    torch = pytest.importorskip("torch")
    _, frames = astw.frames(SCENE, CONFIG, "count")
    tensor = torch.from_numpy(frames)
    assert tensor.data_ptr() == frames.ctypes.data


@pytest.mark.parametrize("kind", ["count", "voxel", "stacked_histogram"])
def test_frame_stream_equals_frames_however_split(kind: str) -> None:
    t_end, frames = astw.frames(SCENE, CONFIG, kind)
    rng = np.random.default_rng(4)
    for _ in range(3):
        stream = astw.FrameStream(CONFIG, kind)
        cuts = np.sort(rng.integers(0, len(SCENE), 9))
        parts = [stream.push(SCENE[a:b]) for a, b in zip(np.r_[0, cuts], np.r_[cuts, len(SCENE)])]
        parts.append(stream.flush())
        np.testing.assert_array_equal(np.concatenate([p[0] for p in parts]), t_end)
        assert np.concatenate([p[1] for p in parts]).tobytes() == frames.tobytes()
        assert all(p[1].shape[1:] == frames.shape[1:] for p in parts)


def test_frame_stream_answers_label_times_on_the_fly() -> None:
    windows = list(astw.partition(SCENE, CONFIG))
    ticks = np.array([w.t_end for w in windows])
    at = np.sort(np.r_[ticks[[1, 3, 3]], ticks[4] + 7, ticks[-1] + 50])
    expected_t, expected = astw.frames(SCENE, CONFIG, "binary", at=at)
    stream = astw.FrameStream(CONFIG, "binary", at=at)
    half = len(SCENE) // 2
    first = stream.push(SCENE[:half])
    rest = stream.push(SCENE[half:])
    last = stream.flush()
    got_t = np.concatenate([first[0], rest[0], last[0]])
    np.testing.assert_array_equal(got_t, expected_t)
    assert np.concatenate([first[1], rest[1], last[1]]).tobytes() == expected.tobytes()
    assert len(first[0]) > 0  # answered before the stream ended
    with pytest.raises(ValueError, match="non-decreasing"):
        astw.FrameStream(CONFIG, at=[5, 3])
    early = astw.FrameStream(CONFIG, at=[int(SCENE["t"][0])])
    with pytest.raises(ValueError, match="before the first tick"):
        early.push(SCENE[:10])
    assert early.pushed == 0


@pytest.mark.parametrize(("name", "width", "height", "every", "changes"), REAL)
def test_exponential_time_surface_equals_oracle(
    name: str, width: int, height: int, every: int, changes: dict[str, Any]
) -> None:
    """``exp(-(t_end - t_last) / tau)`` of each pixel's latest event in its patch's window,
    against the oracle's loops, on every thread count, whole and streamed."""
    events = real_events(name)[::every]
    config = astw.Config(width=width, height=height, **changes)
    reference = reference_windows(events["x"], events["y"], events["t"], events["p"], config)
    tau = 2 * config.dt_min
    t_end, frames = astw.frames(events, config, "exp_time_surface", tau=tau)
    picks = sorted({0, len(reference) // 2, len(reference) - 1})
    for index in picks:
        expected = reference_frame(
            reference[index],
            events["x"],
            events["y"],
            events["t"],
            events["p"],
            config,
            "exp_time_surface",
            tau=tau,
        )
        np.testing.assert_allclose(frames[index], np.array(expected, dtype=np.float32), atol=1e-6, rtol=0)
    assert frames.max() <= 1.0 and frames.min() >= 0.0 and frames.any()
    _, threaded = astw.frames(events, config, "exp_time_surface", tau=tau, threads=2)
    assert threaded.tobytes() == frames.tobytes()
    stream = astw.FrameStream(config, "exp_time_surface", tau=tau)
    parts = [stream.push(events[i : i + 7_777])[1] for i in range(0, len(events), 7_777)] + [
        stream.flush()[1]
    ]
    assert np.concatenate(parts).tobytes() == frames.tobytes()


def test_exponential_time_surface_arguments() -> None:
    window = next(iter(astw.partition(SCENE, CONFIG)))
    assert window.to_frame("exp_time_surface", tau=1_000).shape == (2, 32, 48)
    assert astw.channels("exp_time_surface", tau=5) == 2
    with pytest.raises(ValueError, match='"exp_time_surface" needs tau'):
        astw.frames(SCENE, CONFIG, "exp_time_surface")
    with pytest.raises(ValueError, match="tau must be >= 1"):
        astw.channels("exp_time_surface", tau=0)
    with pytest.raises(ValueError, match='tau applies to "exp_time_surface" only, not to "count"'):
        window.to_frame("count", tau=10)
    with pytest.raises(TypeError, match="tau must be an integer"):
        astw.FrameStream(CONFIG, "exp_time_surface", tau=2.5)  # type: ignore[arg-type]
