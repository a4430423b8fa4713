"""astw.filters against their pure-Python oracles (``astw._reference``), chunking
invariance, refused chunks, and what the hot-pixel filter does to ASTW's clock."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import astw
from astw._reference import reference_background_activity, reference_hot_pixels, reference_refractory
from astw.evaluation import clock_figures, synthetic_scene, with_hot_pixels


def random_events(
    seed: int, n: int = 3_000, width: int = 24, height: int = 16, span: int = 200_000
) -> np.ndarray:
    rng = np.random.default_rng(seed)
    events = np.zeros(n, astw.EVENT_DTYPE)
    events["x"], events["y"] = rng.integers(0, width, n), rng.integers(0, height, n)
    events["t"] = np.sort(rng.integers(0, span, n))
    events["p"] = rng.integers(0, 2, n)
    hot = rng.integers(0, n, n // 4)  # a few busy pixels
    events["x"][hot], events["y"][hot] = 3, 5
    return events


FILTERS: dict[str, tuple[Any, Any]] = {
    "refractory": (
        lambda: astw.filters.Refractory(24, 16, period=2_000),
        lambda e: reference_refractory(e, 2_000),
    ),
    "background": (
        lambda: astw.filters.BackgroundActivity(24, 16, window=5_000),
        lambda e: reference_background_activity(e, 24, 16, 5_000),
    ),
    "hot": (
        lambda: astw.filters.HotPixels(24, 16, period=20_000, factor=4.0, min_events=10),
        lambda e: reference_hot_pixels(e, 24, 16, 20_000, 4.0, 10)[0],
    ),
}


@pytest.mark.parametrize(("make", "oracle"), FILTERS.values(), ids=FILTERS.keys())
def test_filters_equal_their_oracles(make: Any, oracle: Any) -> None:
    for seed in range(5):
        events = random_events(seed)
        kept = make().kept(events)
        assert np.array_equal(kept, oracle(events)), seed
        assert 0 < len(kept) < len(events)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000), cuts=st.lists(st.integers(0, 3_000), max_size=8))
@pytest.mark.parametrize("name", FILTERS)
def test_chunking_never_changes_what_is_kept(name: str, seed: int, cuts: list[int]) -> None:
    make, _ = FILTERS[name]
    events = random_events(seed)
    whole = events[make().kept(events)]
    stream = make()
    bounds = [0, *sorted(cuts), len(events)]
    pieces = [stream.apply(events[a:b]) for a, b in zip(bounds[:-1], bounds[1:])]
    assert np.concatenate(pieces).tobytes() == whole.tobytes()


def test_layouts_come_back_as_given() -> None:
    events = random_events(1)
    refractory = astw.filters.Refractory(24, 16, period=2_000)
    kept = refractory.kept(events)
    columns = astw.filters.Refractory(24, 16, period=2_000).apply(
        (events["x"], events["y"], events["t"], events["p"])
    )
    assert isinstance(columns, tuple) and np.array_equal(columns[2], events["t"][kept])
    mapping = astw.filters.Refractory(24, 16, period=2_000).apply({n: events[n] for n in "xytp"})
    assert set(mapping) == set("xytp") and np.array_equal(mapping["x"], events["x"][kept])


def test_filters_that_are_not_filter_objects_are_refused_where_they_are_given() -> None:
    """``filters=[42]`` or the class itself used to be taken, then fail at the first push with
    an AttributeError naming ``apply``; every entry point now refuses them at once."""
    config, events = astw.Config(width=24, height=16), random_events(3)
    entry_points: list[Callable[[Any], Any]] = [
        lambda filters: astw.Partitioner(config, filters=filters),
        lambda filters: astw.FrameStream(config, filters=filters),
        lambda filters: astw.partition(events, config, filters=filters),
        lambda filters: astw.frames(events, config, filters=filters),
    ]
    refused = [
        ([42], r"filters\[0\] must be an astw.filters object, got 42"),
        ([astw.filters.HotPixels], r"filters\[0\] is the class HotPixels, not a filter"),
        (astw.filters.HotPixels(24, 16), "filters must be a list of astw.filters objects"),
        ("hot", "filters must be a list of astw.filters objects"),
    ]
    for make in entry_points:
        for filters, message in refused:
            with pytest.raises(TypeError, match=message):
                make(filters)
        assert make(None) is not None


def test_refused_chunks_change_nothing() -> None:
    events = random_events(2)
    stream = astw.filters.BackgroundActivity(24, 16, window=5_000)
    first = stream.apply(events[:1_000])
    outside = events[1_000:1_010].copy()
    outside["x"][3] = 24
    with pytest.raises(ValueError, match=r"x\[3\] = 24 is outside the sensor"):
        stream.apply(outside)
    with pytest.raises(ValueError, match="the last timestamp this filter took.*a new filter for each stream"):
        stream.apply(events[:10])
    rest = stream.apply(events[1_000:])
    whole = astw.filters.BackgroundActivity(24, 16, window=5_000).apply(events)
    assert np.concatenate([first, rest]).tobytes() == whole.tobytes()
    refusals: list[tuple[Callable[[], Any], str]] = [
        (lambda: astw.filters.Refractory(0, 16, period=1), "width must be between 1 and 65535"),
        (lambda: astw.filters.Refractory(8, 8, period=0), "period must be >= 1"),
        (lambda: astw.filters.HotPixels(8, 8, factor=0.5), "factor must be finite and >= 1"),
    ]
    for bad, message in refusals:
        with pytest.raises(ValueError, match=message):
            bad()


MODULE: Any = astw.filters  # the refused arguments are deliberately of the wrong types


@pytest.mark.parametrize(
    ("make", "error", "message"),
    [
        (
            lambda: MODULE.Refractory(-1, 16, 1),
            ValueError,
            "width must be between 1 and 65535 pixels, got -1",
        ),
        (lambda: MODULE.Refractory(True, 16, 1), TypeError, "width must be an integer number of pixels"),
        (lambda: MODULE.Refractory(8, 2**40, 1), ValueError, "height must be between 1 and 65535"),
        (lambda: MODULE.Refractory(8, 8, 1.5), TypeError, "period must be an integer, got 1.5"),
        (lambda: MODULE.Refractory(8, 8, 2**70), ValueError, "period must fit in 64 bits"),
        (lambda: MODULE.BackgroundActivity(8, 8, None), TypeError, "window must be an integer, got None"),
        (lambda: MODULE.HotPixels(8, 8, factor="3"), TypeError, "factor must be a real number, got '3'"),
        (lambda: MODULE.HotPixels(8, 8, factor=True), TypeError, "factor must be a real number"),
        (
            lambda: MODULE.HotPixels(8, 8, min_events=-1),
            ValueError,
            "min_events must be a whole number from 1",
        ),
        (lambda: MODULE.HotPixels(8, 8, min_events=2**33), ValueError, "min_events .* got 8589934592"),
    ],
)
def test_a_filters_parameters_are_refused_naming_them(
    make: Callable[[], Any], error: type[Exception], message: str
) -> None:
    # By the engine's own rules for integers, reals and sensor sides, as Config takes them;
    # NumPy scalars are numbers like any other.
    with pytest.raises(error, match=message):
        make()
    events = random_events(4)
    typed = MODULE.HotPixels(np.int64(24), np.uint16(16), period=np.int32(2_000), factor=np.float32(3))
    assert (
        typed.kept(events).tolist()
        == MODULE.HotPixels(24, 16, period=2_000, factor=3.0).kept(events).tolist()
    )


def test_the_hot_pixel_filter_gives_the_clock_back() -> None:
    """Three hot pixels at 5 kHz drag the synthetic scene's clock to short steps; with the
    filter, its median step and overlap are within 10 % of the clean scene's."""
    scene = synthetic_scene()
    config = astw.Config(width=scene.width, height=scene.height)
    clean = clock_figures(scene.events, config)
    noisy_events = with_hot_pixels(scene)
    noisy = clock_figures(noisy_events, config)
    hot = astw.filters.HotPixels(scene.width, scene.height)
    filtered = clock_figures(hot.apply(noisy_events), config)
    assert noisy[1] < 0.7 * clean[1]  # the hot pixels did cut the median step
    assert abs(filtered[1] - clean[1]) <= 0.1 * clean[1], (clean, noisy, filtered)
    assert abs(filtered[2] - clean[2]) <= 0.1 * clean[2], (clean, noisy, filtered)
    assert len(hot.dropped_pixels) == 3
    untouched = astw.filters.HotPixels(scene.width, scene.height)
    assert len(untouched.apply(scene.events)) == len(scene.events)  # nothing hot in the clean scene
    assert len(untouched.dropped_pixels) == 0


