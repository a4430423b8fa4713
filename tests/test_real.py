"""The engine equals the pure-Python oracle on real sensor recordings.

The oracle is O(ticks x events), so the larger recordings are decimated (every n-th event,
still spanning the whole recording; set ASTW_FULL=1 for every event, which takes minutes)."""

from __future__ import annotations

import os
from typing import Any

import numpy as np
import pytest
from conftest import assert_same_as_reference, real_events, window_record

import astw
from astw._reference import reference_windows

FULL = os.environ.get("ASTW_FULL") == "1"

CASES: list[tuple[str, int, int, int, dict[str, Any]]] = [
    # recording, width, height, decimation (every n-th event, to keep the oracle quick while
    # spanning the whole recording), config changes
    (
        "ncars_sample",
        120,
        100,
        1,
        {"dt_min": 200, "dt_max": 20_000, "t_ref": 20_000, "gamma": 0.01},
    ),
    ("ncars_sample", 120, 100, 1, {"patch_size": 2, "dt_min": 200, "dt_max": 20_000, "gamma": 0.3}),
    (
        "ncars_sample",
        120,
        100,
        1,
        {"patch_size": 16, "kernel": 7, "t_ref": 20_000, "dt_min": 300, "gamma": 0.004},
    ),
    ("ncars_sample", 120, 100, 1, {"kernel": 1, "alpha": 1.0, "dt_min": 100, "gamma": 0.2}),
    (
        "sparklers_evt2",
        640,
        480,
        20,
        {"patch_size": 16, "kernel": 7, "dt_min": 250, "gamma": 0.08, "dt_max": 20_000},
    ),
    (
        "sparklers_evt2",
        640,
        480,
        20,
        {"kernel": 1, "dt_min": 500, "dt_max": 8_000, "t_ref": 10_000, "gamma": 0.1},
    ),
    (
        "sparklers_evt2",
        640,
        480,
        40,
        {"patch_size": 2, "kernel": 1, "dt_min": 2_000, "gamma": 0.05},
    ),
    (
        "driving_evt3",
        1280,
        720,
        8,
        {"patch_size": 16, "dt_min": 100, "gamma": 0.003, "t_ref": 2_000, "dt_max": 3_000},
    ),
    (
        "driving_evt3",
        1280,
        720,
        8,
        {
            "patch_size": 32,
            "kernel": 7,
            "alpha": 0.2,
            "dt_min": 100,
            "dt_max": 3_000,
            "gamma": 0.004,
        },
    ),
]


@pytest.mark.parametrize(("name", "width", "height", "every", "changes"), CASES)
def test_engine_equals_oracle_on_recording(
    name: str, width: int, height: int, every: int, changes: dict[str, Any]
) -> None:
    events = real_events(name)
    if not FULL:
        events = events[::every]
    config = astw.Config(width=width, height=height, **changes)
    reference = reference_windows(events["x"], events["y"], events["t"], events["p"], config)
    windows = list(astw.partition(events, config))
    assert_same_as_reference(windows, reference)
    # Coverage on real data: every event lies in the window whose tick first exceeds it.
    covered = np.zeros(len(events), dtype=bool)
    for window in windows:
        covered[window.indices] = True
    assert covered.all()
    assert len(windows) >= 10, "a case should exercise many ticks"


def test_whole_recording_streams_like_one_shot() -> None:
    events = real_events("sparklers_evt2")
    config = astw.Config(width=640, height=480, dt_min=500)
    whole = [w.t_end for w in astw.partition(events, config)]
    partitioner = astw.Partitioner(config)
    streamed = []
    rng = np.random.default_rng(5)
    cuts = np.sort(rng.integers(0, len(events), 40))
    for start, stop in zip(np.r_[0, cuts], np.r_[cuts, len(events)]):
        streamed += [w.t_end for w in partitioner.push(events[start:stop])]
    streamed += [w.t_end for w in partitioner.flush()]
    assert streamed == whole
    assert len(whole) > 20


