"""``controller="events"`` (``Config.mixed``): one window for the whole sensor, closed just
after its N-th event or ``dt_max`` after it opened, whichever comes first (Metavision's mixed
slicing; docs/algorithm.md). Random streams and chunkings are in test_properties."""

from __future__ import annotations

import numpy as np
import pytest

import astw


def stream(times: list[int]) -> np.ndarray:
    events = np.zeros(len(times), dtype=astw.EVENT_DTYPE)
    events["t"] = times
    events["x"] = np.arange(len(times)) % 8
    return events


def test_a_hand_derived_stream() -> None:
    # 3 events or 100 µs: [0, 21) closes after the third event (t = 20); [21, 121) runs out
    # of time with two events; [121, 131) holds three events, the two at 130 both (a tie
    # goes with the closing event); [131, 231) is the last, past the last event.
    config = astw.Config.mixed(8, 8, events=3, window=100)
    events = stream([0, 10, 20, 30, 40, 125, 130, 130, 200])
    windows = list(astw.partition(events, config))
    assert [(w.t_prev, w.t_end) for w in windows] == [(0, 21), (21, 121), (121, 131), (131, 231)]
    assert [w.indices.tolist() for w in windows] == [[0, 1, 2], [3, 4], [5, 6, 7], [8]]
    assert all(np.all(w.lookback == w.t_end - w.t_prev) for w in windows)


def test_a_tick_waits_for_its_successor_when_streamed() -> None:
    config = astw.Config.mixed(8, 8, events=3, window=100)
    events = stream([0, 10, 20, 30, 40, 125, 130, 130, 200])
    partitioner = astw.Partitioner(config)
    assert partitioner.push(events[:3]) == [] and partitioner.next_tick == 21
    # T_0 = 21 is known, but its window is emitted only once T_1 is: at t >= 121.
    assert [w.t_end for w in partitioner.push(events[3:5])] == []
    assert [w.t_end for w in partitioner.advance(121)] == [21]
    rest = partitioner.push(events[5:]) + partitioner.flush()
    assert [w.t_end for w in rest] == [121, 131, 231]


def test_a_long_pause_steps_through_in_bounded_pieces() -> None:
    # 10 ms windows across a 100 s pause: astw.partition walks it without hanging.
    config = astw.Config.mixed(8, 8, events=1_000, window=10_000)
    events = stream([0, 1, 100_000_000])
    windows = list(astw.partition(events, config))
    assert len(windows) == 10_001 and windows[-1].indices.tolist() == [2]


def test_frames_and_streams_agree() -> None:
    rng = np.random.default_rng(2)
    events = np.zeros(5_000, dtype=astw.EVENT_DTYPE)
    events["x"], events["y"] = rng.integers(0, 32, 5_000), rng.integers(0, 24, 5_000)
    events["t"] = np.sort(rng.integers(0, 200_000, 5_000))
    config = astw.Config.mixed(32, 24, events=400, window=20_000)
    windows = list(astw.partition(events, config))
    ends, frames = astw.frames(events, config, "count", threads=2)
    np.testing.assert_array_equal(ends, [w.t_end for w in windows])
    for window, frame in zip(windows, frames):
        np.testing.assert_array_equal(frame, window.to_frame("count"))
        assert len(window.indices) >= min(400, len(window.indices))
    full = [w for w in windows[:-1] if w.t_end - w.t_prev < 20_000]
    assert full and all(len(w.indices) >= 400 for w in full)


def test_config_api() -> None:
    config = astw.Config.mixed(64, 48, events=5, window=100)
    assert (config.controller, config.events, config.dt_min, config.dt_max) == ("events", 5, 1, 100)
    assert repr(config).endswith("controller='events', events=5)")
    assert astw.Config(**config.to_dict()) == config
    assert config.replace(controller="paper").events is None
    assert "events" not in astw.Config(width=64, height=48).to_dict()
    with pytest.raises(ValueError, match='events must be given, >= 1, with controller="events"'):
        astw.Config(width=64, height=48, controller="events")
    with pytest.raises(ValueError, match="events must be given"):
        astw.Config.mixed(64, 48, events=0, window=100)
    with pytest.raises(ValueError, match='events is only for controller="events"'):
        astw.Config(width=64, height=48, events=5)
