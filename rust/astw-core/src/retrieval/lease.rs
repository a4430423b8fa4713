//! Windows that read their events from the partitioner's buckets while those still hold them.
//!
//! Windows overlap: on a real recording each event is selected by several windows (5.6 on
//! average on the looped sparklers), so copying every window's selection out at its tick
//! moved more bytes than all the rest of the partitioner's work. A window keeps a lease on
//! the buckets instead: its lookback, end, global range and where each patch's entered events
//! ended, read against the buckets under a shared lock. The partitioner holds its trims back
//! for live leases, and copies a lease's events out once, when the lease has become `dt_max`
//! older than what the clock still needs and lies before the last [`HOLD_EVENTS`] events (so
//! a window kept for long costs the copy it always did, and the buffer stays bounded) or when
//! the partitioner goes away. A window dropped soon after its tick, the usual case of a loop
//! over windows, is never copied.

use std::sync::{Arc, Mutex, OnceLock, PoisonError, RwLock, RwLockReadGuard, RwLockWriteGuard, Weak};

use crate::fork::Threads;
use crate::recycle::Pool;
use crate::retrieval::buckets::Buckets;
use crate::retrieval::select::{CopiedRuns, Selection, GRIDS};

/// Recycled `ends` and `bits` of dropped leases (see [`crate::recycle`]).
static ENDS: Pool<u64> = Pool::new();
static BITS: Pool<u64> = Pool::new();

/// A lease whose range ends among the last this many events appended is not copied,
/// however old: one push of a short-window stream completes many windows, read and dropped
/// once it returns, and copying each as it aged past `dt_max` within the push would cost more
/// than their partitioning. Kept windows hold back at most this many more events in the
/// buffer.
pub(crate) const HOLD_EVENTS: u64 = 1 << 16;

/// A log's buckets, the leases that still read them, and the threads its work is split over
/// (none on one thread), which its windows' large outputs are split over too.
#[derive(Debug)]
pub(crate) struct Shared {
    buckets: RwLock<Buckets>,
    leases: Mutex<Vec<Weak<Lease>>>,
    pool: Option<Arc<Threads>>,
}

impl Shared {
    pub(crate) fn new(buckets: Buckets, pool: Option<Arc<Threads>>) -> Self {
        Shared { buckets: RwLock::new(buckets), leases: Mutex::new(Vec::new()), pool }
    }

    /// The threads besides the calling one that a selection's output may be split over (none
    /// in a fork's child of the process that started them).
    pub(crate) fn pool(&self) -> Option<&rayon::ThreadPool> {
        self.pool.as_deref().and_then(Threads::here)
    }

    // A panic while holding a lock leaves the buckets whole (each mutation is a plain push,
    // count or drain), so a poisoned lock is taken over rather than propagated.
    pub(crate) fn read(&self) -> RwLockReadGuard<'_, Buckets> {
        self.buckets.read().unwrap_or_else(PoisonError::into_inner)
    }

    pub(crate) fn write(&self) -> RwLockWriteGuard<'_, Buckets> {
        self.buckets.write().unwrap_or_else(PoisonError::into_inner)
    }

    /// Copies out the events of every live lease starting before `copy_before` whose range
    /// ends at or below the global index `recent_from` (see [`HOLD_EVENTS`]), forgets the
    /// dropped and copied ones, and returns the earliest start of those still reading the
    /// buckets (`i64::MAX` if none): the buckets must keep their events from there on.
    pub(crate) fn release(&self, copy_before: i64, recent_from: u64) -> i64 {
        let mut leases = self.leases.lock().unwrap_or_else(PoisonError::into_inner);
        let mut earliest = i64::MAX;
        let mut buckets = None;
        leases.retain(|lease| {
            let Some(lease) = lease.upgrade() else { return false };
            if lease.copy.get().is_some() {
                return false;
            }
            if lease.start < copy_before && lease.hi <= recent_from {
                let buckets = buckets.get_or_insert_with(|| self.read());
                lease.copy.get_or_init(|| lease.selection_in(buckets).copy_runs());
                return false;
            }
            earliest = earliest.min(lease.start);
            true
        });
        earliest
    }
}

/// One window's claim on the buckets: what it selects, and its copy once it has one.
#[derive(Debug)]
pub(crate) struct Lease {
    shared: Arc<Shared>,
    lookback: Vec<i64>,
    /// Where each patch's entered events ended at the tick (see [`Buckets::ends`]).
    ends: Vec<u64>,
    /// The selection's bits as the tick had them (if its buckets kept them), and the global
    /// index of the first one: about one bit per event of the longest lookback, an eighth of
    /// the indices they give.
    bits: Option<(Vec<u64>, u64)>,
    t_end: i64,
    /// The selection's global range (see [`Selection`]).
    lo: u64,
    hi: u64,
    /// Every index of `[lo, hi)` is selected (see [`Selection`]).
    whole: bool,
    /// The earliest window start over the patches, `t_end - max(lookback)`.
    start: i64,
    copy: OnceLock<CopiedRuns>,
}

