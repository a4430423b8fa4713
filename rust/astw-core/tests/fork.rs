//! After a fork (`astw_core::after_fork`, in its own test process since the generation is
//! process-wide), a stream started before it goes on without the parent's pool, and new
//! streams start their own: the same windows and indices as on one thread.

#[path = "../../../benches/common/mod.rs"]
mod common;

use astw_core::{after_fork, Config, Partitioner};
use common::Stream;

/// Each window's end and indices, 65,536-event pushes, `after_fork` before the push at
/// `fork_at`.
fn windows(threads: usize, fork_at: Option<usize>, stream: &Stream) -> Vec<(i64, Vec<i64>)> {
    let config = Config::new(stream.width, stream.height).unwrap();
    let mut partitioner = Partitioner::with_threads(config, None, threads).unwrap();
    let mut windows = Vec::new();
    for start in (0..stream.len()).step_by(1 << 16) {
        if fork_at == Some(start) {
            after_fork();
        }
        windows.extend(partitioner.push(&stream.view(start..(start + (1 << 16)).min(stream.len()))).unwrap());
    }
    windows.extend(partitioner.flush().unwrap());
    windows.iter().map(|window| (window.t_end, window.indices())).collect()
}

#[test]
fn streams_started_before_a_fork_and_after_it_give_the_windows_of_one_thread() {
    // 1280 x 720 (a grid large enough for bands), 20 Mev/s.
    let stream = common::uniform(1280, 720, 20e6, 1_500_000);
    let one = windows(1, None, &stream);
    assert!(one.iter().any(|(_, indices)| indices.len() >= 1 << 18), "some windows large enough to split");
    assert_eq!(windows(2, Some(1 << 19), &stream), one);
    assert_eq!(windows(2, None, &stream), one);
}
