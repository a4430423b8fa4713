"""Frames in the element types networks store: float32 as rendered, int16 and uint8 rounded
to the nearest integer (ties away from zero) and saturated."""

from __future__ import annotations

import numpy as np
import pytest

import astw
from astw.synthetic import bars

SCENE = bars(64, 48, speeds=(3000, 300), duration=60_000, noise_rate=2.0, seed=3).events
CONFIG = astw.Config(width=64, height=48, dt_min=500, dt_max=20_000, t_ref=20_000)


def narrowed(values: np.ndarray, dtype: str) -> np.ndarray:
    """The rule, in NumPy: round half away from zero, then clip to the type's range."""
    info = np.iinfo(dtype)
    rounded = np.sign(values) * np.floor(np.abs(values.astype(np.float64)) + 0.5)
    result: np.ndarray = np.clip(rounded, info.min, info.max).astype(dtype)
    return result


@pytest.mark.parametrize("dtype", ["uint8", "int16", np.uint8, np.dtype("int16")])
@pytest.mark.parametrize(("kind", "bins"), [("count", None), ("voxel", 5), ("stacked_histogram", 10)])
def test_frames_in_every_dtype_are_the_float32_frames_narrowed(
    kind: str, bins: int | None, dtype: object
) -> None:
    name = np.dtype(dtype).name  # type: ignore[call-overload]
    times = np.arange(5_000, 60_000, 7_000)
    t_end, reference = astw.frames(SCENE, CONFIG, kind, bins=bins, at=times)
    t_narrow, frames = astw.frames(SCENE, CONFIG, kind, bins=bins, at=times, dtype=dtype)
    assert frames.dtype == np.dtype(name) and frames.shape == reference.shape and frames.flags.c_contiguous
    assert np.array_equal(t_end, t_narrow) and np.array_equal(frames, narrowed(reference, name))
    stream = astw.FrameStream(CONFIG, kind, bins=bins, dtype=dtype)
    parts = [stream.push(SCENE[i : i + 997])[1] for i in range(0, len(SCENE), 997)] + [stream.flush()[1]]
    _, every = astw.frames(SCENE, CONFIG, kind, bins=bins)
    assert np.array_equal(np.concatenate(parts), narrowed(every, name))
    window = next(iter(astw.partition(SCENE, CONFIG)))
    frame = window.to_frame(kind, bins=bins, dtype=dtype)
    assert frame.dtype == np.dtype(name) and np.array_equal(
        frame, narrowed(window.to_frame(kind, bins=bins), name)
    )


def test_uint8_saturates_and_voxel_signs_clip_at_zero() -> None:
    hot = np.zeros(600, dtype=astw.EVENT_DTYPE)
    hot["t"] = np.arange(600)
    hot["p"] = 1
    config = astw.Config.fixed(8, 8, 1_000)
    _, counts = astw.frames(hot, config, "count", dtype="uint8")
    assert counts[0, 1, 0, 0] == 255 and counts[0, 0, 0, 0] == 0
    _, signed = astw.frames(hot, config, "count", dtype="int16")
    assert signed[0, 1, 0, 0] == 600
    hot["p"] = 0
    _, voxel = astw.frames(hot, config, "voxel", bins=2, dtype="uint8")
    assert voxel.max() == 0  # OFF events are negative: uint8 saturates them at 0


def test_unknown_dtypes_are_refused() -> None:
    with pytest.raises(ValueError, match='dtype must be "float32", "int16" or "uint8"'):
        astw.frames(SCENE, CONFIG, dtype="float64")
    with pytest.raises(ValueError, match="dtype must be"):
        astw.FrameStream(CONFIG, dtype=np.int64)
    with pytest.raises(TypeError):
        astw.frames(SCENE, CONFIG, dtype=object())
