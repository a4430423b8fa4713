"""The synthetic scene generator and the quickstart built on it."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

import astw
from astw.quickstart import summarize
from astw.synthetic import bars, write_dat


def test_bars_are_seeded_sorted_and_on_the_sensor() -> None:
    a = bars(64, 48, speeds=(100, 1000), duration=50_000, noise_rate=5.0, seed=3)
    b = bars(64, 48, speeds=(100, 1000), duration=50_000, noise_rate=5.0, seed=3)
    c = bars(64, 48, speeds=(100, 1000), duration=50_000, noise_rate=5.0, seed=4)
    assert a.events.tobytes() == b.events.tobytes()
    assert a.events.tobytes() != c.events.tobytes()
    assert a.events.dtype == astw.EVENT_DTYPE
    assert np.all(np.diff(a.events["t"]) >= 0)
    assert a.events["x"].max() < 64 and a.events["y"].max() < 48


def test_event_rate_is_two_edges_times_speed_times_edge_length() -> None:
    scene = bars(100, 40, speeds=(250, 2500), duration=200_000, jitter=0, seed=1)
    for index, lane in enumerate(scene.lanes):
        crossings = int(lane.speed * 0.2)
        expected = 2 * crossings * (lane.bottom - lane.top)
        mine = scene.object == index
        assert mine.sum() == expected
        assert np.all(scene.speed[mine] == lane.speed)
        rows = scene.events["y"][mine]
        assert rows.min() == lane.top and rows.max() == lane.bottom - 1
        # Leading edge ON, trailing edge OFF, in equal numbers.
        assert (scene.events["p"][mine] == 1).sum() == expected // 2


def test_bars_move_at_their_speed() -> None:
    scene = bars(400, 10, speeds=(1000,), duration=100_000, jitter=0, bar_width=3, seed=0)
    on = scene.events[(scene.events["p"] == 1) & (scene.events["y"] == 0)]
    # One column per millisecond at 1000 px/s: x advances by one (mod width) each 1000 µs.
    steps = np.diff(on["x"].astype(int)) % 400
    assert np.all(steps == 1)
    assert np.all(np.diff(on["t"]) == 1000)


def test_noise_is_labelled_and_near_its_rate() -> None:
    scene = bars(50, 50, speeds=(10,), duration=1_000_000, noise_rate=2.0, seed=5)
    noise = (scene.object == -1).sum()
    assert abs(noise - 2.0 * 50 * 50) < 5 * np.sqrt(5000)
    assert np.all(scene.speed[scene.object == -1] == 0)


def test_bad_scene_arguments_are_refused() -> None:
    for speed in (0, -100, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="speeds must be finite and > 0"):
            bars(10, 10, speeds=(speed,))
    for noise in (-1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="noise_rate must be finite and >= 0"):
            bars(10, 10, noise_rate=noise)
    with pytest.raises(ValueError, match="speeds must give 1 to height = 2 bars .* got 3"):
        bars(10, 2, speeds=(1, 2, 3))
    # Each argument by the engine's own rules: a width past 16 bits would wrap in the events'
    # uint16 x, a t_start near 2^63 would wrap their times, a float duration gave no events.
    refused: list[tuple[dict[str, Any], type[Exception], str]] = [
        ({"width": 70_000}, ValueError, "width must be between 1 and 65535 pixels, got 70000"),
        ({"width": 64.0}, TypeError, "width must be an integer number of pixels, got 64.0"),
        ({"speeds": ()}, ValueError, "speeds must give 1 to height = 10 bars"),
        ({"speeds": "fast"}, TypeError, "speeds must be a real number, got 'f'"),
        ({"duration": 1.5}, TypeError, "duration must be a whole number >= 1, got 1.5"),
        ({"bar_width": 0}, ValueError, "bar_width must be a whole number >= 1, got 0"),
        ({"noise_rate": "1"}, TypeError, "noise_rate must be a real number"),
        ({"jitter": -1}, ValueError, r"jitter must be a whole number >= 0 \(µs\), got -1"),
        ({"seed": -1}, ValueError, r"seed must be a whole number >= 0 \(or None\), got -1"),
        ({"t_start": 2**62}, ValueError, r"t_start \+ duration \+ jitter must lie in -2\^62 ..= 2\^62"),
        ({"t_start": 2**63}, ValueError, "t_start must lie in -2"),
    ]
    for change, error, message in refused:
        arguments: dict[str, Any] = {"width": 10, "height": 10, **change}
        with pytest.raises(error, match=message):
            bars(**arguments)
    sides: Any = (np.int64(10), np.uint16(10))  # NumPy integers are integers
    assert bars(*sides, seed=None).width == 10


def test_a_scene_larger_than_the_memory_available_is_refused_before_it_is_made() -> None:
    """A bar at 10^12 px/s for 1 ms is 96 billion events: the process was killed making them."""
    with pytest.raises(MemoryError, match="this scene would hold 96,000,000,000 events"):
        bars(64, 48, speeds=(1e12,), duration=1_000)


def test_quickstart_shows_short_windows_for_the_fast_bar() -> None:
    text = summarize()
    lines = {line.split("  ")[0]: line for line in text.splitlines()}
    fast = float(lines["bar at 4000 px/s"].split()[-1])
    slow = float(lines["bar at 200 px/s"].split()[-1])
    assert fast < slow
    assert "ticks:" in text


def test_write_dat_keeps_polarity_minus_one_off_and_refuses_what_dat_cannot_hold(tmp_path: Path) -> None:
    """A polarity of -1 was written as bits 28-31 all set, which reads back as ON."""
    layout = [("x", "i8"), ("y", "i8"), ("t", "i8"), ("p", "i8")]
    signed = np.array([(1, 1, 5, -1), (2, 1, 6, 1), (3, 2, 7, 0)], layout)
    path = write_dat(tmp_path / "signed.dat", signed, 64, 48)
    assert astw.read(path).events["p"].tolist() == [0, 1, 0]
    with pytest.raises(TypeError, match="structured array with fields x, y, t, p"):
        write_dat(tmp_path / "a.dat", np.zeros(3), 64, 48)
    with pytest.raises(TypeError, match="width must be an integer number of pixels, got 64.5"):
        write_dat(tmp_path / "w.dat", signed, 64.5, 48)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="outside the 64 x 48 sensor"):
        write_dat(tmp_path / "b.dat", np.array([(-1, 1, 5, 1)], layout), 64, 48)
    with pytest.raises(ValueError, match="in time order"):
        write_dat(tmp_path / "c.dat", signed[::-1], 64, 48)
