"""The closed-loop controller (``controller="occupancy"``, docs/algorithm.md): a hand-derived
stream, the project's own vectors, an independent NumPy transcription on the real recordings,
and the window quality it exists for. Random streams and chunkings are in test_properties."""

from __future__ import annotations

import json
import pickle
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import assert_same_as_reference, real_events, vector_events

import astw
from astw import evaluation
from astw._reference import reference_windows

OWN_VECTORS = sorted((Path(__file__).parent / "vectors").glob("occupancy_*.json"))
SENSORS = {"sparklers_evt2": None, "driving_evt3": None, "ncars_sample": (120, 100)}


def test_a_hand_derived_stream() -> None:
    # One 2 x 2 patch: m = 2 pixels. T_0 comes just after (1, 0) fires at 20, the event that
    # fills the only active patch; each window then reaches back to the latest event of the
    # second most recently fired pixel, and the clock steps by it.
    config = astw.Config(
        width=2, height=2, patch_size=2, kernel=1, dt_min=10, dt_max=1000, controller="occupancy"
    )
    events = np.zeros(5, dtype=astw.EVENT_DTYPE)
    events["x"], events["y"], events["t"] = [0, 0, 1, 1, 0], [0, 0, 0, 1, 1], [0, 5, 20, 100, 400]
    windows = list(astw.partition(events, config))
    assert [w.t_end for w in windows] == [21, 37, 69, 133, 246, 472]
    assert [int(w.lookback[0, 0]) for w in windows] == [21, 32, 64, 113, 226, 372]
    assert [w.indices.tolist() for w in windows] == [[0, 1, 2], [1, 2], [1, 2], [2, 3], [2, 3], [3, 4]]


def test_the_start_waits_at_most_dt_max() -> None:
    # Nothing fills half a 16-pixel patch: T_0 = t_start + dt_max, streamed or not.
    config = astw.Config(width=8, height=8, dt_min=100, dt_max=5_000, controller="occupancy")
    events = np.zeros(3, dtype=astw.EVENT_DTYPE)
    events["t"] = [1_000, 2_000, 9_000]
    partitioner = astw.Partitioner(config)
    assert partitioner.push(events[:2]) == [] and partitioner.next_tick is None
    assert [w.t_end for w in partitioner.advance(6_000)] == [6_000]
    assert [w.t_end for w in astw.partition(events, config)][0] == 6_000
    # With t0 the wait counts from t0.
    assert next(iter(astw.partition(events, config, t0=0))).t_end == 5_000


@pytest.mark.parametrize("path", OWN_VECTORS, ids=[p.stem for p in OWN_VECTORS])
def test_own_vectors(path: Path) -> None:
    vector = json.loads(path.read_text())
    events = vector_events(vector)
    config = astw.Config(**vector["config"])
    assert config.controller == "occupancy"
    assert_same_as_reference(list(astw.partition(events, config)), vector["windows"])
    for chunk in (1, 3, 50):
        partitioner = astw.Partitioner(config)
        streamed = []
        for start in range(0, len(events), chunk):
            streamed += partitioner.push(events[start : start + chunk])
        assert_same_as_reference(streamed + partitioner.flush(), vector["windows"])
    columns = vector["events"]
    assert (
        reference_windows(columns["x"], columns["y"], columns["t"], columns["p"], config) == vector["windows"]
    )


def test_there_are_own_vectors() -> None:
    assert len(OWN_VECTORS) >= 4


