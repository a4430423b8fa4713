"""Tonic interop end to end: SlicedDataset with the ASTW slicer, and the frame transform."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

import astw
from astw.synthetic import bars
from astw.tonic import SliceByASTW, ToASTWFrames

SENSOR = (34, 34, 2)  # Tonic's (W, H, P), as for N-MNIST
PARAMS: dict[str, Any] = {"dt_min": 500, "dt_max": 10_000, "t_ref": 10_000}
TONIC_DTYPE = np.dtype([("x", "<i8"), ("y", "<i8"), ("t", "<i8"), ("p", "<i8")])


def sample(seed: int) -> np.ndarray:
    events = bars(34, 34, speeds=(500, 5000), duration=60_000, noise_rate=20.0, seed=seed).events
    out = np.zeros(len(events), dtype=TONIC_DTYPE)
    for name in "xytp":
        out[name] = events[name]
    return out


class InMemoryDataset:
    """What Tonic's SlicedDataset needs: __getitem__ and __len__ giving (events, target)."""

    def __init__(self) -> None:
        self.samples = [(sample(seed), seed % 3) for seed in range(3)]

    def __getitem__(self, index: int) -> tuple[np.ndarray, int]:
        return self.samples[index]

    def __len__(self) -> int:
        return len(self.samples)


def test_sliced_dataset_yields_astw_windows() -> None:
    tonic = pytest.importorskip("tonic")
    dataset = InMemoryDataset()
    slicer = SliceByASTW(sensor_size=SENSOR, **PARAMS)
    assert isinstance(slicer, tonic.slicers.Slicer)
    sliced = tonic.SlicedDataset(dataset, slicer=slicer)
    config = astw.Config(width=34, height=34, **PARAMS)
    expected = [
        (events[w.indices], target)
        for events, target in dataset.samples
        for w in astw.partition(events, config)
    ]
    assert len(sliced) == len(expected) > 10
    for index in range(len(sliced)):
        events, target = sliced[index]
        assert events.dtype == TONIC_DTYPE  # the sample's own dtype is kept
        np.testing.assert_array_equal(events, expected[index][0])
        assert target == expected[index][1]


def test_sliced_dataset_with_transform_and_stored_metadata(tmp_path: Any) -> None:
    tonic = pytest.importorskip("tonic")
    pytest.importorskip("h5py")
    dataset = InMemoryDataset()
    sliced = tonic.SlicedDataset(
        dataset,
        slicer=SliceByASTW(sensor_size=SENSOR, **PARAMS),
        metadata_path=str(tmp_path),
        transform=tonic.transforms.ToFrame(sensor_size=SENSOR, n_time_bins=1),
    )
    # Reloaded metadata (from slice_metadata.h5) slices the same way.
    slicer = SliceByASTW(sensor_size=SENSOR, **PARAMS)
    again = tonic.SlicedDataset(dataset, slicer=slicer, metadata_path=str(tmp_path))
    fresh = tonic.SlicedDataset(dataset, slicer=slicer)
    assert len(again) == len(sliced) == len(fresh)
    for index in range(len(fresh)):
        np.testing.assert_array_equal(again[index][0], fresh[index][0])
    frame, _ = sliced[3]
    events, _ = fresh[3]
    assert frame.shape == (1, 2, 34, 34)
    # Tonic's ToFrame drops the events at a slice's last timestamp; astw's frames never do.
    assert 0 < frame.sum() <= len(events)
    ours = astw.Config(width=34, height=34, **PARAMS)
    window = list(astw.partition(dataset[0][0], ours))[3]
    assert window.to_frame("count").sum() == len(window)


def test_metadata_of_another_sample_or_config_is_refused(tmp_path: Any) -> None:
    tonic = pytest.importorskip("tonic")
    pytest.importorskip("h5py")
    slicer = SliceByASTW(sensor_size=SENSOR, **PARAMS)
    tonic.SlicedDataset(InMemoryDataset(), slicer=slicer, metadata_path=str(tmp_path))
    # The samples change (here a filter added upstream drops every other event); the cache stays.
    changed = InMemoryDataset()
    changed.samples = [(events[::2], target) for events, target in changed.samples]
    stale = tonic.SlicedDataset(changed, slicer=slicer, metadata_path=str(tmp_path))
    with pytest.raises(ValueError, match=r"metadata row \d+ .* does not describe a window of this sample"):
        stale[0]
    events = sample(0)
    rows = slicer.get_slice_metadata(events, None)
    other = SliceByASTW(sensor_size=(40, 34, 2), **PARAMS)
    with pytest.raises(ValueError, match=r"3 \+ 9 x 10 = 93 columns.*got int64 of shape \(\d+, 84\)"):
        other.slice_with_metadata(events, None, rows)
    with pytest.raises(ValueError, match="does not describe a window of this sample of 10 events"):
        slicer.slice_with_metadata(events[:10], None, rows)
    tampered = rows.copy()
    tampered[2, 5] = -1  # a lookback below dt_min
    with pytest.raises(ValueError, match=r"metadata row 2 .* lookbacks -1\.\."):
        slicer.slice_with_metadata(events, None, tampered)
    assert slicer.slice_with_metadata(events, 5, []) == ([], 5)
    one, _ = slicer.slice_with_metadata(events, None, rows[3])  # a single row, as Tonic passes it
    np.testing.assert_array_equal(one[0], slicer.slice(events, None)[0][3])


