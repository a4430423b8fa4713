//! After a fork (`astw_core::after_fork`, in its own test process since the generation is
//! process-wide), a stream started before it goes on without the parent's pool, and new
//! streams start their own: the same windows and indices as on one thread.

use astw_core::{after_fork, Config, EventsView, Partitioner, Window};

/// Uniform events on 1280 x 720 (a grid large enough for bands), 20 Mev/s.
fn uniform(n: usize) -> (Vec<u16>, Vec<u16>, Vec<i64>, Vec<u8>) {
    let mut state = 0x9E37_79B9_7F4A_7C15u64;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    let (mut x, mut y, mut t, mut p) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for i in 0..n {
        let r = next();
        x.push((r % 1280) as u16);
        y.push(((r >> 16) % 720) as u16);
        t.push(i as i64 / 20);
        p.push((r >> 40) as u8 & 1);
    }
    (x, y, t, p)
}

fn windows(threads: usize, fork_at: Option<usize>, events: &(Vec<u16>, Vec<u16>, Vec<i64>, Vec<u8>)) -> Vec<Window> {
    let (x, y, t, p) = events;
    let mut partitioner = Partitioner::with_threads(Config::new(1280, 720).unwrap(), None, threads).unwrap();
    let mut out = Vec::new();
    for start in (0..t.len()).step_by(1 << 16) {
        if fork_at == Some(start) {
            after_fork();
        }
        let end = (start + (1 << 16)).min(t.len());
        let view = EventsView::from_slices(&x[start..end], &y[start..end], &t[start..end], &p[start..end]);
        out.extend(partitioner.push(&view).unwrap());
    }
    out.extend(partitioner.flush().unwrap());
    out
}

#[test]
fn streams_started_before_a_fork_and_after_it_give_the_windows_of_one_thread() {
    let events = uniform(1_500_000);
    let one: Vec<_> = windows(1, None, &events).iter().map(|w| (w.t_end, w.indices())).collect();
    assert!(one.iter().any(|(_, indices)| indices.len() >= 1 << 18), "some windows large enough to split");
    let forked: Vec<_> = windows(2, Some(1 << 19), &events).iter().map(|w| (w.t_end, w.indices())).collect();
    assert_eq!(forked, one);
    let after: Vec<_> = windows(2, None, &events).iter().map(|w| (w.t_end, w.indices())).collect();
    assert_eq!(after, one);
}
