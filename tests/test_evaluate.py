"""Window quality evaluation: entropy formula, closed-form blur and counts, the report."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import REAL

import astw
from astw.evaluation import (
    binary_entropy,
    object_figures,
    patch_occupancy,
    quality,
    window_entropy,
)
from astw.synthetic import bars


def h(q: float) -> float:
    return 0.0 if q in (0.0, 1.0) else -q * math.log2(q) - (1 - q) * math.log2(1 - q)


def test_entropy_of_hand_built_windows() -> None:
    # 8 x 2 sensor, patches of 2: four 2 x 2 patches holding 1, 2, 4 and 0 occupied pixels.
    x = np.array([0, 2, 3, 4, 5, 4, 5, 4])  # the last repeats a pixel: occupancy counts pixels
    y = np.array([0, 0, 1, 0, 0, 1, 1, 1])
    q = patch_occupancy(x, y, 8, 2, 2)
    assert q[:3].tolist() == [0.25, 0.5, 1.0] and math.isnan(q[3])
    assert binary_entropy(np.array([0.0, 0.25, 0.5, 1.0])).tolist() == [0.0, h(0.25), 1.0, 0.0]
    events = np.zeros(len(x), dtype=astw.EVENT_DTYPE)
    events["x"], events["y"] = x, y
    config = astw.Config(width=8, height=2, patch_size=2)
    mean, balanced = window_entropy(events, np.arange(len(x)), config) or (0.0, 0.0)
    assert mean == pytest.approx((h(0.25) + h(0.5) + h(1.0)) / 3, abs=1e-12)
    assert balanced == pytest.approx(1 / 3)
    assert window_entropy(events, np.array([], dtype=np.int64), config) is None
    # Edge patches count their own pixels: a 3-wide sensor's last patch has 2 x 1 = 2 pixels.
    assert patch_occupancy(np.array([2]), np.array([0]), 3, 2, 2)[1] == 0.5


def test_blur_and_counts_have_closed_forms() -> None:
    """One bar at v px/s through an h-row lane, fixed windows of w: blur v w, events 2 v w h."""
    v, rows, w = 1000.0, 12, 10_000
    scene = bars(64, rows, speeds=(v,), duration=100_000, jitter=0, seed=0)
    config = astw.Config.fixed(64, rows, w)
    blur, events = object_figures(scene, config, config)[v]
    assert blur == v * w / 1e6
    assert events == 2 * (v * w / 1e6) * rows
    figures = quality(scene.events, config, config)
    assert figures.windows == 100_000 // w and figures.overlap == 1.0


def test_evaluate_writes_report_and_plots(tmp_path: Path) -> None:
    pytest.importorskip("matplotlib")
    source = REAL / "ncars_sample.dat"
    if not source.is_file():
        pytest.skip(f"{source} is absent")
    config = astw.Config(width=1, height=1, dt_min=500, dt_max=20_000, gamma=0.01)
    results = astw.evaluate([source], tmp_path, config, read_options={"width": 120, "height": 100})
    report = (tmp_path / "report.md").read_text()
    assert "| ASTW |" in report and "fixed 50 ms" in report and "Hot pixels" in report
    assert "blur @ 2000 px/s" in report
    for plot in ("lookback", "frames", "entropy"):
        assert (tmp_path / f"ncars_sample_dat_{plot}.png").stat().st_size > 1000
    # The ASTW entropy, computed independently from astw.partition with plain loops.
    recording = astw.read(source, width=120, height=100)
    cfg = config.replace(width=120, height=100)
    per_window = []
    for window in astw.partition(recording.events, cfg):
        occupied: dict[tuple[int, int], set[tuple[int, int]]] = {}
        for event in window.events:
            x, y = int(event["x"]), int(event["y"])
            occupied.setdefault((y // 4, x // 4), set()).add((x, y))
        if occupied:
            values = []
            for (i, j), pixels in occupied.items():
                area = min(4, 100 - 4 * i) * min(4, 120 - 4 * j)
                values.append(h(len(pixels) / area))
            per_window.append(sum(values) / len(values))
    assert results["ncars_sample.dat"]["ASTW"].entropy == pytest.approx(
        sum(per_window) / len(per_window), abs=1e-12
    )
    synthetic = results["synthetic"]["objects"]
    astw_blur = [b for b, _ in synthetic["ASTW"].values()]
    fixed_blur = [b for b, _ in synthetic["fixed 10 ms"].values()]
    assert max(astw_blur) / min(astw_blur) < max(fixed_blur) / min(fixed_blur)


def test_evaluate_command(tmp_path: Path) -> None:
    from astw.cli import main

    assert main(["evaluate", "-o", str(tmp_path), "--dt-max", "50000"]) == 0
    assert "Synthetic scene" in (tmp_path / "report.md").read_text()


def test_the_summary_table_compares_every_strategy_across_recordings(tmp_path: Path) -> None:
    pytest.importorskip("matplotlib")
    sources = [REAL / "sparklers_evt2.raw", REAL / "ncars_sample.dat"]
    if not all(source.is_file() for source in sources):
        pytest.skip("the shared recordings are absent")
    results = astw.evaluate(sources, tmp_path, read_options={"width": 120, "height": 100})
    report = (tmp_path / "report.md").read_text()
    table = report.split("## ")[0]
    header = next(line for line in table.splitlines() if line.startswith("| strategy |"))
    assert header == "| strategy | sparklers_evt2.raw | ncars_sample.dat | synthetic |"
    rows = {line.split(" | ")[0][2:]: line for line in table.splitlines() if line.startswith("| ")}
    for label in (
        "ASTW",
        "ASTW closed loop",
        "mixed: 20,000 events or 10 ms",
        "ASTW closed loop, hot pixels filtered",
    ):
        assert label in rows
    # The best of each column is bold, and only the best.
    for column, name in enumerate(["sparklers_evt2.raw", "ncars_sample.dat"], start=1):
        found = results[name]
        best = max(q.entropy for q in found.values())
        for label, q in found.items():
            cell = rows[label].strip("|").split("|")[column].strip()
            assert cell == (f"**{q.entropy:.3f}**" if q.entropy == best else f"{q.entropy:.3f}")
    assert (
        results["sparklers_evt2.raw"]["ASTW closed loop"].entropy
        > results["sparklers_evt2.raw"]["ASTW"].entropy
    )


def test_the_lookback_figure_has_no_empty_margins(tmp_path: Path) -> None:
    plt = pytest.importorskip("matplotlib.pyplot")
    scene = bars(160, 120, speeds=(200.0, 2000.0), duration=300_000, seed=1)
    path = tmp_path / "scene.npy"
    np.save(path, scene.events)
    astw.evaluate([path], tmp_path, synthetic=False, read_options={"width": 160, "height": 120})
    image = plt.imread(tmp_path / "scene_npy_lookback.png")[..., :3]
    blank = np.all(image > 0.98, axis=2)
    # Rows and columns that are white from edge to edge, at the borders: at most a few percent.
    empty_rows = np.all(blank, axis=1)
    empty_columns = np.all(blank, axis=0)
    assert empty_rows[: len(empty_rows) // 10].mean() < 0.5 and empty_rows.mean() < 0.2
    assert empty_columns.mean() < 0.2


def test_an_empty_recording_or_nothing_at_all_is_refused_naming_it(tmp_path: Path) -> None:
    """An empty recording failed in the plots with a ZeroDivisionError."""
    empty = tmp_path / "empty.npy"
    np.save(empty, np.zeros(0, astw.EVENT_DTYPE))
    sensor = {"width": 64, "height": 48}
    with pytest.raises(ValueError, match="empty.npy: no events, so no windows to compare"):
        astw.evaluate([empty], tmp_path / "report", read_options=sensor, synthetic=False)
    with pytest.raises(ValueError, match="nothing to evaluate"):
        astw.evaluate([], tmp_path / "report", synthetic=False)


def test_one_path_recordings_of_one_name_and_wrong_arguments(tmp_path: Path) -> None:
    """A path given alone was read character by character ("r: No such file"); two recordings
    named alike in different folders overwrote each other's figures; config=42 and cleaning=42
    failed deep inside with AttributeError and "not callable"."""
    sensor = {"width": 64, "height": 48}
    for folder, speed in (("a", 500.0), ("b", 3000.0)):
        (tmp_path / folder).mkdir()
        np.save(tmp_path / folder / "scene.npy", bars(64, 48, speeds=(speed,), duration=60_000).events)
    one = astw.evaluate(
        str(tmp_path / "a" / "scene.npy"), tmp_path / "one", read_options=sensor, synthetic=False
    )
    assert list(one) == ["scene.npy"]
    paths = [str(tmp_path / "a" / "scene.npy"), str(tmp_path / "b" / "scene.npy")]
    both = astw.evaluate(paths, tmp_path / "both", read_options=sensor, synthetic=False)
    assert list(both) == paths and both[paths[0]] == one["scene.npy"] and both[paths[1]] != both[paths[0]]
    refused: list[tuple[dict[str, Any], str]] = [
        ({"config": 42}, "config must be an astw.Config"),
        ({"cleaning": 42}, "cleaning must be a function"),
        # read()'s own "unexpected keyword argument", or a ** TypeError, at the first recording.
        ({"read_options": {"widht": 64}}, "read_options has no 'widht'; astw.read takes format, width"),
        ({"read_options": [("width", 64)]}, "read_options must be a dict of astw.read's keywords"),
        ({"read_options": {"monotonic": 1}}, 'monotonic must be "error" or "clamp", got 1'),
    ]
    for arguments, message in refused:
        with pytest.raises(TypeError, match=message):
            astw.evaluate(paths, tmp_path / "never", **{"read_options": sensor, **arguments})
    assert not (tmp_path / "never").exists()


def test_a_refused_first_recording_or_a_file_as_output_leaves_nothing_behind(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError):
        astw.evaluate([tmp_path / "nowhere.dat"], tmp_path / "report")
    assert not (tmp_path / "report").exists()
    (tmp_path / "taken").write_bytes(b"mine")
    with pytest.raises(
        ValueError, match="it is a file, and the report \\(report.md and plots\\) is a folder"
    ):
        astw.evaluate([], tmp_path / "taken")
    assert (tmp_path / "taken").read_bytes() == b"mine"
