//! Streams the benches share: a real recording looped in time, and synthetic uniform streams
//! at a chosen rate and sensor size.

#![allow(dead_code)]

use std::path::PathBuf;

use astw_core::{EventsView, EVENT_RECORD_SIZE};

/// Event columns.
pub struct Stream {
    pub name: String,
    pub x: Vec<u16>,
    pub y: Vec<u16>,
    pub t: Vec<i64>,
    pub p: Vec<u8>,
    pub width: u32,
    pub height: u32,
}

impl Stream {
    pub fn len(&self) -> usize {
        self.t.len()
    }

    pub fn view(&self, range: std::ops::Range<usize>) -> EventsView<'_> {
        EventsView::from_slices(&self.x[range.clone()], &self.y[range.clone()], &self.t[range.clone()], &self.p[range])
    }
}

pub fn real_path(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/real").join(name)
}

/// The sparklers EVT2 sample (decoded `.npy`, 640 x 480) repeated `copies` times, each copy
/// shifted by the recording's span; `None` when shared/data is absent.
pub fn sparklers(copies: i64) -> Option<Stream> {
    let bytes = std::fs::read(real_path("sparklers_evt2.npy")).ok()?;
    // .npy v1: magic (6), version (2), header length (u16), header, then packed records.
    let header = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
    let data = &bytes[10 + header..];
    let n = data.len() / EVENT_RECORD_SIZE;
    let field = |i: usize, at: usize, width: usize| &data[i * EVENT_RECORD_SIZE + at..][..width];
    let time = |i: usize| i64::from_le_bytes(field(i, 4, 8).try_into().unwrap());
    let span = time(n - 1) - time(0) + 1;
    let mut stream = Stream {
        name: format!("sparklers x{copies}"),
        x: Vec::new(),
        y: Vec::new(),
        t: Vec::new(),
        p: Vec::new(),
        width: 640,
        height: 480,
    };
    for copy in 0..copies {
        for i in 0..n {
            stream.x.push(u16::from_le_bytes(field(i, 0, 2).try_into().unwrap()));
            stream.y.push(u16::from_le_bytes(field(i, 2, 2).try_into().unwrap()));
            stream.t.push(time(i) + copy * span);
            stream.p.push(field(i, 12, 1)[0]);
        }
    }
    Some(stream)
}

/// `events` uniformly random events at `rate` events per second (microsecond timestamps) on
/// a `width` x `height` sensor, seeded.
pub fn uniform(width: u32, height: u32, rate: f64, events: usize) -> Stream {
    let mut state = 0x2545_f491_4f6c_dd1du64;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    let per_us = rate / 1e6;
    let mut stream = Stream {
        name: format!("uniform {:.0} Mev/s", rate / 1e6),
        x: Vec::with_capacity(events),
        y: Vec::with_capacity(events),
        t: Vec::with_capacity(events),
        p: Vec::with_capacity(events),
        width,
        height,
    };
    for i in 0..events {
        let r = next();
        stream.x.push((r % u64::from(width)) as u16);
        stream.y.push(((r >> 20) % u64::from(height)) as u16);
        stream.t.push((i as f64 / per_us) as i64);
        stream.p.push((r >> 50) as u8 & 1);
    }
    stream
}

/// Runs a partitioner over `stream` in 65,536-event chunks and flushes, calling `visit` on
/// every tick.
pub fn run(config: &astw_core::Config, stream: &Stream, visit: impl FnMut(&astw_core::Tick<'_>)) {
    run_on(1, config, stream, visit)
}

/// [`run`] on a partitioner working its buckets on `threads` threads.
pub fn run_on(
    threads: usize,
    config: &astw_core::Config,
    stream: &Stream,
    mut visit: impl FnMut(&astw_core::Tick<'_>),
) {
    let mut partitioner = astw_core::Partitioner::with_threads(config.clone(), None, threads).unwrap();
    let chunk = 1 << 16;
    for start in (0..stream.len()).step_by(chunk) {
        let end = (start + chunk).min(stream.len());
        partitioner.push_with(&stream.view(start..end), &mut visit).unwrap();
    }
    partitioner.flush_with(&mut visit).unwrap();
}

/// Partitions `stream` as `astw.partition` does: 2^16 events per push, and each pushed chunk's
/// windows (owned, leasing their events) handed to `visit` after the push, then dropped.
pub fn windows(config: &astw_core::Config, stream: &Stream, mut visit: impl FnMut(&astw_core::Window)) {
    let mut partitioner = astw_core::Partitioner::new(config.clone(), None).unwrap();
    let chunk = 1 << 16;
    for start in (0..stream.len()).step_by(chunk) {
        let end = (start + chunk).min(stream.len());
        partitioner.push(&stream.view(start..end)).unwrap().iter().for_each(&mut visit);
    }
    partitioner.flush().unwrap().iter().for_each(&mut visit);
}
