//! `cargo bench --bench partition`: criterion benches of each stage, in ns per event (or per
//! patch-tick for the grid work), on the sparklers EVT2 sample of shared/data looped in time
//! and on uniform synthetic streams at 1, 10 and 50 Mev/s at 640 x 480 and 1280 x 720.
//!
//! - `partition/*`: ticks only (ingest + counts + clock and density per tick), the clock alone
//!   (no buckets, as `frames` counts its windows), and with every window's ascending indices
//!   (retrieval on top), and the owned windows of `Partitioner::push` unread and with their
//!   indices (what `astw.partition` does), sparklers x10;
//! - `ingest`: fixed 1 s windows, so ticks are few and the per-event work dominates;
//! - `density_tick/*`: the per-tick grid work alone (counts to window grid and minimum),
//!   per patch;
//! - `synthetic/*`: ticks only and with indices on the uniform streams;
//! - `live/*`: a live camera's steady state: a uniform 1280 x 720 stream at 30 Mev/s pushed in
//!   1 ms chunks through `Partitioner::push`, every window's indices read, on 1 and 2 threads,
//!   after 1.5 s of the stream untimed; each iteration is the next 0.5 s of stream, so its time
//!   over 0.5 s is the engine's share of real time;
//! - `frames/*`: each representation of every window, one thread, sparklers x3, and count
//!   frames of fixed 10 ms windows;
//! - `decode/*`: the three decoders on the sample files;
//! - `floor/*`: the least data movement any engine does on the events of `partition/*`, in
//!   plain loops over reused memory: copying the event columns (the memory floor), grouping
//!   each 2^16-event chunk by patch into 24-byte records (what buckets per patch cost at the
//!   least; SPEC.md section 8), and writing every window's ascending indices as int64.

#[path = "common/mod.rs"]
mod common;

use std::time::Duration;

use astw_core::io::{Reader, ReaderOptions};
use astw_core::{frames, ticks, Config, Density, Grid, PatchIndex, Representation};
use common::{real_path, run, run_on, sparklers, uniform, windows, Stream};
use criterion::{criterion_group, criterion_main, Criterion, Throughput};

fn looped(copies: i64) -> Stream {
    sparklers(copies).unwrap_or_else(|| {
        eprintln!("shared/data is absent: benchmarking a synthetic stream instead");
        uniform(640, 480, 5e6, 520_000 * copies as usize)
    })
}

fn partition(c: &mut Criterion) {
    let stream = looped(10);
    let config = Config::new(stream.width, stream.height).unwrap();
    let mut group = c.benchmark_group("partition");
    group.sample_size(10).measurement_time(Duration::from_secs(6));
    group.throughput(Throughput::Elements(stream.len() as u64));
    group.bench_function("ticks_only", |b| b.iter(|| run(&config, &stream, |_| {})));
    // The clock alone (no per-patch buckets): what `frames` spends counting its windows.
    let events = stream.view(0..stream.len());
    group.bench_function("clock_only", |b| b.iter(|| ticks(&config, None, &events).unwrap().len()));
    // What `frames` on several threads builds first: the recording grouped by patch.
    let grid = Grid::new(&config);
    group.bench_function("patch_index", |b| b.iter(|| PatchIndex::new(&events, &grid).patches()));
    group.bench_function("with_indices", |b| {
        b.iter(|| {
            let mut selected = 0;
            run(&config, &stream, |tick| selected += tick.selection.indices().len());
            selected
        })
    });
    // The owned windows of `Partitioner::push`, dropped unread (the partitioner then never
    // keeps its selection from tick to tick), and each one's indices read after its chunk's
    // push, as a loop over `astw.partition` does.
    group.bench_function("windows_only", |b| {
        b.iter(|| {
            let mut count = 0;
            windows(&config, &stream, |_| count += 1);
            count
        })
    });
    group.bench_function("windows_with_indices", |b| {
        b.iter(|| {
            let mut selected = 0;
            windows(&config, &stream, |window| selected += window.with_selection(|s| s.indices().len()));
            selected
        })
    });
    let fixed = Config { dt_min: 1_000_000, dt_max: 1_000_000, t_ref: 1_000_000, ..config.clone() };
    group.bench_function("ingest", |b| b.iter(|| run(&fixed, &stream, |_| {})));
    group.finish();
}

