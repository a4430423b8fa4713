//! The buckets' work split over bands of patches, for a partitioner on several threads.
//!
//! The per-patch steps of the buckets (appending a chunk, moving each patch's window start,
//! trimming) touch only their own patch's state, so the grid is cut into contiguous bands of
//! patches and each band is one task: the same steps in the same order per patch, hence the
//! same buckets, windows and indices on any number of threads. What is shared stays on the
//! calling thread: the stream-ordered log, the clock's counts, entering the events before a
//! tick (a band would have to pass over all of them to find its own; a tick's many are
//! tallied by patch on every thread instead, see [`super::tally`]), and the selection's
//! bits (a band hands over the bits it would flip, applied after the bands; different
//! patches' events are different bits, so their order is free). Bands are cut where they
//! balance the events of a recent large chunk.

use std::collections::HashMap;
use std::sync::{Arc, Mutex, OnceLock, PoisonError};

use super::buckets::{Band, Buckets, Event, FIRST_ROOM};
use crate::fork::Threads;
use crate::{EventRange, EventSource};

/// A chunk of fewer events is appended as one band on the calling thread: waking the workers
/// would cost more than it saves. (The tests split nearly every chunk, on small scenes.)
#[cfg(not(test))]
const PARALLEL_WORK: usize = 1 << 14;
#[cfg(test)]
const PARALLEL_WORK: usize = 16;

/// The smallest grid (patches) whose bucket work runs in bands (32,768: 1280 x 720 in
/// patches of 4). Below it a window start costs a few loads per patch, the buckets fit
/// one core's cache, and the calling thread reading buckets a worker wrote costs more than the
/// split saves.
#[cfg(not(test))]
const BANDED_GRID: usize = 2 * PARALLEL_WORK;
#[cfg(test)]
const BANDED_GRID: usize = 1;

/// The most events of a chunk the bands group at once, so that a band's scratch (4 bytes per
/// event of the piece for its own events' positions, and those events grouped) stays bounded
/// however large a push is. (The tests cut their small scenes into several pieces.)
#[cfg(not(test))]
const PIECE: usize = 1 << 20;
#[cfg(test)]
const PIECE: usize = 40;

/// The blocks of adjacent patches a band's events are grouped into before they go to their
/// buckets, where they fill more than [`SCATTERED_RUNS`] patches (see [`append_band`]): few
/// enough that their write positions stay in cache.
const BLOCKS: usize = 128;

/// The most patches a chunk's events may fill to go to their buckets in stream order, whose
/// tails (one line each) then stay in cache. (The tests take both ways on their small grids.)
#[cfg(not(test))]
const SCATTERED_RUNS: usize = 4096;
#[cfg(test)]
const SCATTERED_RUNS: usize = 16;

/// How many events ahead a block's copy into its buckets prefetches a bucket's tail.
const TAILS_AHEAD: usize = 16;

/// Large chunks between two cuts of the bands: the events' layout drifts slowly, and a cut
/// reads the chunk again.
const RECUT_EVERY: usize = 4;

/// A band's scratch, kept between calls: a chunk's events of the band grouped, and the bits
/// its step would flip.
#[derive(Debug, Default)]
pub(super) struct Scratch {
    grouped: Grouped,
    /// Per patch a count, then a cursor.
    cursor: Vec<u32>,
    /// Per block of patches a cursor.
    blocks: Vec<u32>,
    /// On bands: the positions in the chunk of the band's own events.
    own: Vec<u32>,
    flips: Vec<u64>,
    /// Per tick, the patches whose window start walks (see [`Band::select`]).
    moving: Vec<u32>,
    dead: u64,
}

/// A chunk's events grouped by blocks of patches, with each event's patch in the band
/// (recycled with the log's memory: it grows to the largest chunk grouped).
#[derive(Debug, Default)]
pub(super) struct Grouped {
    events: Vec<Event>,
    patches: Vec<u32>,
}

impl Grouped {
    pub(super) fn bytes(&self) -> usize {
        self.events.capacity() * std::mem::size_of::<Event>() + self.patches.capacity() * std::mem::size_of::<u32>()
    }
}

