"""The spec vectors (expected output of an independent reference) reproduced exactly."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import (
    assert_same_as_reference,
    load_vector,
    needs_vectors,
    vector_events,
    vector_paths,
)

import astw
from astw._reference import reference_windows

PATHS = vector_paths() or [Path("absent")]


@pytest.mark.parametrize("path", PATHS, ids=[p.stem for p in PATHS])
def test_partition_reproduces_vector(path: Path) -> None:
    needs_vectors()
    vector = load_vector(path)
    events = vector_events(vector)
    windows = list(astw.partition(events, astw.Config(**vector["config"])))
    assert_same_as_reference(windows, vector["windows"])
    for window in windows:
        np.testing.assert_array_equal(window.events, events[window.indices])
        assert len(window) == len(window.indices)


@pytest.mark.parametrize("chunk", [1, 3, 50])
@pytest.mark.parametrize("path", PATHS, ids=[p.stem for p in PATHS])
def test_streaming_reproduces_vector(path: Path, chunk: int) -> None:
    needs_vectors()
    vector = load_vector(path)
    events = vector_events(vector)
    partitioner = astw.Partitioner(astw.Config(**vector["config"]))
    windows = []
    for start in range(0, len(events), chunk):
        windows += partitioner.push(events[start : start + chunk])
    windows += partitioner.flush()
    assert_same_as_reference(windows, vector["windows"])


@pytest.mark.parametrize("path", PATHS, ids=[p.stem for p in PATHS])
def test_oracle_reproduces_vector(path: Path) -> None:
    """The oracle the other tests trust agrees with the independent reference too."""
    needs_vectors()
    vector = load_vector(path)
    columns = vector["events"]
    reference = reference_windows(
        columns["x"], columns["y"], columns["t"], columns["p"], astw.Config(**vector["config"])
    )
    keys = ("index", "t_end", "t_prev", "lookback", "density", "indices")
    assert len(reference) == len(vector["windows"])
    for mine, theirs in zip(reference, vector["windows"]):
        assert {k: mine[k] for k in keys} == {k: theirs[k] for k in keys}