fn density_tick(c: &mut Criterion) {
    let mut group = c.benchmark_group("density_tick");
    for (width, height) in [(640, 480), (1280, 720)] {
        let config = Config::new(width, height).unwrap();
        let mut grid = Grid::new(&config);
        let mut density = Density::new(grid.patches());
        for patch in (0..grid.patches()).step_by(3) {
            density.shift(patch, 1);
        }
        group.throughput(Throughput::Elements(grid.patches() as u64));
        let mut lookback = vec![0; grid.patches()];
        group.bench_function(format!("{width}x{height}"), |b| {
            b.iter(|| density.update(&mut grid, &config, 250_000, 1_000, &mut lookback, true))
        });
    }
    group.finish();
}

/// Partitioning with every window's indices on 1 and 2 threads: the looped sparklers, and a
/// uniform 1280 x 720 stream at 20 Mev/s.
fn threads(c: &mut Criterion) {
    let mut group = c.benchmark_group("threads");
    group.sample_size(10).measurement_time(Duration::from_secs(6));
    for stream in [looped(10), uniform(1280, 720, 20e6, 4_000_000)] {
        let config = Config::new(stream.width, stream.height).unwrap();
        let name = if stream.name.starts_with("uniform") { "uniform_1280x720_20Mevs" } else { "sparklers_x10" };
        group.throughput(Throughput::Elements(stream.len() as u64));
        for threads in [1, 2] {
            group.bench_function(format!("{name}/with_indices/{threads}"), |b| {
                b.iter(|| {
                    let mut selected = 0;
                    run_on(threads, &config, &stream, |tick| selected += tick.selection.indices().len());
                    selected
                })
            });
        }
    }
    group.finish();
}

/// A live camera's steady state (see the module doc): one partitioner per thread count runs
/// on across iterations, over a 0.5 s block of events replayed with its timestamps shifted by
/// a lap each time round.
fn live(c: &mut Criterion) {
    const LAP_MS: i64 = 500;
    const WARM_LAPS: i64 = 3;
    let block = uniform(1280, 720, 30e6, 15_000_000);
    let edges: Vec<usize> = (0..=LAP_MS).map(|ms| block.t.partition_point(|&t| t < ms * 1_000)).collect();
    let config = Config::new(block.width, block.height).unwrap();
    let mut group = c.benchmark_group("live");
    group.sample_size(10).measurement_time(Duration::from_secs(8));
    group.throughput(Throughput::Elements(block.len() as u64));
    for threads in [1, 2] {
        let mut partitioner = astw_core::Partitioner::with_threads(config.clone(), None, threads).unwrap();
        let (mut lap, mut shifted) = (0i64, Vec::new());
        // Pushes one lap of 1 ms chunks; returns the time spent in the pushes and the reads.
        let mut push_lap = || {
            let mut spent = Duration::ZERO;
            for ms in 0..LAP_MS as usize {
                let range = edges[ms]..edges[ms + 1];
                shifted.clear();
                shifted.extend(block.t[range.clone()].iter().map(|&t| t + lap * LAP_MS * 1_000));
                let view = astw_core::EventsView::from_slices(
                    &block.x[range.clone()],
                    &block.y[range.clone()],
                    &shifted,
                    &block.p[range],
                );
                let start = std::time::Instant::now();
                let mut selected = 0;
                for window in partitioner.push(&view).unwrap() {
                    selected += window.with_selection(|selection| selection.indices().len());
                }
                spent += start.elapsed();
                std::hint::black_box(selected);
            }
            lap += 1;
            spent
        };
        // Warmed at the first call only, so that a run filtering this bench out skips it.
        let mut warm = true;
        group.bench_function(format!("uniform_1280x720_30Mevs_1ms_pushes/with_indices/{threads}"), |b| {
            if std::mem::take(&mut warm) {
                for _ in 0..WARM_LAPS {
                    push_lap();
                }
            }
            b.iter_custom(|iters| (0..iters).map(|_| push_lap()).sum())
        });
    }
    group.finish();
}

fn synthetic(c: &mut Criterion) {
    let mut group = c.benchmark_group("synthetic");
    group.sample_size(10).measurement_time(Duration::from_secs(4));
    for (width, height) in [(640, 480), (1280, 720)] {
        for rate in [1e6, 10e6, 50e6] {
            let stream = uniform(width, height, rate, 2_000_000);
            let config = Config::new(width, height).unwrap();
            let name = format!("{width}x{height}_{:.0}Mevs", rate / 1e6);
            group.throughput(Throughput::Elements(stream.len() as u64));
            group.bench_function(format!("{name}/ticks_only"), |b| b.iter(|| run(&config, &stream, |_| {})));
            group.bench_function(format!("{name}/with_indices"), |b| {
                b.iter(|| {
                    let mut selected = 0;
                    run(&config, &stream, |tick| selected += tick.selection.indices().len());
                    selected
                })
            });
        }
    }
    group.finish();
}

