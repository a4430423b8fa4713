//! `cargo bench`: ns per event for partitioning a looped real recording (the sparklers EVT2
//! sample of shared/data, decoded `.npy`, repeated in time), with and without materializing
//! every window's ascending indices. Falls back to a synthetic stream when the data is absent.

use std::path::PathBuf;

use astw_core::{Config, EventsView, Partitioner, EVENT_RECORD_SIZE};
use criterion::{criterion_group, criterion_main, BatchSize, Criterion, Throughput};

const COPIES: i64 = 10;

/// Columns of a stream: the recording looped `COPIES` times, each copy shifted by its span.
struct Stream {
    x: Vec<u16>,
    y: Vec<u16>,
    t: Vec<i64>,
    p: Vec<u8>,
    width: u32,
    height: u32,
}

fn load() -> Stream {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/real/sparklers_evt2.npy");
    let (mut x, mut y, mut t, mut p) = (vec![], vec![], vec![], vec![]);
    if let Ok(bytes) = std::fs::read(&path) {
        // .npy v1: magic (6), version (2), header length (u16), header, then packed records.
        let header = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
        let data = &bytes[10 + header..];
        let n = data.len() / EVENT_RECORD_SIZE;
        let field = |i: usize, at: usize, width: usize| &data[i * EVENT_RECORD_SIZE + at..][..width];
        let (first, last) = (
            i64::from_le_bytes(field(0, 4, 8).try_into().unwrap()),
            i64::from_le_bytes(field(n - 1, 4, 8).try_into().unwrap()),
        );
        let span = last - first + 1;
        for copy in 0..COPIES {
            for i in 0..n {
                x.push(u16::from_le_bytes(field(i, 0, 2).try_into().unwrap()));
                y.push(u16::from_le_bytes(field(i, 2, 2).try_into().unwrap()));
                t.push(i64::from_le_bytes(field(i, 4, 8).try_into().unwrap()) + copy * span);
                p.push(field(i, 12, 1)[0]);
            }
        }
        return Stream { x, y, t, p, width: 640, height: 480 };
    }
    eprintln!("{} is absent: benchmarking a synthetic stream", path.display());
    let mut state = 0x2545_f491_4f6c_dd1du64;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    for i in 0..5_000_000i64 {
        let r = next();
        x.push((r % 640) as u16);
        y.push(((r >> 16) % 480) as u16);
        t.push(i / 5);
        p.push((r >> 40) as u8 & 1);
    }
    Stream { x, y, t, p, width: 640, height: 480 }
}

fn partition(c: &mut Criterion) {
    let stream = load();
    let config = Config::new(stream.width, stream.height).unwrap();
    let mut group = c.benchmark_group("partition");
    group.sample_size(10);
    group.throughput(Throughput::Elements(stream.t.len() as u64));
    let chunk = 1 << 16;
    group.bench_function("ticks_only", |b| {
        b.iter_batched_ref(
            || Partitioner::new(config.clone(), None).unwrap(),
            |partitioner| {
                let mut ticks = 0u64;
                for start in (0..stream.t.len()).step_by(chunk) {
                    let end = (start + chunk).min(stream.t.len());
                    let part = EventsView::from_slices(
                        &stream.x[start..end],
                        &stream.y[start..end],
                        &stream.t[start..end],
                        &stream.p[start..end],
                    );
                    partitioner.push_with(&part, |_| ticks += 1).unwrap();
                }
                partitioner.flush_with(|_| ticks += 1).unwrap();
                ticks
            },
            BatchSize::LargeInput,
        )
    });
    group.bench_function("with_indices", |b| {
        b.iter_batched_ref(
            || Partitioner::new(config.clone(), None).unwrap(),
            |partitioner| {
                let mut selected = 0usize;
                for start in (0..stream.t.len()).step_by(chunk) {
                    let end = (start + chunk).min(stream.t.len());
                    let part = EventsView::from_slices(
                        &stream.x[start..end],
                        &stream.y[start..end],
                        &stream.t[start..end],
                        &stream.p[start..end],
                    );
                    partitioner.push_with(&part, |tick| selected += tick.selection.indices().len()).unwrap();
                }
                partitioner.flush_with(|tick| selected += tick.selection.indices().len()).unwrap();
                selected
            },
            BatchSize::LargeInput,
        )
    });
    group.finish();
}

criterion_group!(benches, partition);
criterion_main!(benches);
