"""The astw command through subprocess: info, partition (file, --at, folder with workers and
resume), render, demo, and one-line errors with exit status 2."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import REAL

import astw

h5py = pytest.importorskip("h5py")
hdf5plugin = pytest.importorskip("hdf5plugin")  # registers the Blosc filter the outputs use


def run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "astw.cli", *args], capture_output=True, text=True, timeout=300
    )


def real_path(name: str) -> Path:
    path = REAL / name
    if not path.is_file():
        pytest.skip(f"{path} is absent (the shared test data is not checked out here)")
    return path


def file_frames(path: Path) -> int:
    with h5py.File(path, "r") as file:
        return int(file["data"].shape[0])


def test_info() -> None:
    result = run("info", str(real_path("sparklers_evt2.raw")), str(real_path("driving_evt3.raw")))
    assert result.returncode == 0, result.stderr
    assert "format evt2, 640 x 480" in result.stdout and "521,252 events over 95.9 ms" in result.stdout
    assert "format evt3, 1280 x 720" in result.stdout and "219,596 events" in result.stdout
    assert "mean rate 5.437 Mev/s" in result.stdout


def test_partition_equals_frames(tmp_path: Path) -> None:
    out = tmp_path / "d.h5"
    args = ["--dt-min", "200", "--dt-max", "20000", "--gamma", "0.01", "--kind", "voxel", "--quiet"]
    size = ["--width", "120", "--height", "100"]
    result = run("partition", str(real_path("ncars_sample.dat")), "-o", str(out), *args, *size)
    assert result.returncode == 0, result.stderr
    assert file_frames(out) > 10
    events = astw.read(real_path("ncars_sample.dat"), width=120, height=100).events
    config = astw.Config(width=120, height=100, dt_min=200, dt_max=20000, gamma=0.01)
    t_end, frames = astw.frames(events, config, "voxel")
    windows = list(astw.partition(events, config))
    with h5py.File(out, "r") as file:
        assert file["data"].shape == frames.shape and file["data"].chunks == (1, *frames.shape[1:])
        assert file["data"].compression is not None or file["data"]._filters
        np.testing.assert_array_equal(file["data"][:], frames)
        np.testing.assert_array_equal(file["t_end"][:], t_end)
        np.testing.assert_array_equal(file["lookback"][:], np.stack([w.lookback for w in windows]))
        assert file.attrs["kind"] == "voxel" and file.attrs["dt_min"] == 200 and file.attrs["complete"]


def test_partition_at_label_times_and_fixed(tmp_path: Path) -> None:
    events = astw.read(real_path("sparklers_evt2.raw")).events
    labels = np.zeros(4, dtype=[("t", "<u8"), ("x", "<f4"), ("class_id", "u1")])
    labels["t"] = events["t"][[100_000, 100_000, 300_000, -1]]
    np.save(tmp_path / "x_bbox.npy", labels)
    out = tmp_path / "at.h5"
    result = run(
        "partition",
        str(real_path("sparklers_evt2.raw")),
        "-o",
        str(out),
        "--fixed",
        "5000",
        "--kind",
        "count",
        "--at",
        str(tmp_path / "x_bbox.npy"),
        "--t0",
        str(events["t"][0]),
        "--quiet",
    )
    assert result.returncode == 0, result.stderr
    times = np.unique(labels["t"].astype(np.int64))
    config = astw.Config.fixed(640, 480, 5000)
    t_end, frames = astw.frames(events, config, "count", at=times, t0=int(events["t"][0]))
    with h5py.File(out, "r") as file:
        np.testing.assert_array_equal(file["data"][:], frames)
        np.testing.assert_array_equal(file["t_end"][:], t_end)
        np.testing.assert_array_equal(file["at"][:], times)


def test_partition_folder_with_workers_and_resume(tmp_path: Path) -> None:
    folder = tmp_path / "in"
    folder.mkdir()
    events = np.load(real_path("ncars_sample.npy"))
    for i in range(3):
        np.save(folder / f"rec{i}.npy", events[i * 300 :])
    out = tmp_path / "out"
    args = [
        "partition",
        str(folder),
        "-o",
        str(out),
        "--workers",
        "2",
        "--width",
        "120",
        "--height",
        "100",
        "--quiet",
    ]
    result = run(*args)
    assert result.returncode == 0, result.stderr
    assert "3 recordings partitioned" in result.stdout
    for i in range(3):
        with h5py.File(out / f"rec{i}.h5", "r") as file:
            _, frames = astw.frames(events[i * 300 :], astw.Config(width=120, height=100), "count")
            np.testing.assert_array_equal(file["data"][:], frames)
    (out / "rec1.h5").unlink()
    again = run(*args)
    assert (
        again.returncode == 0
        and "1 recordings partitioned" in again.stdout
        and "2 already complete" in again.stdout
    )


def test_partition_folder_goes_on_past_a_bad_recording(tmp_path: Path) -> None:
    folder = tmp_path / "in"
    folder.mkdir()
    events = np.load(real_path("ncars_sample.npy"))
    np.save(folder / "good.npy", events)
    (folder / "bad.raw").write_bytes(real_path("driving_evt3.raw").read_bytes()[:10_001])
    out = tmp_path / "out"
    args = ["partition", str(folder), "-o", str(out), "--width", "120", "--height", "100", "--quiet"]
    result = run(*args)
    assert result.returncode == 2
    assert "1 recordings partitioned" in result.stdout and "1 failed" in result.stdout
    assert result.stderr.count("\n") == 1 and "bad.raw" in result.stderr and "truncated" in result.stderr
    assert "Traceback" not in result.stderr
    _, frames = astw.frames(events, astw.Config(width=120, height=100), "count")
    with h5py.File(out / "good.h5", "r") as file:
        np.testing.assert_array_equal(file["data"][:], frames)
    assert not (out / "bad.h5").exists()
    again = run(*args)
    assert again.returncode == 2 and "0 recordings partitioned" in again.stdout
    assert "1 already complete" in again.stdout


def test_bad_options_are_refused_before_any_file_is_read(tmp_path: Path) -> None:
    source = str(real_path("ncars_sample.dat"))
    cases = [
        (["--kind", "voxel", "--bins", "0"], "bins must be between 1 and 1024"),
        (["--dt-min", "-5"], "dt_min must be >= 1"),
        (["--workers", "0"], "--workers must be a whole number from 1 to 256, got 0"),
        (["--workers", "1000000"], "--workers must be a whole number from 1 to 256, got 1000000"),
    ]
    for options, message in cases:
        result = run("partition", source, "-o", str(tmp_path / "n.h5"), *options)
        assert result.returncode == 2 and message in result.stderr, result.stderr
        # Refused before the progress bar (and the file's geometry check) ever started.
        assert result.stderr.count("\n") == 1 and "ev/s" not in result.stderr
    for command, options, message in [
        ("render", ["--max-frames", "0"], "--max-frames must be >= 1"),
        ("render", ["--fps", "-1"], "--fps must be a positive number"),
        ("render", ["--fps", "1e9"], "a GIF plays at most 50 frames per second"),
        ("render", ["--kind", "voxel", "--bins", "2000"], "bins must be between 1 and 1024"),
    ]:
        result = run(command, source, "-o", str(tmp_path / "w.gif"), *options)
        assert result.returncode == 2 and message in result.stderr and "Traceback" not in result.stderr
    empty = run("evaluate", "-o", str(tmp_path / "report"), "--no-synthetic")
    assert empty.returncode == 2 and "nothing to evaluate" in empty.stderr
    nowhere = run("partition", source, "-o", str(tmp_path / "no" / "n.h5"))
    assert nowhere.returncode == 2 and f"the folder {tmp_path / 'no'} does not exist" in nowhere.stderr
    folder = run("partition", source, "-o", str(tmp_path))
    assert folder.returncode == 2 and "it is a folder" in folder.stderr


def test_render_gif_and_demo(tmp_path: Path) -> None:
    imageio = pytest.importorskip("imageio.v2")
    pytest.importorskip("matplotlib")
    gif = tmp_path / "w.gif"
    result = run(
        "render",
        str(real_path("sparklers_evt2.raw")),
        "-o",
        str(gif),
        "--max-frames",
        "5",
        "--dt-max",
        "20000",
        "--fps",
        "50",
    )
    assert result.returncode == 0, result.stderr
    images = imageio.mimread(gif)
    assert len(images) == 5 and images[0].ndim == 3
    from PIL import Image

    with Image.open(gif) as first:
        assert first.info["duration"] == 20  # 50 fps: the shortest delay players keep
    pngs = tmp_path / "pngs"
    result = run("render", str(real_path("sparklers_evt2.raw")), "-o", f"{pngs}/", "--max-frames", "3")
    assert result.returncode == 0, result.stderr
    assert len(list(pngs.glob("*.png"))) == 3
    demo = run("demo", "-o", str(tmp_path / "demo.gif"))
    assert demo.returncode == 0, demo.stderr
    assert "median lookback" in demo.stdout and len(imageio.mimread(tmp_path / "demo.gif")) > 5


def test_errors_are_one_line_with_status_2(tmp_path: Path) -> None:
    missing = run("info", str(tmp_path / "nope.raw"))
    assert missing.returncode == 2 and missing.stderr.count("\n") == 1 and "nope.raw" in missing.stderr
    corrupt = tmp_path / "bad.raw"
    corrupt.write_bytes(real_path("driving_evt3.raw").read_bytes()[:10_001])
    result = run("info", str(corrupt))
    assert result.returncode == 2 and "truncated" in result.stderr and result.stderr.count("\n") == 1
    geometry = run("partition", str(real_path("ncars_sample.dat")), "-o", str(tmp_path / "n.h5"))
    assert geometry.returncode == 2 and "give --width and --height" in geometry.stderr
    assert geometry.stderr.count("\n") == 1 and "ev/s" not in geometry.stderr  # before any progress bar
    assert "Traceback" not in missing.stderr + result.stderr + geometry.stderr


def test_version_and_module_entry_point() -> None:
    for command in (
        [sys.executable, "-m", "astw", "--version"],
        [sys.executable, "-m", "astw.cli", "--version"],
    ):
        result = subprocess.run(command, capture_output=True, text=True, check=False)
        assert result.returncode == 0 and result.stdout.strip() == f"astw {astw.__version__}", result
    assert astw.__version__.count(".") == 2


def test_import_astw_loads_only_the_engine_and_its_api() -> None:
    code = (
        "import sys, astw; heavy = [m for m in ('astw.cli', 'astw.evaluation', 'astw.render', 'astw.tonic', "
        "'astw.synthetic', 'matplotlib', 'h5py', 'tonic') if m in sys.modules]; print(heavy); "
        "assert callable(astw.evaluate) and astw.synthetic.bars"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "[]"


def test_options_that_mean_nothing_together_are_refused(tmp_path: Path) -> None:
    source = str(real_path("ncars_sample.dat"))
    size = ["--width", "120", "--height", "100", "-o", str(tmp_path / "x.h5")]
    fixed = run("partition", source, *size, "--fixed", "5000", "--dt-min", "200")
    assert fixed.returncode == 2 and "--fixed sets both window lengths; drop --dt-min" in fixed.stderr
    cutoff = run("partition", source, *size, "--kind", "voxel", "--cutoff", "3")
    assert cutoff.returncode == 2 and "--cutoff applies to --kind stacked_histogram only" in cutoff.stderr


def test_info_rates_are_the_same_however_the_file_is_chunked(tmp_path: Path) -> None:
    """The peak millisecond is counted across chunks (a chunk may end inside one), holding only
    the last millisecond's count: the same as counting the whole recording at once."""
    from astw.cli import info

    rng = np.random.default_rng(3)
    events = np.zeros(5_000, astw.EVENT_DTYPE)
    events["t"] = np.sort(
        np.concatenate([rng.integers(0, 40_000, 4_000), 17_000 + rng.integers(0, 900, 1_000)])
    )
    np.save(tmp_path / "burst.npy", events)
    peak = np.unique(events["t"] // 1000, return_counts=True)[1].max() / 1000
    for chunk_events in [1, 7, 999, 1_000, 5_000, 100_000]:
        report = info(str(tmp_path / "burst.npy"), {"width": 8, "height": 8}, chunk_events)
        assert f"peak {peak:.3f} Mev/s" in report and "5,000 events" in report, report


def test_info_reports_every_file_it_can(tmp_path: Path) -> None:
    result = run("info", str(real_path("ncars_sample.dat")), str(real_path("sparklers_evt2.raw")))
    assert result.returncode == 2 and "give --width and --height" in result.stderr
    assert "sparklers_evt2.raw" in result.stdout and "640 x 480" in result.stdout


@pytest.mark.parametrize(("width", "height"), [(304, 240), (1280, 720)])
def test_mp4_of_sensors_whose_figures_have_odd_sides(tmp_path: Path, width: int, height: int) -> None:
    pytest.importorskip("imageio_ffmpeg")
    imageio = pytest.importorskip("imageio.v2")
    scene = astw.synthetic.bars(width, height, speeds=(2000, 200), duration=40_000, seed=1)
    np.save(tmp_path / "scene.npy", scene.events)
    out = tmp_path / "windows.mp4"
    size = ["--width", str(width), "--height", str(height)]
    result = run("render", str(tmp_path / "scene.npy"), "-o", str(out), *size, "--max-frames", "4", "--quiet")
    assert result.returncode == 0, result.stderr
    assert "the first windows only" in result.stdout
    assert out.stat().st_size > 1000 and len(imageio.mimread(out, memtest=False)) == 4


def test_fixed_windows_at_label_times_end_on_them(tmp_path: Path) -> None:
    """--fixed with --at used to give frames of the windows of a grid from the first event,
    up to a window stale at each label; the grid now ends on the label times (spaced by whole
    windows), and --t0 sets the start by hand."""
    events = astw.read(real_path("sparklers_evt2.raw")).events
    first = int(events["t"][0])
    labels = np.zeros(3, dtype=[("t", "<u8")])
    labels["t"] = [first + 12_345, first + 32_345, first + 62_345]  # 20 and 30 ms apart: whole 5 ms windows
    np.save(tmp_path / "labels.npy", labels)
    out = tmp_path / "at.h5"
    at = ["--fixed", "5000", "--kind", "count", "--at", str(tmp_path / "labels.npy"), "--quiet"]
    result = run("partition", str(real_path("sparklers_evt2.raw")), "-o", str(out), *at)
    assert result.returncode == 0, result.stderr
    with h5py.File(out, "r") as file:
        assert file["t_end"][:].tolist() == labels["t"].astype(np.int64).tolist()
        for frame, end in zip(file["data"][:], labels["t"].astype(np.int64)):
            window = events[(events["t"] >= end - 5_000) & (events["t"] < end)]
            assert frame.sum() == len(window)
    early = run(
        "partition",
        str(real_path("sparklers_evt2.raw")),
        "-o",
        str(tmp_path / "e.h5"),
        *at,
        "--t0",
        str(first + 10_000),
    )
    assert early.returncode == 2 and "before the first tick" in early.stderr and "--t0" in early.stderr


def test_filters_on_the_command_line(tmp_path: Path) -> None:
    scene = astw.synthetic.bars(64, 48, speeds=(2000, 200), duration=200_000, noise_rate=5.0, seed=2)
    hot = np.zeros(2_000, astw.EVENT_DTYPE)
    hot["x"], hot["y"], hot["t"], hot["p"] = 7, 9, np.linspace(0, 199_999, 2_000).astype(np.int64), 1
    events = np.concatenate([scene.events, hot])
    events = events[np.argsort(events["t"], kind="stable")]
    np.save(tmp_path / "scene.npy", events)
    size = ["--width", "64", "--height", "48", "--quiet", "--kind", "count"]
    out = tmp_path / "clean.h5"
    options = ["--hot-pixels", "--refractory", "500", "--denoise", "5000"]
    result = run("partition", str(tmp_path / "scene.npy"), "-o", str(out), *size, *options)
    assert result.returncode == 0, result.stderr
    cleaned = astw.filters.HotPixels(64, 48).apply(events)
    cleaned = astw.filters.Refractory(64, 48, 500).apply(cleaned)
    cleaned = astw.filters.BackgroundActivity(64, 48, 5000).apply(cleaned)
    _, expected = astw.frames(cleaned, astw.Config(width=64, height=48), "count")
    with h5py.File(out, "r") as file:
        np.testing.assert_array_equal(file["data"][:], expected)
        assert file["data"][:, :, 9, 7].sum() < 100  # the hot pixel is gone after its first bin


@pytest.mark.parametrize(
    ("options", "config"),
    [
        (["--controller", "occupancy"], astw.Config(width=120, height=100, controller="occupancy")),
        (["--mixed", "300", "--dt-max", "5000"], astw.Config.mixed(120, 100, 300, 5_000)),
    ],
)
def test_partition_with_another_controller(tmp_path: Path, options: list[str], config: astw.Config) -> None:
    out = tmp_path / "c.h5"
    size = ["--width", "120", "--height", "100"]
    result = run("partition", str(real_path("ncars_sample.dat")), "-o", str(out), *options, *size, "--quiet")
    assert result.returncode == 0, result.stderr
    events = astw.read(real_path("ncars_sample.dat"), width=120, height=100).events
    t_end, frames = astw.frames(events, config, "count")
    with h5py.File(out, "r") as file:
        np.testing.assert_array_equal(file["t_end"][:], t_end)
        np.testing.assert_array_equal(file["data"][:], frames)


def test_window_choices_that_conflict_are_refused(tmp_path: Path) -> None:
    source = str(real_path("ncars_sample.dat"))
    size = ["--width", "120", "--height", "100", "-o", str(tmp_path / "x.h5")]
    result = run("partition", source, "--fixed", "1000", "--controller", "occupancy", *size)
    assert result.returncode != 0 and "--fixed and --controller occupancy" in result.stderr
    result = run("partition", source, "--mixed", "100", "--dt-min", "5", *size)
    assert result.returncode != 0 and "drop --dt-min" in result.stderr


def test_label_files_and_outputs_that_cannot_be_used_are_refused_first(tmp_path: Path) -> None:
    scene = astw.synthetic.bars(64, 48, duration=50_000)
    source = tmp_path / "rec_td.dat"
    astw.synthetic.write_dat(source, scene.events, 64, 48)
    labels = {
        "wrapped": (np.array([2**64 - 1], np.uint64), "at holds times above the int64 range"),
        "flat": (np.array([[5_000, 9_000]]), "at must be a 1-D array of times, got shape (1, 2)"),
        "seconds": (np.array([0.005]), "at must be integer timestamps, got float64"),
    }
    for name, (times, message) in labels.items():
        np.save(tmp_path / f"{name}.npy", times)
        out = tmp_path / f"{name}.h5"
        result = run("partition", str(source), "-o", str(out), "--at", str(tmp_path / f"{name}.npy"))
        assert result.returncode == 2 and f"--at {tmp_path / name}.npy: {message}" in result.stderr
        assert result.stderr.count("\n") == 1 and not out.exists()
    folder = tmp_path / "recordings"
    folder.mkdir()
    nothing = run("partition", str(folder), "-o", str(tmp_path / "frames"))
    assert nothing.returncode == 2 and "no recordings" in nothing.stderr
    assert not (tmp_path / "frames").exists()  # refused, so nothing was made
    (folder / "a_td.dat").write_bytes(source.read_bytes())
    (tmp_path / "taken.h5").write_bytes(b"mine")
    onto_a_file = run("partition", str(folder), "-o", str(tmp_path / "taken.h5"))
    assert onto_a_file.returncode == 2 and "it is a file" in onto_a_file.stderr
    assert (tmp_path / "taken.h5").read_bytes() == b"mine"


def test_render_refuses_what_it_cannot_write_and_writes_nothing_for_no_windows(tmp_path: Path) -> None:
    pytest.importorskip("imageio.v2")
    pytest.importorskip("matplotlib")
    source = tmp_path / "rec_td.dat"
    astw.synthetic.write_dat(source, astw.synthetic.bars(64, 48, duration=50_000).events, 64, 48)
    nowhere = run("render", str(source), "-o", str(tmp_path / "no" / "w.gif"))
    assert nowhere.returncode == 2 and f"the folder {tmp_path / 'no'} does not exist" in nowhere.stderr
    assert "rendering" not in nowhere.stderr  # refused before the progress bar
    for output in (tmp_path / "late.gif", f"{tmp_path / 'late'}/"):
        late = run("render", str(source), "-o", str(output), "--t-start", "10000000")
        assert late.returncode == 2 and "no windows to render" in late.stderr
        assert not Path(output).exists()


def test_a_render_that_fails_part_way_leaves_no_video_behind(tmp_path: Path) -> None:
    pytest.importorskip("imageio.v2")
    pytest.importorskip("matplotlib")
    source = tmp_path / "bad_td.dat"
    astw.synthetic.write_dat(source, astw.synthetic.bars(64, 48, duration=100_000).events, 64, 48)
    data = source.read_bytes()
    source.write_bytes(data + data[-16_000:-8_000])  # events from before the end, after it
    result = run("render", str(source), "-o", str(tmp_path / "w.gif"), "--chunk-events", "500")
    assert result.returncode == 2 and "out of order" in result.stderr
    assert "frame/s" in result.stderr  # frames were rendered before the failure
    assert sorted(path.name for path in tmp_path.iterdir()) == ["bad_td.dat"]


def test_partition_writes_every_kind_and_narrow_frames(tmp_path: Path) -> None:
    scene = astw.synthetic.bars(64, 48, duration=60_000, noise_rate=5.0)
    folder = tmp_path / "in"
    folder.mkdir()
    source = astw.synthetic.write_dat(folder / "bars_td.dat", scene.events, 64, 48)
    config = astw.Config(width=64, height=48)
    cases: list[tuple[list[str], dict[str, Any], str, str]] = [
        (["--kind", "exp_time_surface", "--tau", "5000"], {"tau": 5000}, "exp_time_surface", "float32"),
        (["--kind", "stacked_histogram", "--dtype", "uint8"], {}, "stacked_histogram", "uint8"),
        (["--kind", "voxel", "--bins", "3", "--dtype", "int16"], {"bins": 3}, "voxel", "int16"),
    ]
    for options, keywords, kind, dtype in cases:
        out = tmp_path / f"{kind}_{dtype}.h5"
        result = run("partition", str(source), "-o", str(out), "--quiet", *options)
        assert result.returncode == 0, result.stderr
        t_end, frames = astw.frames(scene.events, config, kind, dtype=dtype, **keywords)
        with h5py.File(out, "r") as file:
            assert file["data"].dtype == np.dtype(dtype)
            np.testing.assert_array_equal(file["data"][:], frames)
            np.testing.assert_array_equal(file["t_end"][:], t_end)
            assert all(file.attrs[name] == value for name, value in keywords.items())
    for options, message in [
        (["--kind", "exp_time_surface"], "needs tau"),
        (["--kind", "voxel", "--tau", "5"], 'tau applies to "exp_time_surface" only'),
        (["--dtype", "int8"], "invalid choice: 'int8'"),
    ]:
        refused = run("partition", str(source), "-o", str(tmp_path / "no.h5"), "--quiet", *options)
        assert refused.returncode == 2 and message in refused.stderr and not (tmp_path / "no.h5").exists()
    # A folder's outputs stay complete for the options they were made with, --dtype's default
    # included, and are made again when it changes.
    out = tmp_path / "out"
    first = run("partition", str(folder), "-o", str(out), "--quiet")
    assert first.returncode == 0, first.stderr
    assert "1 already complete" in run("partition", str(folder), "-o", str(out), "--quiet").stdout
    narrow = run("partition", str(folder), "-o", str(out), "--quiet", "--dtype", "uint8")
    assert "1 recordings partitioned" in narrow.stdout, narrow.stdout + narrow.stderr
    with h5py.File(out / "bars_td.h5", "r") as file:
        assert file["data"].dtype == np.uint8


def test_a_folders_subfolders_are_named_as_not_searched(tmp_path: Path) -> None:
    scene = astw.synthetic.bars(64, 48, duration=30_000).events
    tree = tmp_path / "gen1"
    for split in ("train", "val", "test"):
        (tree / split).mkdir(parents=True)
        astw.synthetic.write_dat(tree / split / f"{split}_0_td.dat", scene, 64, 48)
    # A detection dataset's root holds no recordings of its own: said with where they are.
    refused = run("partition", str(tree), "-o", str(tmp_path / "out"), "--quiet")
    assert refused.returncode == 2 and not (tmp_path / "out").exists()
    assert "3 subfolders not searched (test, train, val): give one, or astw preprocess" in refused.stderr
    astw.synthetic.write_dat(tree / "top_td.dat", scene, 64, 48)
    taken = run("partition", str(tree), "-o", str(tmp_path / "out"), "--quiet")
    assert taken.returncode == 0, taken.stderr
    assert "1 recordings partitioned" in taken.stdout and "; 3 subfolders not searched" in taken.stdout


def test_a_folder_of_pngs_holds_only_the_last_renders_windows(tmp_path: Path) -> None:
    """A render of 3 windows into the folder of an earlier one of 10 left windows 3 to 9 of
    the earlier, which read as the later's."""
    pytest.importorskip("imageio.v2")
    pytest.importorskip("matplotlib")
    source = tmp_path / "rec_td.dat"
    astw.synthetic.write_dat(source, astw.synthetic.bars(64, 48, duration=50_000).events, 64, 48)
    folder = tmp_path / "pngs"
    assert run("render", str(source), "-o", f"{folder}/", "--max-frames", "10").returncode == 0
    (folder / "notes.png").write_bytes(b"not astw's")
    assert run("render", str(source), "-o", f"{folder}/", "--max-frames", "3").returncode == 0
    names = sorted(path.name for path in folder.iterdir())
    assert names == ["notes.png", "window_00000.png", "window_00001.png", "window_00002.png"]