fn representations(c: &mut Criterion) {
    let stream = looped(3);
    let config = Config::new(stream.width, stream.height).unwrap();
    let events = stream.view(0..stream.len());
    let mut group = c.benchmark_group("frames");
    group.sample_size(10).measurement_time(Duration::from_secs(6));
    group.throughput(Throughput::Elements(stream.len() as u64));
    for kind in ["count", "binary", "time_surface", "voxel", "stacked_histogram"] {
        let representation = Representation::parse(kind, None, 10, None).unwrap();
        group.bench_function(kind, |b| b.iter(|| frames(&config, None, &events, representation, None, 1).unwrap()));
    }
    // Fixed windows: planned in closed form, each window grouped from its range of the stream.
    let fixed = Config { dt_min: 10_000, dt_max: 10_000, ..config };
    group.bench_function("count_fixed_10ms", |b| {
        b.iter(|| frames(&fixed, None, &events, Representation::Count, None, 1).unwrap())
    });
    group.finish();
}

fn decode(c: &mut Criterion) {
    let mut group = c.benchmark_group("decode");
    group.sample_size(20);
    for name in ["sparklers_evt2.raw", "driving_evt3.raw", "ncars_sample.dat"] {
        let path = real_path(name);
        let Ok(mut reader) = Reader::open(path.to_str().unwrap(), ReaderOptions::default()) else {
            eprintln!("{} is absent: skipped", path.display());
            continue;
        };
        let events = reader.read_to_end().unwrap().len() / astw_core::EVENT_RECORD_SIZE;
        group.throughput(Throughput::Elements(events as u64));
        group.bench_function(name, |b| {
            b.iter(|| Reader::open(path.to_str().unwrap(), ReaderOptions::default()).unwrap().read_to_end().unwrap())
        });
    }
    group.finish();
}

fn floor(c: &mut Criterion) {
    let stream = looped(10);
    let config = Config::new(stream.width, stream.height).unwrap();
    let grid = Grid::new(&config);
    let n = stream.len();
    let mut group = c.benchmark_group("floor");
    group.sample_size(10).measurement_time(Duration::from_secs(6));
    group.throughput(Throughput::Elements(n as u64));
    let (mut x, mut y, mut t, mut p) = (vec![0u16; n], vec![0u16; n], vec![0i64; n], vec![0u8; n]);
    group.bench_function("memcpy_columns", |b| {
        b.iter(|| {
            x.copy_from_slice(&stream.x);
            y.copy_from_slice(&stream.y);
            t.copy_from_slice(&stream.t);
            p.copy_from_slice(&stream.p);
        })
    });
    // A counting sort per chunk into scratch that stays in cache, as `EventLog::append` does
    // before its copies into the buckets (which come on top).
    const CHUNK: usize = 1 << 16;
    let mut grouped = vec![(0i64, 0u64, 0u16, 0u16, 0u8); CHUNK];
    let mut cursor = vec![0u32; grid.patches()];
    let mut patch = vec![0u32; CHUNK];
    group.bench_function("group_by_patch", |b| {
        b.iter(|| {
            for start in (0..n).step_by(CHUNK) {
                let range = start..(start + CHUNK).min(n);
                cursor.fill(0);
                for (i, slot) in range.clone().zip(&mut patch) {
                    *slot = grid.patch_of(stream.x[i], stream.y[i]);
                    cursor[*slot as usize] += 1;
                }
                let mut running = 0;
                for slot in &mut cursor {
                    (*slot, running) = (running, running + *slot);
                }
                for (i, &patch) in range.zip(&patch) {
                    let slot = &mut cursor[patch as usize];
                    grouped[*slot as usize] = (stream.t[i], i as u64, stream.x[i], stream.y[i], stream.p[i]);
                    *slot += 1;
                }
                std::hint::black_box(&grouped);
            }
        })
    });
    let mut selected = Vec::new();
    run(&config, &stream, |tick| selected.push(tick.selection.count()));
    let mut indices = vec![0i64; selected.iter().copied().max().unwrap_or(0)];
    group.bench_function("write_indices", |b| {
        b.iter(|| {
            for &count in &selected {
                indices[..count].iter_mut().zip(0..).for_each(|(index, value)| *index = value);
                std::hint::black_box(&indices);
            }
        })
    });
    group.finish();
}

criterion_group!(benches, partition, threads, live, density_tick, synthetic, representations, decode, floor);
criterion_main!(benches);