impl Lease {
    /// A registered lease on the selection `[t_end - lookback, t_end)` of `shared`'s buckets,
    /// made at the tick `t_end` (with the buckets' entered events those before it).
    pub(crate) fn new(shared: &Arc<Shared>, tick: &Selection<'_>, start: i64) -> Arc<Lease> {
        let mut lookback = GRIDS.take(tick.lookback().len());
        lookback.extend_from_slice(tick.lookback());
        let mut ends = ENDS.take(lookback.len());
        tick.buckets().expect("a tick's selection reads the partitioner's buckets").ends(&mut ends);
        // A whole range needs no bits (see [`Selection`]).
        let bits = tick.bits().filter(|_| !tick.is_whole()).map(|(words, base)| {
            let mut bits = BITS.take(words.len());
            bits.extend_from_slice(words);
            (bits, base)
        });
        let ((lo, hi), whole) = (tick.range(), tick.is_whole());
        let t_end = tick.t_end();
        let copy = OnceLock::new();
        let lease =
            Arc::new(Lease { shared: Arc::clone(shared), lookback, ends, bits, t_end, lo, hi, whole, start, copy });
        shared.leases.lock().unwrap_or_else(PoisonError::into_inner).push(Arc::downgrade(&lease));
        lease
    }

    /// A lease that owns its `copy` from the start and reads no buckets: a window rebuilt
    /// from its parts (see [`crate::Window::restore`]).
    /// `whole`: every index of `[lo, hi)` is selected (see [`Selection`]).
    pub(crate) fn restored(
        lookback: Vec<i64>,
        t_end: i64,
        ((lo, hi), whole): ((u64, u64), bool),
        copy: CopiedRuns,
    ) -> Arc<Lease> {
        let start = t_end - lookback.iter().copied().max().unwrap_or(0);
        let shared = Arc::new(Shared::new(Buckets::default(), None));
        let copy = OnceLock::from(copy);
        Arc::new(Lease { shared, lookback, ends: Vec::new(), bits: None, t_end, lo, hi, whole, start, copy })
    }

    pub(crate) fn lookback(&self) -> &[i64] {
        &self.lookback
    }

    /// Calls `visit` with the window's selection: from its copy if it has one, else from the
    /// buckets, held (read) for the call so that no trim can run meanwhile.
    pub(crate) fn with_selection<R>(&self, visit: impl FnOnce(&Selection<'_>) -> R) -> R {
        if let Some(copy) = self.copy.get() {
            return visit(&self.selection_of(copy));
        }
        let buckets = self.shared.read();
        // Copied while this thread waited for the lock: the buckets may be trimmed already.
        match self.copy.get() {
            Some(copy) => visit(&self.selection_of(copy)),
            None => visit(&self.selection_in(&buckets)),
        }
    }

    fn selection_in<'a>(&'a self, buckets: &'a Buckets) -> Selection<'a> {
        let range = ((self.lo, self.hi), self.whole);
        Selection::of_leased(buckets, &self.ends, self.bits(), &self.lookback, self.t_end, range).on(self.shared.pool())
    }

    fn selection_of<'a>(&'a self, copy: &'a CopiedRuns) -> Selection<'a> {
        let range = ((self.lo, self.hi), self.whole);
        Selection::of_copy(copy, self.bits(), &self.lookback, self.t_end, range).on(self.shared.pool())
    }

    fn bits(&self) -> Option<(&[u64], u64)> {
        self.bits.as_ref().map(|(words, base)| (&words[..], *base))
    }

    /// True once the events are copied out of the buckets.
    pub(crate) fn is_copied(&self) -> bool {
        self.copy.get().is_some()
    }
}

impl Drop for Lease {
    fn drop(&mut self) {
        GRIDS.give(std::mem::take(&mut self.lookback));
        ENDS.give(std::mem::take(&mut self.ends));
        if let Some((bits, _)) = self.bits.take() {
            BITS.give(bits);
        }
    }
}

#[cfg(test)]
mod tests {
    use crate::testing::{config, Scene};
    use crate::{Config, EventsView, Partitioner, Window};

    /// Every window's indices, read at its tick from the partitioner's buffer (no lease).
    fn at_ticks(events: &EventsView<'_>) -> Vec<Vec<i64>> {
        let mut partitioner = Partitioner::new(config(), None).unwrap();
        let mut indices = Vec::new();
        partitioner.push_with(events, |tick| indices.push(tick.selection.indices())).unwrap();
        partitioner.flush_with(|tick| indices.push(tick.selection.indices())).unwrap();
        indices
    }