/// The threads a partitioner's buckets are worked on, and where its bands are cut.
#[derive(Debug)]
pub(super) struct Workers {
    pool: Arc<Threads>,
    /// Band `i` is the patches `bounds[i]..bounds[i + 1]`.
    bounds: Vec<usize>,
    scratch: Vec<Scratch>,
    /// Per patch a count (zero between calls), to cut the bands by.
    counts: Vec<u32>,
    /// Large chunks appended since the bands were last cut.
    since_cut: usize,
    /// The grid is large enough for bands (see [`BANDED_GRID`]); else every step runs on the
    /// calling thread.
    banded: bool,
}

static POOLS: OnceLock<Mutex<HashMap<usize, Arc<Threads>>>> = OnceLock::new();

/// One pool per thread count, shared by every partitioner asking for it: a partitioner is
/// cheap to make, and a stream of them does not start threads each time. A pool of another
/// count that no partitioner holds any more is let go when a new one starts, so a sweep over
/// thread counts keeps only the threads in use. A fork's child starts its own (see
/// [`crate::fork`]).
fn pool(threads: usize) -> Result<Arc<Threads>, String> {
    let mut pools = POOLS.get_or_init(Default::default).lock().unwrap_or_else(PoisonError::into_inner);
    pools.retain(|_, pool| pool.here().is_some());
    if let Some(pool) = pools.get(&threads) {
        return Ok(Arc::clone(pool));
    }
    pools.retain(|_, pool| Arc::strong_count(pool) > 1);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .thread_name(|i| format!("astw-partition-{i}"))
        .build()
        .map_err(|error| error.to_string())?;
    let pool = Arc::new(Threads::new(pool));
    pools.insert(threads, Arc::clone(&pool));
    Ok(pool)
}

impl Workers {
    /// Workers for `threads` threads over `patches` patches; `None` on one thread (or fewer
    /// patches than threads), where every step runs on the calling thread. The calling thread
    /// works the first band itself (see [`run_bands`]), so the pool holds one thread fewer: a
    /// worker more would find no band, and spin beside the calling thread for a core.
    pub(super) fn new(threads: usize, patches: usize) -> Result<Option<Self>, String> {
        if threads <= 1 || patches < threads {
            return Ok(None);
        }
        let bounds = (0..=threads).map(|band| band * patches / threads).collect();
        let scratch = (0..threads).map(|_| Scratch::default()).collect();
        let counts = vec![0; patches];
        let banded = patches >= BANDED_GRID;
        Ok(Some(Workers { pool: pool(threads - 1)?, bounds, scratch, counts, since_cut: 0, banded }))
    }

    /// Cuts the bands where they hold equal shares of `patches` (a chunk's events' patches,
    /// every 8th of them counted; each patch also weighs one).
    fn cut(&mut self, patches: &[u32]) {
        let total = self.counts.len();
        let counts = &mut self.counts;
        patches.iter().step_by(8).for_each(|&patch| counts[patch as usize] += 1);
        let bands = self.scratch.len();
        let weight = (patches.len().div_ceil(8) + total) as u64;
        let share = |band: usize| weight * band as u64 / bands as u64;
        let (mut running, mut band, mut next) = (0u64, 0, share(1));
        for (patch, count) in counts.iter_mut().enumerate() {
            while band + 1 < bands && running >= next {
                band += 1;
                self.bounds[band] = patch;
                next = share(band + 1);
            }
            running += u64::from(*count) + 1;
            *count = 0;
        }
        for rest in band + 1..bands {
            self.bounds[rest] = total;
        }
    }

    /// Appends a large chunk, each band finding its own events in it (the bands cut anew
    /// every few chunks), [`PIECE`] events at a time.
    fn append(&mut self, buckets: &mut Buckets, events: &impl EventSource, patches: &[u32], global: u64) {
        if self.since_cut.is_multiple_of(RECUT_EVERY) {
            self.cut(patches);
        }
        self.since_cut += 1;
        for start in (0..patches.len()).step_by(PIECE) {
            let stop = (start + PIECE).min(patches.len());
            let (piece, patches) = (EventRange::new(events, start, stop), &patches[start..stop]);
            let pool = self.pool.here().map(|pool| (pool, &self.bounds[..]));
            run_bands(pool, &mut self.scratch, buckets, |band, scratch| {
                append_band(band, scratch, &piece, patches, global + start as u64, true)
            });
        }
    }
}

