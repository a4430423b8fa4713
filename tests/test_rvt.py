"""From a detection dataset on disk to RVT's layout: the label rules of RVT's
``scripts/genx/preprocess_dataset.py`` on hand-made awkward label files, its stacked histogram
bit for bit against a NumPy transcription, and whole Gen1-like and 1Mpx-like datasets
preprocessed here, on a process pool, in shards and on a Dask cluster, then loaded as RVT's
loaders load them."""

from __future__ import annotations

import os
import types
import zlib
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import astw
from astw import rvt
from astw.synthetic import write_dat

h5py = pytest.importorskip("h5py")
pytest.importorskip("hdf5plugin")

LABEL_DTYPE = rvt.LABEL_DTYPE


def boxes(*rows: tuple[int, float, float, float, float, int]) -> np.ndarray:
    labels = np.zeros(len(rows), LABEL_DTYPE)
    for i, (t, x, y, w, h, cls) in enumerate(rows):
        labels[i] = (t, x, y, w, h, cls, 0.9, i)
    return labels


# --- RVT's stacked histogram ---------------------------------------------------------------


def rvt_histogram(
    events: np.ndarray, height: int, width: int, bins: int = 10, cutoff: int = 10
) -> np.ndarray:
    """RVT's ``StackedHistogram.construct`` (fast mode) in NumPy: time normalized in float32
    by the window's own first and last event, bins clamped, uint8 counts that wrap at 256,
    then clipped at the cutoff."""
    out = np.zeros(2 * bins * height * width, np.int64)
    if len(events):
        t = events["t"].astype(np.int64)
        normalized = (t - t[0]).astype(np.float32) / np.float32(max(int(t[-1] - t[0]), 1)) * np.float32(bins)
        index = np.minimum(np.floor(normalized), bins - 1).astype(np.int64)
        polarity = np.clip(events["p"].astype(np.int64), 0, None)
        flat = events["x"] + width * events["y"].astype(np.int64) + height * width * index
        out = np.bincount(flat + bins * height * width * polarity, minlength=out.size)
    return np.minimum(out % 256, min(cutoff, 255)).astype(np.uint8).reshape(2 * bins, height, width)


def test_rvt_stacked_histogram_is_rvts_to_the_bit() -> None:
    rng = np.random.default_rng(5)
    for trial in range(40):
        n = int(rng.integers(0, 3_000))
        events = np.zeros(n, astw.EVENT_DTYPE)
        events["x"], events["y"] = rng.integers(0, 30, n), rng.integers(0, 20, n)
        events["t"] = np.sort(rng.integers(10**9, 10**9 + int(rng.integers(1, 60_000)), n))
        events["p"] = rng.integers(0, 2, n)
        if trial % 4 == 0 and n:  # a hot pixel: 300 events in one bin wrap past 255
            events[: min(n, 300)]["x"] = 3
            events[: min(n, 300)]["y"] = 4
            events[: min(n, 300)]["p"] = 1
            events["t"][: min(n, 300)] = events["t"][0]
        cutoff = [10, 255, 1][trial % 3]
        got = astw.rvt_stacked_histogram(events, 20, 30, bins=10, cutoff=cutoff)
        assert got.dtype == np.uint8 and np.array_equal(got, rvt_histogram(events, 20, 30, cutoff=cutoff))


def test_rvt_histogram_wraps_like_rvts_uint8() -> None:
    events = np.zeros(300, astw.EVENT_DTYPE)
    events["p"] = 1
    assert astw.rvt_stacked_histogram(events, 2, 2, bins=1, cutoff=255)[1, 0, 0] == 300 - 256
    assert astw.rvt_stacked_histogram(events[:256], 2, 2, bins=1, cutoff=10)[1, 0, 0] == 0
    backwards = np.zeros(2, astw.EVENT_DTYPE)
    backwards["t"] = [5, 4]
    with pytest.raises(ValueError, match="in time order"):
        astw.rvt_stacked_histogram(backwards, 2, 2)


