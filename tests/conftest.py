"""Shared helpers: where the shared test data lives, and window comparisons."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import astw

DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data"
VECTORS = DATA / "vectors"
REAL = DATA / "real"


def vector_paths() -> list[Path]:
    return sorted(VECTORS.glob("*.json")) if VECTORS.is_dir() else []


def load_vector(path: Path) -> dict[str, Any]:
    result: dict[str, Any] = json.loads(path.read_text())
    return result


def vector_events(vector: dict[str, Any]) -> np.ndarray:
    columns = vector["events"]
    events = np.empty(len(columns["t"]), dtype=astw.EVENT_DTYPE)
    for name in "xytp":
        events[name] = columns[name]
    return events


def real_events(name: str) -> np.ndarray:
    path = REAL / f"{name}.npy"
    if not path.is_file():
        pytest.skip(f"{path} is absent (the shared test data is not checked out here)")
    events: np.ndarray = np.load(path)
    return events


def needs_vectors() -> None:
    if not vector_paths():
        pytest.skip(f"{VECTORS} is absent (the shared test data is not checked out here)")


def window_record(window: astw.Window) -> tuple[Any, ...]:
    """Everything a window says, in a form that compares bit for bit."""
    return (
        window.index,
        window.t_end,
        window.t_prev,
        window.lookback.tobytes(),
        window.density.tobytes(),
        window.indices.tobytes(),
    )


def assert_same_as_reference(windows: list[astw.Window], reference: list[dict[str, Any]]) -> None:
    assert len(windows) == len(reference)
    for window, want in zip(windows, reference):
        assert window.index == want["index"]
        assert window.t_end == want["t_end"], window.index
        assert window.t_prev == want["t_prev"], window.index
        np.testing.assert_array_equal(window.lookback, np.array(want["lookback"], dtype=np.int64))
        # Exact: the same doubles bit for bit, not approximately.
        assert window.density.tobytes() == np.array(want["density"], dtype=np.float64).tobytes()
        np.testing.assert_array_equal(window.indices, np.array(want["indices"], dtype=np.int64))