/// Runs `work` on every band, on `pool` when given (with the band bounds), else as one band
/// on the calling thread; then applies the bits the bands flipped, and returns the events the
/// bands report dead.
fn run_bands(
    pool: Option<(&rayon::ThreadPool, &[usize])>,
    scratch: &mut [Scratch],
    buckets: &mut Buckets,
    work: impl Fn(&mut Band<'_>, &mut Scratch) + Sync,
) -> u64 {
    let (bands, bits) = match pool {
        Some((_, bounds)) => buckets.bands(bounds),
        None => {
            let (band, bits) = buckets.whole();
            (vec![band], bits)
        }
    };
    let scratch = &mut scratch[..bands.len()];
    let mut tasks = bands.into_iter().zip(scratch.iter_mut());
    match pool {
        // The calling thread takes the first band itself: one wake-up fewer to wait for.
        Some((pool, _)) => pool.in_place_scope(|scope| {
            let first = tasks.next();
            let work = &work;
            for (mut band, scratch) in tasks {
                scope.spawn(move |_| work(&mut band, scratch));
            }
            if let Some((mut band, scratch)) = first {
                work(&mut band, scratch);
            }
        }),
        None => tasks.for_each(|(mut band, scratch)| work(&mut band, scratch)),
    }
    let mut dead = 0;
    for scratch in scratch {
        scratch.flips.drain(..).for_each(|flip| bits.apply(flip));
        dead += std::mem::take(&mut scratch.dead);
    }
    dead
}

/// How the log works its buckets: on the calling thread, or in bands on workers.
#[derive(Debug)]
pub(super) enum Split {
    One(Scratch),
    Bands(Workers),
}

impl Split {
    pub(super) fn new(threads: usize, patches: usize) -> Result<Self, String> {
        Ok(match Workers::new(threads, patches)? {
            Some(workers) => Split::Bands(workers),
            None => Split::One(Scratch::default()),
        })
    }

    pub(super) fn threads(&self) -> usize {
        match self {
            Split::One(_) => 1,
            Split::Bands(workers) => workers.scratch.len(),
        }
    }

    /// The threads besides the calling one, if any.
    pub(super) fn pool(&self) -> Option<Arc<Threads>> {
        match self {
            Split::One(_) => None,
            Split::Bands(workers) => Some(Arc::clone(&workers.pool)),
        }
    }

    /// The scratch of the calling thread.
    fn first_scratch(&mut self) -> &mut Scratch {
        match self {
            Split::One(scratch) => scratch,
            Split::Bands(workers) => &mut workers.scratch[0],
        }
    }

    /// The scratch grouping buffer of one thread, to recycle.
    pub(super) fn take_grouped(&mut self) -> Grouped {
        std::mem::take(&mut self.first_scratch().grouped)
    }

    pub(super) fn give_grouped(&mut self, grouped: Grouped) {
        self.first_scratch().grouped = grouped;
    }

    /// Runs `work` on the bands when the step is `large` and the grid banded (see
    /// [`run_bands`]), else as one band on the calling thread.
    fn run(&mut self, buckets: &mut Buckets, large: bool, work: impl Fn(&mut Band<'_>, &mut Scratch) + Sync) -> u64 {
        let in_bands = large && self.in_bands();
        match self {
            Split::Bands(workers) if in_bands => {
                let pool = workers.pool.here().map(|pool| (pool, &workers.bounds[..]));
                run_bands(pool, &mut workers.scratch, buckets, work)
            }
            Split::Bands(workers) => run_bands(None, &mut workers.scratch, buckets, work),
            Split::One(scratch) => run_bands(None, std::slice::from_mut(scratch), buckets, work),
        }
    }

    /// The threads besides the calling one that a large step of a banded grid is split over
    /// (none on a smaller grid, see [`BANDED_GRID`]).
    pub(super) fn banded_pool(&self) -> Option<&rayon::ThreadPool> {
        match self {
            Split::Bands(workers) if workers.banded => workers.pool.here(),
            _ => None,
        }
    }

    /// Whether a large step runs on the bands (else on the calling thread, whose flips need
    /// not wait for other bands' and are applied at once).
    fn in_bands(&self) -> bool {
        matches!(self, Split::Bands(workers) if workers.banded)
    }

    /// Appends checked `events` (global indices from `global` on, `patches` theirs) to their
    /// buckets.
    pub(super) fn append(&mut self, buckets: &mut Buckets, events: &impl EventSource, patches: &[u32], global: u64) {
        if let Split::Bands(workers) = self {
            if patches.len() >= PARALLEL_WORK && workers.banded {
                return workers.append(buckets, events, patches, global);
            }
        }
        self.run(buckets, false, |band, scratch| append_band(band, scratch, events, patches, global, false));
    }

    /// Enters the events of the stream-ordered `patches` and `t` into their buckets' entered
    /// parts (their bits are set by the caller), calling `visit(patch)` for each (the clock's
    /// counts, in the same pass). On the calling thread: a band would have to pass over every
    /// entering event to find its own, which costs about what entering them does (many
    /// entering events are tallied instead, see [`super::tally`]).
    pub(super) fn enter(buckets: &mut Buckets, patches: &[u32], t: &[i64], mut visit: impl FnMut(usize)) {
        let tracking = buckets.tracking;
        let (mut band, _) = buckets.whole();
        for (&patch, &t) in patches.iter().zip(t) {
            visit(patch as usize);
            band.enter(patch as usize, t, tracking);
        }
    }

    /// Moves every patch's window start (see [`Band::select`]), on the bands of a banded grid.
    pub(super) fn select(&mut self, buckets: &mut Buckets, t_end: i64, lookback: &[i64], unread_before: i64) {
        if !self.in_bands() {
            let (mut band, bits) = buckets.whole();
            let moving = &mut self.first_scratch().moving;
            return band.select(t_end, lookback, unread_before, moving, &mut |flip| bits.apply(flip));
        }
        self.run(buckets, true, |band, scratch| {
            let (flips, moving) = (&mut scratch.flips, &mut scratch.moving);
            band.select(t_end, &lookback[band.patches()], unread_before, moving, &mut |flip| flips.push(flip));
        });
    }

    /// Trims the buckets of the patches `sweep` visits before `keep_from`; returns the events
    /// forgotten. On the bands of a banded grid: a sweep of a large grid moves the live part
    /// of thousands of buckets.
    pub(super) fn trim(&mut self, buckets: &mut Buckets, sweep: Sweep, keep_from: i64) -> u64 {
        let tracking = buckets.tracking;
        if !self.in_bands() {
            let (mut band, bits) = buckets.whole();
            let patches = sweep.patches(0..band.len());
            return patches.map(|patch| band.trim(patch, keep_from, tracking, &mut |flip| bits.apply(flip))).sum();
        }
        self.run(buckets, true, |band, scratch| {
            let own = band.patches();
            let (flips, mut dead) = (&mut scratch.flips, 0);
            for patch in sweep.patches(own.clone()) {
                dead += band.trim(patch - own.start, keep_from, tracking, &mut |flip| flips.push(flip));
            }
            scratch.dead = dead;
        })
    }
}

/// The patches one trim visits: the blocks of [`Sweep::BLOCK`] patches whose index is
/// `phase` modulo `phases`, so that each patch is visited once every `phases` trims, and each
/// band (a contiguous range of patches) finds its share of them whatever its bounds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct Sweep {
    pub(super) phase: usize,
    pub(super) phases: usize,
}

impl Sweep {
    const BLOCK: usize = 64;

    /// The patches of `range` this sweep visits, ascending.
    fn patches(self, range: std::ops::Range<usize>) -> impl Iterator<Item = usize> {
        let first = range.start / Self::BLOCK;
        let first = first + (self.phase + self.phases - first % self.phases) % self.phases;
        (first..)
            .step_by(self.phases)
            .map(|block| block * Self::BLOCK)
            .take_while(move |&start| start < range.end)
            .flat_map(move |start| start.max(range.start)..(start + Self::BLOCK).min(range.end))
    }
}

/// Appends the chunk's events whose patch lies in `band` to their buckets. A chunk with
/// fewer events than the band has patches (a live camera's 1 ms on a large sensor): straight
/// into the buckets, since the grouping's passes over the band would cost more than the
/// events. Larger chunks are counted by patch first (another band's events count in a spare
/// last slot: no branch to mispredict where bands' events interleave; `banded`: one of
/// several bands, whose own events' positions are noted in that pass, so that only they are
/// read), then go in by one of two ways:
/// - where their runs are few ([`SCATTERED_RUNS`] patches or fewer, events that cluster),
///   each in stream order to its bucket's tail, room made first for the chunk's events of
///   each patch: the few thousand tails stay in cache (a sort by patch into scratch and a
///   copy of each run wrote each event twice);
/// - else grouped in scratch by [`BLOCKS`] blocks of adjacent patches, then each block's
///   events in stream order to their buckets' tails. Writing each event of the chunk to its
///   own bucket would make nearly every event wait for a cold tail, and a sort by patch
///   would scatter its writes over the whole chunk, out of cache; a block's few hundred tails
///   stay in cache while its events go in, so only a patch's first event of the chunk waits.
fn append_band(
    band: &mut Band<'_>,
    scratch: &mut Scratch,
    events: &impl EventSource,
    patches: &[u32],
    global: u64,
    banded: bool,
) {
    debug_assert!(banded || band.patches().start == 0, "one band alone is the whole grid");
    let (lo, len) = (band.patches().start as u32, band.len() as u32);
    // Another band's patch wraps past `len` (below `lo`) or lies at or past it.
    let local = |patch: u32| patch.wrapping_sub(lo).min(len) as usize;
    if patches.len() < band.len() {
        return for_each_own(events, None, global, |i, event| {
            let patch = local(patches[i]);
            if patch < len as usize {
                band.bucket(patch).push(event);
            }
        });
    }
    let Scratch { grouped: Grouped { events: grouped, patches: locals }, cursor, blocks, own, .. } = scratch;
    cursor.clear();
    cursor.resize(len as usize + 1, 0);
    own.clear();
    if banded {
        own.resize(patches.len(), 0);
        let mut mine = 0;
        for (i, &patch) in patches.iter().enumerate() {
            let patch = local(patch);
            cursor[patch] += 1;
            // A piece holds at most PIECE events: its positions fit u32.
            own[mine] = i as u32;
            mine += usize::from(patch < len as usize);
        }
        own.truncate(mine);
    } else {
        patches.iter().for_each(|&patch| cursor[local(patch)] += 1);
    }
    let own = banded.then_some(&own[..]);
    let counts = &cursor[..len as usize];
    if counts.iter().filter(|&&count| count > 0).count() <= SCATTERED_RUNS {
        for (patch, &count) in counts.iter().enumerate().filter(|(_, &count)| count > 0) {
            let (bucket, count) = (band.bucket(patch), count as usize);
            // Room for a few chunks at once: growing 4, 8, 16, ... from empty costs a realloc
            // per doubling, for tens of thousands of buckets.
            bucket.reserve(if bucket.capacity() == 0 { FIRST_ROOM.max(2 * count) } else { count });
        }
        for_each_own(events, own, global, |i, event| band.bucket(local(patches[i])).push(event));
        return;
    }
    let mut running = 0;
    for slot in cursor[..len as usize].iter_mut() {
        let count = *slot;
        *slot = running;
        running += count;
    }
    // Every slot below `running` is written once below, so the scratch is only grown, never
    // cleared: its stale tail is never read.
    if grouped.len() < running as usize {
        grouped.resize(running as usize, Event::default());
    }
    if locals.len() < running as usize {
        locals.resize(running as usize, 0);
    }
    // Blocks of 2^shift patches, at most BLOCKS of them; block b starts where its first
    // patch's group would.
    let shift = (len as usize).div_ceil(BLOCKS).next_power_of_two().trailing_zeros();
    blocks.clear();
    blocks.extend(cursor[..len as usize].iter().step_by(1 << shift));
    for_each_own(events, own, global, |i, event| {
        let patch = local(patches[i]);
        let slot = &mut blocks[patch >> shift];
        grouped[*slot as usize] = event;
        locals[*slot as usize] = patch as u32;
        *slot += 1;
    });
    let (grouped, locals) = (&grouped[..running as usize], &locals[..running as usize]);
    for (next, (event, &patch)) in grouped.iter().zip(locals).enumerate() {
        // A block's few hundred tails do not stay in L1, and each store waited on its line:
        // the tail a few events ahead is fetched meanwhile.
        if let Some(&ahead) = locals.get(next + TAILS_AHEAD) {
            if let Some(tail) = band.bucket(ahead as usize).spare_capacity_mut().first() {
                mem_prefetch::prefetch_write_data::<_, 3>(tail);
            }
        }
        let bucket = band.bucket(patch as usize);
        if bucket.capacity() == 0 {
            bucket.reserve(FIRST_ROOM);
        }
        bucket.push(*event);
    }
}

/// Calls `visit(i, event)` for the chunk's events the band owns, in stream order: those at
/// the positions `own` notes, else all.
fn for_each_own(events: &impl EventSource, own: Option<&[u32]>, global: u64, mut visit: impl FnMut(usize, Event)) {
    let event = |i: usize, x, y, t, p: u8| Event { t, global: global + i as u64, x, y, p: u8::from(p > 0) };
    match own {
        Some(own) => own.iter().for_each(|&i| {
            let i = i as usize;
            visit(i, event(i, events.x(i), events.y(i), events.t(i), events.p(i)));
        }),
        None => {
            let mut i = 0;
            events.for_each(|x, y, t, p| {
                visit(i, event(i, x, y, t, p));
                i += 1;
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::{Sweep, Workers};
    use crate::testing::{config, Scene};
    use crate::{Config, Controller, Partitioner};

    /// Each tick's end, lookback grid and indices read at the tick.
    type Ticks = Vec<(i64, Vec<i64>, Vec<i64>)>;

    /// What a run shows: every tick, and the events held after each push.
    fn run(config: &Config, scene: &Scene, chunk: usize, threads: usize) -> (Ticks, Vec<u64>) {
        let mut partitioner = Partitioner::with_threads(config.clone(), None, threads).unwrap();
        let (mut ticks, mut held) = (Vec::new(), Vec::new());
        let mut visit =
            |tick: &crate::Tick<'_>| ticks.push((tick.t_end, tick.lookback.to_vec(), tick.selection.indices()));
        for chunk in scene.chunks(0, chunk) {
            partitioner.push_with(&chunk, &mut visit).unwrap();
            held.push(partitioner.buffered());
        }
        partitioner.flush_with(&mut visit).unwrap();
        (ticks, held)
    }

    /// The calling thread works a band itself, so the pool holds one thread fewer than asked.
    #[test]
    fn the_calling_thread_and_the_pool_make_the_threads_asked_for() {
        for threads in [2, 3, 8] {
            let workers = Workers::new(threads, 1_000).unwrap().expect("banded");
            assert_eq!(workers.pool.here().expect("started here").current_num_threads() + 1, threads);
            assert_eq!(workers.scratch.len(), threads, "a band per thread");
        }
        assert!(Workers::new(1, 1_000).unwrap().is_none(), "one thread has no pool");
    }

    /// Starting a pool lets go of those of other counts no workers hold, and keeps the held.
    /// (Counts no other test asks for: the tests run side by side.)
    #[test]
    fn pools_no_workers_hold_are_let_go_when_another_starts() {
        let pools = || {
            let pools = super::POOLS.get().expect("started").lock().unwrap_or_else(std::sync::PoisonError::into_inner);
            (pools.contains_key(&12), pools.contains_key(&16))
        };
        let held = Workers::new(13, 1_000).unwrap().expect("banded");
        drop(Workers::new(17, 1_000).unwrap());
        drop(Workers::new(19, 1_000).unwrap());
        assert_eq!(pools(), (true, false));
        assert_eq!(held.pool.here().expect("started here").current_num_threads(), 12);
    }

    /// Over `phases` trims every patch is visited exactly once, whichever bands the grid is
    /// cut into, and a trim visits the same patches on any cut.
    #[test]
    fn a_sweep_visits_each_patch_once_per_round_on_any_bands() {
        for (patches, phases) in [(1, 1), (700, 1), (1_000, 3), (57_600, 8), (10_000, 8)] {
            for cuts in [vec![0, patches], vec![0, patches / 3, patches], vec![0, 63, 64, 65, 129, patches]] {
                let cuts: Vec<usize> = cuts.into_iter().filter(|&cut| cut <= patches).collect();
                let mut seen = vec![0; patches];
                for phase in 0..phases {
                    let sweep = Sweep { phase, phases };
                    let visited: Vec<usize> =
                        cuts.windows(2).flat_map(|band| sweep.patches(band[0]..band[1])).collect();
                    assert_eq!(
                        visited,
                        sweep.patches(0..patches).collect::<Vec<_>>(),
                        "{patches} patches, cuts {cuts:?}"
                    );
                    visited.iter().for_each(|&patch| seen[patch] += 1);
                }
                assert!(seen.iter().all(|&count| count == 1), "{patches} patches in {phases} phases, cuts {cuts:?}");
            }
        }
    }

    /// On 2 and 3 threads (bands cut anew at every large chunk) the windows, their indices and
    /// the events held equal one thread's, for the paper's rule, the closed loop and fixed
    /// windows, on a grid trimmed whole at each tick and one trimmed round robin, and on one
    /// of 12 patches, whose chunks go in by patch (the others' grouped by blocks of patches).
    #[test]
    fn bands_on_any_number_of_threads_give_one_threads_windows() {
        let scene = Scene::new(600_000, true);
        let configs = [
            config(),
            Config { patch_size: 1, ..config() },
            Config { patch_size: 16, ..config() },
            Config { controller: Controller::Occupancy, ..config() },
            Config { dt_min: 2_000, dt_max: 2_000, ..config() },
        ];
        for config in configs {
            for chunk in [97, 5_000, 1 << 16] {
                let one = run(&config, &scene, chunk, 1);
                assert!(one.0.len() > 20 && one.0.iter().any(|tick| !tick.2.is_empty()));
                for threads in [2, 3] {
                    assert_eq!(run(&config, &scene, chunk, threads), one, "{threads} threads, chunks of {chunk}");
                }
            }
        }
    }

    /// Chunks wait in the log's staging buffer until it holds sixteen events per patch (those
    /// of an event per patch or more go straight to the buckets where a tick takes them at
    /// once), and a large chunk after staged ones goes after them: the windows and their
    /// indices are those of one whole push, on one thread and two.
    #[test]
    fn staged_small_chunks_give_the_windows_of_one_push() {
        let scene = Scene::new(600_000, true);
        for config in [config(), Config { patch_size: 1, ..config() }, Config { patch_size: 16, ..config() }] {
            let windows = |sizes: &[usize], threads| {
                let mut partitioner = Partitioner::with_threads(config.clone(), None, threads).unwrap();
                let mut ticks = Vec::new();
                let mut visit = |tick: &crate::Tick<'_>| ticks.push((tick.t_end, tick.selection.indices()));
                let mut start = 0;
                for &size in sizes.iter().cycle() {
                    let stop = (start + size).min(scene.len());
                    partitioner.push_with(&scene.view(start..stop), &mut visit).unwrap();
                    start = stop;
                    if start == scene.len() {
                        break;
                    }
                }
                partitioner.flush_with(&mut visit).unwrap();
                ticks
            };
            let whole = windows(&[scene.len()], 1);
            assert!(whole.len() > 20);
            // Below and above the grid's patches (192, 3,072 at patch size 1 and 12 at 16)
            // and its staging threshold (sixteen per patch).
            for sizes in [&[1][..], &[97], &[50, 3_000, 7, 900, 13_000]] {
                for threads in [1, 2] {
                    assert_eq!(windows(sizes, threads), whole, "chunks of {sizes:?}, {threads} threads");
                }
            }
        }
    }

    /// Owned windows read long after their tick (leased, then copied out) select the same on
    /// two threads as on one.
    #[test]
    fn owned_windows_on_two_threads_select_as_on_one() {
        let scene = Scene::new(800_000, false);
        let windows = |threads| {
            let mut partitioner = Partitioner::with_threads(config(), None, threads).unwrap();
            partitioner.hold = 0;
            let mut windows = Vec::new();
            for chunk in scene.chunks(0, 1_499) {
                windows.extend(partitioner.push(&chunk).unwrap());
            }
            windows.extend(partitioner.flush().unwrap());
            let copied = windows.iter().filter(|window| window.is_copied()).count();
            let indices: Vec<Vec<i64>> = windows.iter().map(|w| w.with_selection(|s| s.indices())).collect();
            (indices, copied)
        };
        let (one, two) = (windows(1), windows(2));
        assert!(one.1 > 0, "some windows were copied out");
        assert_eq!(two, one);
    }
}