def test_rvt_histogram_arguments_are_refused_naming_them_and_a_huge_one_is_a_memory_error() -> None:
    """A histogram of 65535 x 65535 pixels aborted the process on its allocation (86 GB for
    10 bins); a negative size or a float raised PyO3's bare OverflowError or TypeError."""
    events = np.zeros(2, astw.EVENT_DTYPE)
    with pytest.raises(MemoryError, match="takes 8795824588800 bytes.* fewer bins or crop"):
        astw.rvt_stacked_histogram(events, 65_535, 65_535, bins=1024)
    with pytest.raises(ValueError, match="got bins=-1, cutoff=10, 2 x 2"):
        astw.rvt_stacked_histogram(events, 2, 2, bins=-1)
    with pytest.raises(ValueError, match="cutoff=256"):
        astw.rvt_stacked_histogram(events, 2, 2, cutoff=256)
    with pytest.raises(TypeError, match="height must be an integer, got 1.5"):
        astw.rvt_stacked_histogram(events, 1.5, 2)  # type: ignore[arg-type]
    with pytest.raises(
        ValueError, match=r"event 0 at x=5, y=0 lies outside the 2 x 2 sensor \(width x height\)"
    ):
        astw.rvt_stacked_histogram(np.array([(5, 0, 0, 1)], astw.EVENT_DTYPE), 2, 2)


# --- RVT's label rules on awkward label files -------------------------------------------------


def gen1_labels() -> np.ndarray:
    return boxes(
        (50_000, 10, 10, 50, 40, 0),  # before 100 ms: starts no frame
        (100_000, 10, 10, 50, 40, 0),  # the first label frame
        (100_000, -10, 20, 60, 40, 1),  # partly outside the sensor: cropped to x = 0, w = 50
        (100_000, 400, 20, 60, 40, 1),  # wholly outside: flat after cropping, dropped
        (351_500, 20, 20, 50, 40, 0),  # 1.5 ms of jitter past one 250 ms step: a frame
        (351_500, 5, 5, 290, 40, 0),  # wider than 9/10 of the sensor: dropped on train only
        (604_500, 20, 20, 50, 40, 0),  # 3 ms past the step: no frame
        (851_500, 20, 20, 50, 40, 0),  # two steps after the last frame: a frame
        (851_500, 30, 30, 8, 8, 1),  # too small for Prophesee's filter (diagonal < 30)
        (851_500, 60, 60, 40, 40, 1),  # a second box at the same time
    )


def test_gen1_label_frames_follow_rvts_rules() -> None:
    frames = rvt.label_frames(gen1_labels(), "train", "gen1")
    assert frames.frame_times.tolist() == [100_000, 351_500, 851_500]
    assert frames.labels["t"].tolist() == [100_000, 100_000, 351_500, 851_500, 851_500]
    assert frames.labels["x"].tolist() == [10, 0, 20, 20, 60] and frames.labels["w"].tolist()[:2] == [50, 50]
    assert frames.objframe_idx_2_label_idx.tolist() == [0, 2, 3]
    # 50 ms steps: none before the first frame (RVT drops the first and last of its range),
    # 2 per 250 ms step between frames, the last frame included.
    assert frames.repr_times.tolist() == [100_000, 225_750, 351_500, 476_500, 601_500, 726_500, 851_500]
    assert frames.objframe_idx_2_repr_idx.tolist() == [0, 2, 6]
    assert frames.objframe_idx_2_label_idx.dtype == np.int64 and frames.repr_times.dtype == np.int64
    val = rvt.label_frames(gen1_labels(), "val", "gen1")
    assert val.labels["w"].tolist() == [50, 50, 50, 290, 50, 40]  # the huge box stays off train
    # A label file out of time order gives the same frames: reversed, every frame's boxes
    # were lost (found by bisection over the times), and each frame had none.
    shuffled = rvt.label_frames(gen1_labels()[np.random.default_rng(1).permutation(10)], "train", "gen1")
    assert shuffled.frame_times.tolist() == frames.frame_times.tolist()
    assert shuffled.objframe_idx_2_label_idx.tolist() == frames.objframe_idx_2_label_idx.tolist()
    assert sorted(shuffled.labels.tolist()) == sorted(frames.labels.tolist())