    fn indices(windows: &[Window]) -> Vec<Vec<i64>> {
        windows.iter().map(|window| window.with_selection(|selection| selection.indices())).collect()
    }

    /// Windows kept past `dt_max` and out of the last `hold` events are copied and select
    /// the same; the buffer held back for the others stays within 2 dt_max of events plus
    /// `hold` (plus the clock's own max(t_ref, dt_max) and the half-dead trims), and a window
    /// among the last `hold` events is never copied.
    #[test]
    fn kept_windows_are_copied_once_old_and_select_the_same() {
        let scene = Scene::new(1_000_000, false);
        let expected = at_ticks(&scene.view(0..scene.len()));
        for hold in [0, 5_000] {
            let mut partitioner = Partitioner::new(config(), None).unwrap();
            partitioner.hold = hold;
            let (mut kept, mut read_at_once) = (Vec::new(), Vec::new());
            let mut peak = 0;
            for chunk in scene.chunks(0, 997) {
                let windows = partitioner.push(&chunk).unwrap();
                read_at_once.extend(indices(&windows));
                kept.extend(windows);
                peak = peak.max(partitioner.buffered());
            }
            let recent = scene.t[scene.len() - hold as usize - 1];
            assert!(kept.iter().filter(|window| window.t_end > recent).all(|window| !window.is_copied()));
            kept.extend(partitioner.flush().unwrap());
            read_at_once.truncate(kept.len());
            assert_eq!(indices(&kept), expected, "windows read long after their tick");
            assert_eq!(read_at_once[..], expected[..read_at_once.len()], "windows read at once");
            let copied = kept.iter().filter(|window| window.is_copied()).count();
            assert!(copied > kept.len() / 2, "{copied} of {} copied", kept.len());
            let rate = scene.len() as f64 / 1_000_000.0;
            assert!((peak as f64) < 2.0 * rate * 90_000.0 + 997.0 + hold as f64, "peak {peak}, hold {hold}");
        }
    }

    /// The selection kept from tick to tick (each patch's start, the bits) equals a scan of
    /// the stream against each tick's lookback, as the blob's density makes lookbacks shrink
    /// and grow, on a grid trimmed at every call (192 patches) and one trimmed round robin
    /// (3,072 patches); so do the runs found by stepping back before anyone read indices, and
    /// the selection kept from the tick after the first indices read on.
    #[test]
    fn kept_selections_equal_a_scan_of_the_stream_at_every_tick() {
        let scene = Scene::new(1_000_000, true);
        for (patch_size, read_from) in [(4, 0), (4, 30), (1, 0), (1, 30)] {
            let config = Config { patch_size, ..config() };
            let cols = 64 / patch_size as usize;
            let patch_of = |i: usize| {
                (scene.y[i] as usize / patch_size as usize) * cols + scene.x[i] as usize / patch_size as usize
            };
            let mut partitioner = Partitioner::new(config.clone(), None).unwrap();
            let (mut ticks, mut earlier_starts) = (0, 0);
            let mut starts: Vec<i64> = Vec::new();
            let mut check = |tick: &crate::Tick<'_>| {
                // Window starts that moved back since the last tick (a lookback that grew by
                // more than the clock moved): the selection grows at its old end too.
                let now: Vec<i64> = tick.lookback.iter().map(|&lookback| tick.t_end - lookback).collect();
                earlier_starts += now.iter().zip(&starts).filter(|(now, before)| now < before).count();
                starts = now;
                let first = scene.t.partition_point(|&t| t < tick.t_end - config.dt_max);
                let last = scene.t.partition_point(|&t| t < tick.t_end);
                let selected: Vec<usize> =
                    (first..last).filter(|&i| scene.t[i] >= tick.t_end - tick.lookback[patch_of(i)]).collect();
                // The bits are kept from the tick after the first read of indices on.
                assert_eq!(tick.selection.bits().is_some(), tick.index > read_from, "tick {}", tick.index);
                if tick.index >= read_from {
                    let expected: Vec<i64> = selected.iter().map(|&i| i as i64).collect();
                    assert_eq!(tick.selection.indices(), expected, "tick {}", tick.index);
                    assert_eq!(tick.selection.count(), selected.len());
                }
                let mut by_patch = vec![Vec::new(); tick.lookback.len()];
                selected.iter().for_each(|&i| by_patch[patch_of(i)].push(i as u64));
                for (patch, expected) in by_patch.iter().enumerate() {
                    let run: Vec<u64> = tick.selection.patch_events(patch).iter().map(|event| event.global).collect();
                    assert_eq!(&run, expected, "tick {} patch {patch}", tick.index);
                }
                ticks += 1;
            };
            for chunk in scene.chunks(0, 1_499) {
                partitioner.push_with(&chunk, &mut check).unwrap();
            }
            partitioner.flush_with(&mut check).unwrap();
            assert!(ticks > 50 && earlier_starts > 5, "{ticks} ticks, {earlier_starts} starts moved back");
        }
    }