def numpy_windows(events: np.ndarray, config: astw.Config) -> list[tuple[int, np.ndarray, np.ndarray]]:
    """The rule again, written differently: each pixel's latest time in a padded image, and
    per patch its m-th largest by sorting (the engine keeps move-to-front lists)."""
    s, width, height = config.patch_size, config.width, config.height
    rows, cols = -(-height // s), -(-width // s)
    never = np.iinfo(np.int64).min // 2
    x, y, t = (events[c].astype(np.int64) for c in "xyt")
    inside = np.zeros((rows * s, cols * s), bool)
    inside[:height, :width] = True

    def blocks(image: np.ndarray) -> np.ndarray:
        return image.reshape(rows, s, cols, s).transpose(0, 2, 1, 3).reshape(rows, cols, s * s)

    need = -(-blocks(inside).sum(2) // 2)
    latest = np.full(inside.shape, never)
    t_start = int(t[0])
    cap = t_start + config.dt_max
    seen: dict[int, set[int]] = {}
    pending: dict[int, int] = {}
    first, in_filled = cap, 0
    for e in range(len(t)):
        if t[e] >= cap:
            break
        patch = int(y[e] // s * cols + x[e] // s)
        pixels = seen.setdefault(patch, set())
        pixels.add(int(y[e] * width + x[e]))
        pending[patch] = pending.get(patch, 0) + 1
        if len(pixels) >= need.flat[patch]:
            in_filled += pending.pop(patch)
        if in_filled and 2 * in_filled >= e + 1:
            first = max(int(t[e]) + 1, t_start + config.dt_min)
            break
    out, t_end, t_prev, entered = [], first, t_start, 0
    patch_of = y // s * cols + x // s
    while True:
        upto = int(np.searchsorted(t, t_end))
        latest[y[entered:upto], x[entered:upto]] = t[entered:upto]
        entered = upto
        ranked = -np.sort(-np.where(blocks(inside), blocks(latest), never), axis=2)
        fill = np.take_along_axis(ranked, (need - 1)[..., None], 2)[..., 0]
        steps = np.where(fill > never, np.clip(t_end - fill, config.dt_min, config.dt_max), config.dt_max)
        lookback = np.maximum(steps, t_end - t_prev)
        candidates = np.arange(int(np.searchsorted(t, t_end - lookback.max())), upto)
        picked = candidates[t[candidates] >= t_end - lookback.ravel()[patch_of[candidates]]]
        out.append((t_end, lookback, picked))
        if t_end > t[-1]:
            return out
        t_prev, t_end = t_end, t_end + int(steps.min())


def recording(name: str) -> tuple[np.ndarray, int, int]:
    events = real_events(name)
    size = SENSORS[name] or (int(events["x"].max()) + 1, int(events["y"].max()) + 1)
    return events, size[0], size[1]


@pytest.mark.parametrize("name", list(SENSORS))
def test_real_recordings_equal_the_numpy_transcription(name: str) -> None:
    events, width, height = recording(name)
    config = astw.Config(width=width, height=height, controller="occupancy")
    expected = numpy_windows(events, config)
    windows = list(astw.partition(events, config))
    assert len(windows) == len(expected)
    for window, (t_end, lookback, indices) in zip(windows, expected):
        assert window.t_end == t_end
        np.testing.assert_array_equal(window.lookback, lookback)
        np.testing.assert_array_equal(window.indices, indices)
    # Streamed in 1 ms chunks, and the frames of every thread count, the same.
    partitioner, streamed = astw.Partitioner(config), []
    edges = np.searchsorted(events["t"], np.arange(int(events["t"][0]), int(events["t"][-1]) + 1000, 1000))
    for lo, hi in zip(edges[:-1], edges[1:]):
        streamed += partitioner.push(events[lo:hi])
    streamed += partitioner.flush()
    assert [w.indices.tobytes() for w in streamed] == [w.indices.tobytes() for w in windows]
    (ends, one), (ends_two, two) = (astw.frames(events, config, "count", threads=n) for n in (1, 2))
    np.testing.assert_array_equal(ends, [w.t_end for w in windows])
    np.testing.assert_array_equal(ends_two, ends)
    np.testing.assert_array_equal(one, two)
    np.testing.assert_array_equal(one[-1], windows[-1].to_frame("count"))


def entropies(events: np.ndarray, config: astw.Config) -> dict[str, float]:
    rows = {"occupancy": config.replace(controller="occupancy"), "paper": config}
    for window in evaluation.FIXED_WINDOWS:
        rows[f"fixed {window}"] = astw.Config.fixed(config.width, config.height, window)
    return {name: evaluation.quality(events, config, strategy).entropy for name, strategy in rows.items()}


@pytest.mark.parametrize("name", list(SENSORS))
def test_the_closed_loop_beats_the_paper_and_every_fixed_window(name: str) -> None:
    events, width, height = recording(name)
    found = entropies(events, astw.Config(width=width, height=height))
    assert found["occupancy"] > max(v for k, v in found.items() if k != "occupancy")


def test_the_closed_loop_on_the_synthetic_scene() -> None:
    scene = evaluation.synthetic_scene()
    config = astw.Config(width=scene.width, height=scene.height)
    found = entropies(scene.events, config)
    assert found["occupancy"] > max(v for k, v in found.items() if k != "occupancy")
    closed = evaluation.object_figures(scene, config, config.replace(controller="occupancy"))
    paper = evaluation.object_figures(scene, config, config)
    fastest = max(closed)
    assert closed[fastest][0] <= paper[fastest][0]
    # Adaptive: the slow bar's window is longer than the fast one's.
    assert closed[min(closed)][0] / min(closed) > closed[fastest][0] / fastest


def test_config_controller_api() -> None:
    config = astw.Config(width=64, height=48, controller="occupancy")
    assert config.controller == "occupancy" and astw.Config(width=64, height=48).controller == "paper"
    assert repr(config).endswith("kernel=3, controller='occupancy')")
    assert "controller" not in repr(astw.Config(width=64, height=48))
    assert pickle.loads(pickle.dumps(config)) == config and hash(config) != hash(
        config.replace(controller="paper")
    )
    assert config.to_dict()["controller"] == "occupancy" and astw.Config(**config.to_dict()) == config
    with pytest.raises(ValueError, match=r'controller must be "paper", "occupancy" or "events", got "pid"'):
        astw.Config(width=64, height=48, controller="pid")  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="controller must be a string"):
        astw.Config(width=64, height=48, controller=1)  # type: ignore[arg-type]
    huge = astw.Config(width=65535, height=65535, patch_size=64, controller="occupancy")
    with pytest.raises(ValueError, match=r"controller needs 25\.8 GB .* over its 4 GiB limit"):
        astw.Partitioner(huge)


def test_refused_input_changes_nothing_while_starting() -> None:
    config = astw.Config(width=8, height=8, controller="occupancy")
    partitioner = astw.Partitioner(config)
    events = np.zeros(4, dtype=astw.EVENT_DTYPE)
    events["t"] = [0, 10, 20, 30]
    events["x"] = [0, 1, 2, 3]
    partitioner.push(events[:2])
    bad = events[2:].copy()
    bad["x"][1] = 8
    before: Any = (partitioner.pushed, partitioner.buffered, partitioner.next_tick)
    with pytest.raises(ValueError):
        partitioner.push(bad)
    assert (partitioner.pushed, partitioner.buffered, partitioner.next_tick) == before
    windows = partitioner.push(events[2:]) + partitioner.flush()
    assert [w.indices.tolist() for w in windows] == [
        w.indices.tolist() for w in astw.partition(events, config)
    ]