def hot_scene() -> np.ndarray:
    rng = np.random.default_rng(4)
    events = np.zeros(20_000, dtype=astw.EVENT_DTYPE)
    events["x"], events["y"] = rng.integers(0, 64, 20_000), rng.integers(0, 48, 20_000)
    events["t"] = np.sort(rng.integers(0, 2_000_000, 20_000))
    events["x"][::3], events["y"][::3] = 5, 5  # one pixel with a third of the events
    return events


def test_filters_in_partition_partitioner_frames_and_frame_stream() -> None:
    from astw.filters import HotPixels, Refractory, through

    events = hot_scene()
    config = astw.Config(width=64, height=48)

    def chain() -> list[Any]:
        return [HotPixels(64, 48), Refractory(64, 48, period=500)]

    kept = through(chain(), events)
    assert 0 < len(kept) < len(events) * 0.7
    expected = [w.indices.tobytes() for w in astw.partition(kept, config)]
    assert [w.indices.tobytes() for w in astw.partition(events, config, filters=chain())] == expected
    streamed = astw.Partitioner(config, filters=chain())
    windows = []
    for start in range(0, len(events), 777):
        windows += streamed.push(events[start : start + 777])
    windows += streamed.flush()
    assert [w.indices.tobytes() for w in windows] == expected
    t_end, frames = astw.frames(kept, config, "count")
    got_t, got = astw.frames(events, config, "count", filters=chain())
    np.testing.assert_array_equal(got_t, t_end)
    np.testing.assert_array_equal(got, frames)
    stream = astw.FrameStream(config, "count", filters=chain())
    parts = [stream.push(events[:9_000]), *stream.batches(events[9_000:]), stream.flush()]
    np.testing.assert_array_equal(np.concatenate([t for t, _ in parts]), t_end)
    np.testing.assert_array_equal(np.concatenate([f for _, f in parts]), frames)


def test_a_chunk_refused_by_the_partitioner_leaves_its_filters_untouched() -> None:
    from astw.filters import HotPixels

    events = hot_scene()
    config = astw.Config(width=64, height=48)
    hot = HotPixels(64, 48)
    partitioner = astw.Partitioner(config, filters=[hot])
    partitioner.push(events[:5_000])
    partitioner.advance(int(events["t"][6_000]))  # a watermark the filter does not know of
    with pytest.raises(ValueError, match="watermark"):
        partitioner.push(events[5_000:6_000])
    # The filter never saw the refused chunk: the rest goes on as one stream would.
    rest = partitioner.push(events[6_000:]) + partitioner.flush()
    alone = HotPixels(64, 48).apply(np.concatenate([events[:5_000], events[6_000:]]))
    assert rest and partitioner.pushed == len(alone)