def test_transform_returns_astw_frames() -> None:
    events = sample(7)
    config = astw.Config(width=34, height=34, **PARAMS)
    for kind in astw.KINDS:
        got = ToASTWFrames(sensor_size=SENSOR, kind=kind, **PARAMS)(events)
        _, expected = astw.frames(events, config, kind)
        assert got.tobytes() == expected.tobytes()
    # astw.frames' keywords all pass through: a decay time, and frames narrowed for storage.
    surface = ToASTWFrames(sensor_size=SENSOR, kind="exp_time_surface", tau=2_000, **PARAMS)(events)
    assert surface.tobytes() == astw.frames(events, config, "exp_time_surface", tau=2_000)[1].tobytes()
    narrow = ToASTWFrames(sensor_size=SENSOR, kind="stacked_histogram", dtype="uint8", **PARAMS)(events)
    assert narrow.dtype == np.uint8
    assert narrow.tobytes() == astw.frames(events, config, "stacked_histogram", dtype="uint8")[1].tobytes()
    empty = ToASTWFrames(sensor_size=(40, 30, 2))(np.zeros(0, dtype=TONIC_DTYPE))
    assert empty.shape == (0, 2, 30, 40)  # H and W in Tonic's order, never swapped


def test_transform_in_a_tonic_pipeline() -> None:
    tonic = pytest.importorskip("tonic")
    transform = tonic.transforms.Compose(
        [
            tonic.transforms.Denoise(filter_time=10_000),
            ToASTWFrames(sensor_size=SENSOR, kind="voxel", **PARAMS),
        ]
    )
    events = sample(2)
    frames = transform(events)
    assert frames.ndim == 4 and frames.shape[1:] == (5, 34, 34)
    assert np.isfinite(frames).all() and np.abs(frames).sum() > 0


def test_configuration_errors() -> None:
    with pytest.raises(ValueError, match="sensor_size"):
        SliceByASTW()
    with pytest.raises(ValueError, match="not both"):
        ToASTWFrames(sensor_size=SENSOR, config=astw.Config(width=34, height=34))
    with pytest.raises(ValueError, match=r"\(W, H\) or \(W, H, P\)"):
        SliceByASTW(sensor_size=(34,))
    # A bad transform fails as the dataset is built, not at its first sample.
    with pytest.raises(ValueError, match='unknown frame kind "voxels"'):
        ToASTWFrames(sensor_size=SENSOR, kind="voxels")
    with pytest.raises(ValueError, match='bins applies to .* not to "count"'):
        ToASTWFrames(sensor_size=SENSOR, bins=3)
    with pytest.raises(ValueError, match="threads must be"):
        ToASTWFrames(sensor_size=SENSOR, threads=0)
    # A size of another type is refused, never truncated (34.9 used to give a 34-pixel sensor).
    with pytest.raises(TypeError, match="width must be an integer, got 34.9"):
        ToASTWFrames(sensor_size=(34.9, 34, 2))  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="height must be an integer, got '34'"):
        SliceByASTW(sensor_size=(34, "34", 2))  # type: ignore[arg-type]
    # Tonic's P is its frames' channels; these keep OFF and ON apart, so P = 1 is no silent
    # pair of channels. Slices and voxel grids do not depend on it.
    with pytest.raises(ValueError, match=r"gives P = 1, but 'count' frames keep OFF and ON apart"):
        ToASTWFrames(sensor_size=(34, 34, 1))
    events = astw.synthetic.bars(34, 34).events
    assert ToASTWFrames(sensor_size=(34, 34, 1), kind="voxel", bins=3)(events).shape[1] == 3
    # Binary frames have one channel whatever P says; an exponential surface needs its tau.
    assert ToASTWFrames(sensor_size=(34, 34, 1), kind="binary")(events).shape[1] == 1
    with pytest.raises(ValueError, match='"exp_time_surface" needs tau'):
        ToASTWFrames(sensor_size=SENSOR, kind="exp_time_surface")
    with pytest.raises(ValueError, match='dtype must be "float32", "int16" or "uint8"'):
        ToASTWFrames(sensor_size=SENSOR, dtype="int8")
    assert len(SliceByASTW(sensor_size=(34, 34, 1)).slice(events, None)[0]) > 0


def test_transforms_show_what_they_do() -> None:
    transform = ToASTWFrames(sensor_size=SENSOR, kind="voxel", bins=3, gamma=2.0)
    assert repr(transform).startswith("ToASTWFrames(kind='voxel', config=Config(width=34, height=34")
    assert "gamma=2.0" in repr(transform) and "bins=3, cutoff=10, tau=None, dtype=None, threads=None" in repr(
        transform
    )
    assert repr(SliceByASTW(sensor_size=SENSOR, t0=5)).endswith(", t0=5)")