def test_representation_times_reach_back_from_the_first_frame() -> None:
    frames = rvt.label_frames(boxes((260_000, 10, 10, 50, 40, 0)), "test", "gen1")
    # range(260000, 0, -50000) ascending is 10000 ... 260000; RVT keeps all but both ends,
    # then the single frame's own time.
    assert frames.repr_times.tolist() == [60_000, 110_000, 160_000, 210_000, 260_000]
    assert frames.objframe_idx_2_repr_idx.tolist() == [4]


@pytest.mark.parametrize(("hz", "period", "base"), [(60, 16_667, 100_002), (30, 33_333, 99_999)])
def test_gen4_label_frames_on_the_30_or_60_hz_base(hz: int, period: int, base: int) -> None:
    rows = [(k * period, 100, 100, 60, 50, (k // 7) % 3) for k in range(1, 4 * hz)]
    rows += [(k * period, 300, 100, 60, 50, 3) for k in range(1, 4 * hz)]  # trucks: RVT drops them
    rows.sort()
    frames = rvt.label_frames(boxes(*rows), "val", "gen4")
    first = next(k * period for k in range(1, 4 * hz) if k * period >= 100_000)
    kept = rvt.filter_labels(boxes(*rows), "val", "gen4")
    assert rvt.base_step_us(np.unique(kept["t"].astype(np.int64)), "gen4") == base
    assert frames.frame_times[0] == first
    assert np.all(np.diff(frames.frame_times) == (6 if hz == 60 else 3) * period)
    assert set(frames.labels["class_id"].tolist()) == {0, 1, 2}
    assert len(frames.frame_times) == len(range(first, 4 * hz * period, (6 if hz == 60 else 3) * period))


def test_sequences_left_without_labels_are_dropped() -> None:
    with pytest.raises(rvt.NoLabels):
        rvt.label_frames(boxes((150_000, 10, 10, 4, 4, 0)), "train", "gen1")
    with pytest.raises(rvt.NoLabels):
        rvt.label_frames(boxes((150_000, 10, 10, 50, 50, 5)), "train", "gen4")  # traffic signs only
    with pytest.raises(rvt.NoLabels):
        rvt.label_frames(boxes(), "train", "gen1")
    with pytest.raises(ValueError, match="no label at or after 100000"):
        rvt.label_frames(boxes((50_000, 10, 10, 50, 40, 0)), "train", "gen1")


# --- whole datasets ---------------------------------------------------------------------------


def dat_recording(path: Path, width: int, height: int, duration: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = duration // 25
    events = np.zeros(n, astw.EVENT_DTYPE)
    events["t"] = np.sort(rng.integers(0, duration, n))
    events["x"], events["y"], events["p"] = (
        rng.integers(0, width, n),
        rng.integers(0, height, n),
        rng.integers(0, 2, n),
    )
    write_dat(path, events, width, height)


def h5_recording(path: Path, width: int, height: int, duration: int, seed: int) -> None:
    """RVT's and 1Mpx's HDF5: events/{x,y,t,p} with events/width and events/height, times a
    little out of order (RVT's reader makes them non-decreasing)."""
    rng = np.random.default_rng(seed)
    n = duration // 40
    t = np.sort(rng.integers(0, duration, n))
    t[5::97] -= 3
    with h5py.File(path, "w") as file:
        for name, values in (("x", rng.integers(0, width, n)), ("y", rng.integers(0, height, n))):
            file.create_dataset(f"events/{name}", data=values.astype("u2"))
        file.create_dataset("events/t", data=np.maximum(t, 0).astype("i8"))
        file.create_dataset("events/p", data=rng.integers(0, 2, n).astype("u1"))
        file.create_dataset("events/width", data=np.int64(width))
        file.create_dataset("events/height", data=np.int64(height))


def make_gen1(root: Path) -> Path:
    for split, names in (("train", ["a", "b", "dropped"]), ("val", ["c"]), ("test", ["d"])):
        (root / split).mkdir(parents=True)
        for seed, name in enumerate(names):
            dat_recording(root / split / f"{name}_td.dat", 304, 240, 1_100_000, seed)
            rows = [(100_000 + 250_000 * k + (k % 2) * 1_000, 20 + k, 30, 50, 40, k % 2) for k in range(4)]
            if name == "dropped":
                rows = [(150_000, 10, 10, 4, 4, 0)]
            np.save(root / split / f"{name}_bbox.npy", boxes(*rows))
    (root / "train" / f"{rvt.IGNORED['gen1'][0]}_bbox.npy").write_bytes(b"ignored by RVT")
    return root


def make_gen4(root: Path) -> Path:
    for split in rvt.SPLITS:
        (root / split).mkdir(parents=True)
        h5_recording(root / split / f"m_{split}_td.h5", 1280, 720, 500_000, len(split))
        rows = [(k * 16_667, 200, 100, 80, 60, k % 3) for k in range(1, 28)]
        np.save(root / split / f"m_{split}_bbox.npy", boxes(*rows))
    return root


def load_like_rvt(
    sequence: Path, representation: str, downsample: bool, size: tuple[int, int]
) -> dict[str, Any]:
    """RVT's ``SequenceBase`` and ``ObjectLabelFactory``, transcribed: the paths, keys,
    dtypes and shapes they read, and the checks they make."""
    repr_dir = sequence / "event_representations_v2" / representation
    assert repr_dir.is_dir() and (sequence / "labels_v2").is_dir()
    label_data = np.load(sequence / "labels_v2" / "labels.npz")
    labels, starts = label_data["labels"], label_data["objframe_idx_2_label_idx"]
    for key in ("t", "x", "y", "w", "h", "class_id", "class_confidence"):
        labels[key].astype("float32")
    assert starts.astype("int64").size == np.unique(labels["t"]).size and starts.ndim == 1
    objframe_idx_2_repr_idx = np.load(repr_dir / "objframe_idx_2_repr_idx.npy")
    repr_times = np.load(repr_dir / "timestamps_us.npy")
    label_times = np.load(sequence / "labels_v2" / "timestamps_us.npy")
    with h5py.File(repr_dir / f"event_representations{'_ds2_nearest' if downsample else ''}.h5", "r") as file:
        data = file["data"][:]
    height, width = (size[0] // 2, size[1] // 2) if downsample else size
    assert data.dtype == np.uint8 and data.shape == (len(repr_times), 20, height, width)
    assert np.array_equal(repr_times[objframe_idx_2_repr_idx], label_times)
    assert np.array_equal(labels["t"][starts], label_times)
    return {"data": data, "repr_times": repr_times, "labels": labels}


def test_gen1_dataset_to_rvt_layout_with_rvts_own_frames(tmp_path: Path) -> None:
    root = make_gen1(tmp_path / "gen1")
    report = rvt.preprocess(root, tmp_path / "out", dataset="gen1", representation="fixed")
    assert [r["sequence"] for r in report.results if r["status"] == "written"] == [
        "test/d",
        "train/a",
        "train/b",
        "val/c",
    ]
    assert [r["sequence"] for r in report.results if r["status"] == "dropped"] == ["train/dropped"]
    assert not (tmp_path / "out" / "train" / "dropped").exists() and report.failures == []
    name = "stacked_histogram_dt=50_nbins=10"
    loaded = load_like_rvt(tmp_path / "out" / "train" / "a", name, False, (240, 304))
    events = astw.read(root / "train" / "a_td.dat").events
    for i, end in enumerate(loaded["repr_times"]):
        window = events[(events["t"] >= end - 50_000) & (events["t"] <= end)]
        assert np.array_equal(loaded["data"][i], rvt_histogram(window, 240, 304)), i
    assert loaded["data"].sum() > 0


def test_gen4_dataset_astw_frames_downsampled(tmp_path: Path) -> None:
    root = make_gen4(tmp_path / "gen4")
    config = astw.Config(width=1, height=1, dt_min=2_000, dt_max=50_000, t_ref=50_000)
    report = rvt.preprocess(root, tmp_path / "out", dataset="gen4", config=config)
    assert len([r for r in report.results if r["status"] == "written"]) == 3, report
    name = rvt.representation_name("astw", config.replace(width=1280, height=720))
    assert name.startswith("astw_stacked_histogram_nbins=10_cutoff=10_patch=4_gamma=1.7_dtmin=2000")
    loaded = load_like_rvt(tmp_path / "out" / "val" / "m_val", name, True, (720, 1280))
    events = astw.read(root / "val" / "m_val_td.h5", monotonic="clamp").events
    times = loaded["repr_times"]
    late = times >= config.dt_min
    _, expected = astw.frames(
        events,
        config.replace(width=1280, height=720),
        "stacked_histogram",
        bins=10,
        cutoff=10,
        t0=0,
        at=times[late],
        dtype="uint8",
    )
    assert np.array_equal(loaded["data"][late], expected[:, :, 1::2, 1::2])
    assert not loaded["data"][~late].any() and loaded["data"].sum() > 0


def outputs(folder: Path) -> dict[str, bytes]:
    """Every array of a preprocess output, by path: what must be equal byte for byte."""
    found: dict[str, bytes] = {}
    for path in sorted(folder.rglob("*")):
        key = str(path.relative_to(folder))
        if path.suffix == ".npy":
            found[key] = np.load(path).tobytes()
        elif path.suffix == ".npz":
            with np.load(path) as data:
                found[key] = b"".join(data[name].tobytes() for name in sorted(data.files))
        elif path.suffix == ".h5":
            with h5py.File(path, "r") as file:
                found[key] = file["data"][:].tobytes()
        elif path.is_file():
            raise AssertionError(f"unexpected file {key}")
    return found


def test_a_worker_count_past_the_most_is_refused_before_any_process_starts(tmp_path: Path) -> None:
    """workers=10**6 started processes until the machine ran out of memory."""
    root = astw.synthetic.detection_dataset(tmp_path / "gen1", "gen1", duration=200_000)
    for workers, error in ((10**6, ValueError), (0, ValueError), (1.5, TypeError)):
        with pytest.raises(error, match="workers must be a whole number from 1 to 256"):
            rvt.preprocess(root, tmp_path / "out", dataset="gen1", workers=workers)  # type: ignore[arg-type]
    assert not (tmp_path / "out").exists()


def test_shards_clients_and_folders_that_cannot_be_used_are_refused_first(tmp_path: Path) -> None:
    """shard=(0.5, 2) wrote nothing and said so as success; client=42 failed on .submit after
    the output folder was made."""
    root = astw.synthetic.detection_dataset(tmp_path / "gen1", "gen1", duration=200_000)
    out = tmp_path / "out"
    rule = "shard must be a pair"
    cases: list[tuple[dict[str, Any], type[Exception], str]] = [
        ({"shard": (0.5, 2)}, TypeError, "shard must be a pair of whole numbers \\(i, n\\), got 0.5"),
        ({"shard": (True, 2)}, TypeError, "got True"),
        ({"shard": (0,)}, TypeError, rule),
        ({"shard": "0/2"}, TypeError, rule),
        ({"shard": (2, 2)}, ValueError, rule),
        ({"shard": (-1, 2)}, ValueError, rule),
        ({"client": 42}, TypeError, "client must be a dask.distributed.Client \\(or None\\), got 42"),
        ({"client": types.SimpleNamespace(submit=print), "workers": 2}, ValueError, "give one"),
    ]
    for arguments, error, message in cases:
        with pytest.raises(error, match=message):
            rvt.preprocess(root, out, dataset="gen1", **arguments)
    assert not out.exists()
    (tmp_path / "taken").write_bytes(b"mine")
    with pytest.raises(ValueError, match="it is a file, and RVT's layout is a folder"):
        rvt.preprocess(root, tmp_path / "taken", dataset="gen1")
    with pytest.raises(ValueError, match="not a folder"):
        rvt.preprocess(tmp_path / "taken", out, dataset="gen1")
    with pytest.raises(ValueError, match="no such folder"):
        rvt.preprocess(tmp_path / "nowhere", out, dataset="gen1")
    assert not out.exists() and (tmp_path / "taken").read_bytes() == b"mine"


def test_workers_shards_and_a_dask_cluster_equal_one_process(tmp_path: Path) -> None:
    distributed = pytest.importorskip("dask.distributed")
    root = make_gen1(tmp_path / "gen1")
    one = rvt.preprocess(root, tmp_path / "one", dataset="gen1")
    expected = outputs(tmp_path / "one")
    assert len([key for key in expected if key.endswith(".h5")]) == 4
    rvt.preprocess(root, tmp_path / "pool", dataset="gen1", workers=2)
    assert outputs(tmp_path / "pool") == expected
    for index in range(3):
        rvt.preprocess(root, tmp_path / "shards", dataset="gen1", shard=(index, 3))
    assert outputs(tmp_path / "shards") == expected
    shards = [rvt.shard_of(s, 3) for s in rvt.sequences(root, "gen1")]
    assert shards == [zlib.crc32(f"{s.split}/{s.name}".encode()) % 3 for s in rvt.sequences(root, "gen1")]
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        with distributed.Client(cluster) as client:
            assert len(client.scheduler_info()["workers"]) == 2
            report = rvt.preprocess(root, tmp_path / "dask", dataset="gen1", client=client)
        from astw.cli import main

        command = ["preprocess", str(root), str(tmp_path / "cli"), "--dataset", "gen1", "--quiet"]
        assert main([*command, "--scheduler", cluster.scheduler_address]) == 0
    assert outputs(tmp_path / "dask") == expected
    assert outputs(tmp_path / "cli") == expected
    assert [r["status"] for r in report.results] == [r["status"] for r in one.results]


def test_a_rerun_redoes_exactly_the_stale_sequences(tmp_path: Path) -> None:
    root = make_gen1(tmp_path / "gen1")
    out = tmp_path / "out"
    rvt.preprocess(root, out, dataset="gen1", representation="fixed")
    again = rvt.preprocess(root, out, dataset="gen1", representation="fixed")
    assert {r["status"] for r in again.results} == {"skipped", "dropped"}
    recording = root / "val" / "c_td.dat"
    os.utime(recording, ns=(recording.stat().st_atime_ns, recording.stat().st_mtime_ns + 10**9))
    third = rvt.preprocess(root, out, dataset="gen1", representation="fixed")
    assert [r["sequence"] for r in third.results if r["status"] == "written"] == ["val/c"]
    assert not [p for p in out.rglob("*") if "partial" in p.name]


def test_the_command_line_preprocesses_a_dataset(tmp_path: Path) -> None:
    pytest.importorskip("tqdm")
    from astw.cli import main

    root = make_gen1(tmp_path / "gen1")
    assert (
        main(
            [
                "preprocess",
                str(root),
                str(tmp_path / "out"),
                "--dataset",
                "gen1",
                "--quiet",
                "--dt-min",
                "2000",
            ]
        )
        == 0
    )
    written = list((tmp_path / "out").rglob("event_representations.h5"))
    assert len(written) == 4 and all("dtmin=2000" in str(path) for path in written)
    assert main(["preprocess", str(root), str(tmp_path / "out"), "--dataset", "gen1", "--shard", "x"]) == 2


@pytest.mark.parametrize(
    ("dataset", "size", "downsample"), [("gen1", (240, 304), 1), ("gen4", (720, 1280), 2)]
)
def test_a_generated_dataset_preprocesses_to_what_rvt_reads(
    tmp_path: Path, dataset: str, size: tuple[int, int], downsample: int
) -> None:
    """``astw.synthetic.detection_dataset`` is a dataset ``preprocess`` takes whole: every
    sequence written, its boxes following the bars (inside the sensor, on the label times)."""
    root = astw.synthetic.detection_dataset(
        tmp_path / dataset, dataset, per_split=2, duration=500_000, seed=4
    )
    report = rvt.preprocess(root, tmp_path / "out", dataset=dataset, downsample=downsample)
    assert report.failures == [] and len([r for r in report.results if r["status"] == "written"]) == 6
    wrapped = 0
    for split in rvt.SPLITS:
        for index in range(2):
            name = f"{split}_{index}"
            boxes = np.load(root / split / f"{name}_bbox.npy")
            height, width = size
            assert np.all(
                (boxes["x"] >= 0)
                & (boxes["w"] >= 1)
                & (boxes["x"] + boxes["w"] <= width)
                & (boxes["y"] + boxes["h"] <= height)
            )
            # A bar's boxes at a label time (two pieces while it wraps round the edge) cover
            # the columns its events were at, within a column crossing or two of that time
            # (the slow bar is class 0, at width / 2 px/s; the fast one 4 * width).
            events = astw.read(root / split / f"{name}_td.dat").events
            assert events["t"].max() < 500_000 and len(events) > 10_000
            for t, track in sorted({(int(b["t"]), int(b["track_id"])) for b in boxes}):
                pieces = boxes[(boxes["t"] == t) & (boxes["track_id"] == track)]
                wrapped += len(pieces) == 2
                top, bottom = int(pieces["y"][0]), int(pieces["y"][0] + pieces["h"][0])
                crossing = 1e6 / (width / 2 if pieces["class_id"][0] == 0 else 4 * width)
                near = events[(np.abs(events["t"] - t) < 1.5 * crossing) & (events["y"] >= top)]
                near = near[near["y"] < bottom]
                inside = np.zeros(len(near), bool)
                for box in pieces:
                    inside |= (near["x"] >= box["x"] - 2) & (near["x"] <= box["x"] + box["w"] + 2)
                assert inside.mean() > 0.5, (name, t, track, pieces)
            folder = rvt.representation_name("astw", astw.Config(width=width, height=height))
            loaded = load_like_rvt(tmp_path / "out" / split / name, folder, downsample == 2, size)
            assert loaded["data"].any() and len(loaded["labels"]) > 0
    assert wrapped > 0  # some label time finds a bar wrapping round: both its pieces checked


def test_dat_written_reads_back_and_refuses_times_dat_cannot_hold(tmp_path: Path) -> None:
    scene = astw.synthetic.bars(304, 240, duration=60_000, noise_rate=1.0)
    back = astw.read(astw.synthetic.write_dat(tmp_path / "a_td.dat", scene.events, 304, 240))
    assert (back.width, back.height, back.format) == (304, 240, "dat")
    assert np.array_equal(back.events, scene.events)
    late = scene.events.copy()
    late["t"] += 1 << 32
    with pytest.raises(ValueError, match="DAT holds timestamps"):
        astw.synthetic.write_dat(tmp_path / "late.dat", late, 304, 240)
    with pytest.raises(ValueError, match="outside the 300 x 240 sensor"):
        astw.synthetic.write_dat(tmp_path / "late.dat", scene.events, 300, 240)
    with pytest.raises(ValueError, match="up to 16384 x 16384"):
        astw.synthetic.write_dat(tmp_path / "late.dat", scene.events, 20_000, 240)
    assert not (tmp_path / "late.dat").exists()
    with pytest.raises(ValueError, match="dataset must be 'gen1' or 'gen4'"):
        astw.synthetic.detection_dataset(tmp_path / "x", "dsec")
    # Each argument is refused by name, before any file is written.
    cases: list[tuple[dict[str, Any], type[Exception], str]] = [
        ({"per_split": 2.5}, TypeError, "per_split must be a whole number >= 1, got 2.5"),
        ({"duration": 5e5}, TypeError, "duration must be a whole number >= 1, got 500000.0"),
        ({"duration": 50_000}, ValueError, "duration must be over 100 ms"),
        ({"seed": 1.5}, TypeError, "seed must be a whole number >= 0, got 1.5"),
        ({"seed": -1}, ValueError, "seed must be a whole number >= 0, got -1"),
    ]
    for arguments, error, message in cases:
        with pytest.raises(error, match=message):
            astw.synthetic.detection_dataset(tmp_path / "x", "gen1", **arguments)
    assert not (tmp_path / "x").exists()