@pytest.mark.parametrize("name", ["sparklers_evt2", "driving_evt3"])
def test_threads_give_the_same_windows_on_real_recordings(name: str) -> None:
    # Patches of 1 and 2 make grids large enough for the window starts to run in bands too.
    events = real_events(name)
    width, height = (640, 480) if name == "sparklers_evt2" else (1280, 720)
    for patch_size in (1, 2, 4):
        config = astw.Config(
            width=width, height=height, patch_size=patch_size, dt_min=200, dt_max=5_000, t_ref=5_000
        )
        one = [window_record(w) for w in astw.partition(events, config, threads=1)]
        assert len(one) >= 4
        assert [window_record(w) for w in astw.partition(events, config, threads=2)] == one
        partitioner = astw.Partitioner(config, threads=2)
        streamed = []
        for start in range(0, len(events), 30_000):
            streamed += partitioner.push(events[start : start + 30_000])
        streamed += partitioner.flush()
        assert [window_record(w) for w in streamed] == one


@pytest.mark.parametrize("name", ["sparklers_evt2", "driving_evt3"])
def test_frame_streams_on_two_threads_give_the_same_frames(name: str) -> None:
    events = real_events(name)
    width, height = (640, 480) if name == "sparklers_evt2" else (1280, 720)
    config = astw.Config(width=width, height=height, patch_size=2, dt_min=500, dt_max=5_000, t_ref=5_000)
    _, expected = astw.frames(events, config, "count", dtype="int16", threads=1)
    for ring in (None, 2):
        stream = astw.FrameStream(config, "count", dtype="int16", threads=2, ring=ring)
        assert stream.threads == 2
        got = [
            stream.push(events[start : start + 30_000])[1].copy() for start in range(0, len(events), 30_000)
        ]
        got.append(stream.flush()[1])
        assert np.concatenate(got).tobytes() == expected.tobytes()


def test_partitions_in_a_row_give_the_same_windows() -> None:
    # Each partitioner takes over the (emptied) buffers the last dropped one left, sized for
    # another grid in between: nothing of the earlier recording may reach the windows.
    events = real_events("sparklers_evt2")
    config = astw.Config(width=640, height=480, dt_min=500)

    def summary(config: astw.Config) -> list[tuple[int, bytes, bytes]]:
        return [(w.t_end, w.lookback.tobytes(), w.indices.tobytes()) for w in astw.partition(events, config)]

    first = summary(config)
    other = summary(astw.Config(width=640, height=480, patch_size=2))
    assert len(other) != len(first)
    assert summary(config) == first
    assert sum(len(indices) for *_, indices in first) // 8 > len(events)


def test_windows_read_late_or_on_another_thread_select_the_same() -> None:
    # A window reads its events from the partitioner's buffer until it is dt_max old, then
    # holds a copy: windows kept to the end (most copied), read at once (never copied), or
    # read on another thread while the stream goes on must all select the same events.
    import threading

    events = real_events("sparklers_evt2")
    config = astw.Config(width=640, height=480, t_ref=20_000, dt_max=20_000)
    at_once = [(w.indices.copy(), w.events.tobytes()) for w in astw.partition(events, config)]
    kept = list(astw.partition(events, config))
    assert [w.indices.tolist() for w in kept] == [indices.tolist() for indices, _ in at_once]
    assert [w.events.tobytes() for w in kept] == [records for _, records in at_once]
    selected = kept[len(kept) // 2]
    assert np.array_equal(selected.events["t"], events["t"][selected.indices])

    partitioner = astw.Partitioner(config)
    half = len(events) // 2
    early = partitioner.push(events[:half])
    reads: list[list[list[int]]] = []

    def read() -> None:
        reads.extend([w.indices.tolist() for w in early] for _ in range(3))

    reader = threading.Thread(target=read)
    reader.start()
    for start in range(half, len(events), 5_000):
        partitioner.push(events[start : start + 5_000])
    reader.join()
    assert reads == [[indices.tolist() for indices, _ in at_once[: len(early)]]] * 3