    /// Windows whose patches share one lookback (fixed windows, one patch, or every patch at
    /// `dt_max` while the blob is away) are their range of the stream: at their tick, leased
    /// and copied, their indices, count and records equal a scan of the stream, before and
    /// after the bits of other windows are kept.
    #[test]
    fn windows_of_one_lookback_are_their_range_of_the_stream() {
        let scene = Scene::new(600_000, true);
        let fixed = Config { dt_min: 2_000, dt_max: 2_000, ..config() };
        let one_patch = Config { patch_size: 64, ..config() };
        let saturating = Config { dt_max: 3_000, gamma: 0.2, ..config() };
        for config in [fixed, one_patch, saturating] {
            let scan = |t_end: i64, lookback: &[i64]| -> Vec<i64> {
                let cols = 64usize.div_ceil(config.patch_size as usize);
                let patch = |i: usize| {
                    (scene.y[i] as usize / config.patch_size as usize) * cols
                        + scene.x[i] as usize / config.patch_size as usize
                };
                (0..scene.len())
                    .filter(|&i| scene.t[i] < t_end && scene.t[i] >= t_end - lookback[patch(i)])
                    .map(|i| i as i64)
                    .collect()
            };
            let records_of = |indices: &[i64]| -> Vec<u8> {
                let mut records = vec![0u8; indices.len() * crate::EVENT_RECORD_SIZE];
                for (record, &i) in records.chunks_exact_mut(crate::EVENT_RECORD_SIZE).zip(indices) {
                    let i = i as usize;
                    crate::events::write_record(record, scene.x[i], scene.y[i], scene.t[i], scene.p[i]);
                }
                records
            };
            let mut partitioner = Partitioner::new(config.clone(), None).unwrap();
            partitioner.hold = 0;
            let (mut whole, mut other, mut kept) = (0, 0, Vec::new());
            for chunk in scene.chunks(0, 4_999) {
                for window in partitioner.push(&chunk).unwrap() {
                    let expected = scan(window.t_end, window.lookback());
                    let uniform = window.lookback().iter().all(|&lookback| lookback == window.lookback()[0]);
                    (whole, other) = if uniform { (whole + 1, other) } else { (whole, other + 1) };
                    window.with_selection(|selection| {
                        assert_eq!(selection.is_whole(), uniform);
                        assert_eq!(selection.indices(), expected, "window {}", window.index);
                        assert_eq!(selection.count(), expected.len());
                        assert_eq!(selection.records(), records_of(&expected));
                    });
                    kept.push((window, expected));
                }
            }
            for (window, expected) in &kept {
                assert_eq!(window.with_selection(|selection| selection.indices()), *expected, "kept {}", window.index);
            }
            assert!(kept.iter().any(|(window, _)| window.is_copied()));
            assert!(whole >= 10, "{whole} windows of one lookback");
            if config.patch_size == 4 && config.dt_min < config.dt_max {
                assert!(other >= 10, "{other} windows of several lookbacks");
            }
        }
    }

    #[test]
    fn windows_outlive_their_partitioner() {
        let scene = Scene::new(200_000, false);
        let events = scene.view(0..scene.len());
        let mut partitioner = Partitioner::new(config(), None).unwrap();
        let mut windows = partitioner.push(&events).unwrap();
        windows.extend(partitioner.flush().unwrap());
        let young = windows.iter().filter(|window| !window.is_copied()).count();
        assert!(young > 0);
        drop(partitioner);
        assert!(windows.iter().all(Window::is_copied));
        assert_eq!(indices(&windows), at_ticks(&events));
    }

    #[test]
    fn windows_read_on_another_thread_while_the_stream_goes_on() {
        let scene = Scene::new(1_000_000, false);
        let expected = at_ticks(&scene.view(0..scene.len()));
        let mut partitioner = Partitioner::new(config(), None).unwrap();
        partitioner.hold = 0;
        let half = scene.len() / 2;
        let windows = partitioner.push(&scene.view(0..half)).unwrap();
        let count = windows.len();
        std::thread::scope(|scope| {
            let reader = scope.spawn(|| (0..200).map(|_| indices(&windows)).collect::<Vec<_>>());
            for chunk in scene.chunks(half, 1_000) {
                partitioner.push(&chunk).unwrap();
            }
            for read in reader.join().unwrap() {
                assert_eq!(read[..], expected[..count]);
            }
        });
        assert!(windows.iter().all(Window::is_copied), "the stream moved on by far more than dt_max");
    }
}
