//! Retrieval: the events a window selects, found output-sensitively.
//!
//! Window k selects, per patch, the events with `T_k - L[patch] <= t < T_k`: one contiguous
//! run of the patch's bucket (during the tick, or later for a window that leases it), or of
//! a copy of those runs. A tick costs O(patches + selected), whatever the longest lookback
//! holds; its ascending indices come from the bits the buckets keep for the pending tick
//! (or a window's copy of them), else from a bitmap of the runs; a window whose patches all
//! share one lookback selects its whole range of the stream, and its indices are that range.

use std::borrow::Cow;

use crate::events::{write_record, EVENT_RECORD_SIZE};
use crate::recycle::{has_room_for_output, Pool};
use crate::retrieval::buckets::{Buckets, Event};

/// Recycled buffers of owned selections (see [`crate::recycle`]).
pub(crate) static EVENTS: Pool<Event> = Pool::new();
static STARTS: Pool<u32> = Pool::new();
pub(crate) static GRIDS: Pool<i64> = Pool::new();

/// A word's set bits written unconditionally by [`word_indices`], where it has at most this
/// many; and the slots a byte of a denser word writes.
const UNROLLED: usize = 8;
/// The slots past the last index that [`Selection::indices`] may write into and truncate.
const INDICES_SLACK: usize = UNROLLED;

/// The fewest indices written on several threads, where the selection has them (see
/// [`indices_of`]): waking a parked thread and waiting for it can cost what writing a hundred
/// thousand indices does. (The tests split nearly every window, on small scenes.)
#[cfg(not(test))]
const PARALLEL_INDICES: usize = 1 << 18;
#[cfg(test)]
const PARALLEL_INDICES: usize = 16;

/// Per byte value, the positions of its set bits, ascending (the rest zero), and how many.
static BYTE_BITS: [([u8; 8], u8); 256] = byte_bits();

const fn byte_bits() -> [([u8; 8], u8); 256] {
    let mut table = [([0u8; 8], 0u8); 256];
    let mut byte = 0;
    while byte < 256 {
        let (mut bit, mut set) = (0, 0);
        while bit < 8 {
            if byte >> bit & 1 == 1 {
                table[byte].0[set] = bit as u8;
                set += 1;
            }
            bit += 1;
        }
        table[byte].1 = set as u8;
        byte += 1;
    }
    table
}

/// Where a selection's per-patch runs live.
#[derive(Debug, Clone, Copy)]
enum Runs<'a> {
    /// The partitioner's buckets: each patch's run is found at the tail of its events before
    /// `ends` (see [`Buckets::ends`]; `None` during the tick: all entered events).
    Buckets { buckets: &'a Buckets, ends: Option<&'a [u64]> },
    /// An owned copy: patch `i`'s run is `events[starts[i]..starts[i + 1]]`.
    Flat { starts: &'a [u32], events: &'a [Event] },
    /// A [`crate::retrieval::index::PatchIndex`]: patch `i`'s run is `events[starts[i]..ends[i]]`.
    Ranges { starts: &'a [usize], ends: &'a [usize], events: &'a [Event] },
}

/// What one window selects. No selected event lies below global index `lo`; all lie below `hi`.
#[derive(Debug, Clone, Copy)]
pub struct Selection<'a> {
    runs: Runs<'a>,
    /// The selection as bits in stream order, where they are kept ready (the pending tick's
    /// in the buckets, a leased window's copy of them): the words, and the global index of
    /// the first word's bit 0.
    bits: Option<(&'a [u64], u64)>,
    lookback: &'a [i64],
    t_end: i64,
    lo: u64,
    hi: u64,
    /// Every global index in `[lo, hi)` is selected: all patches share one lookback (fixed
    /// windows, one patch, every patch at `dt_max`) and the range is the tick's own, so the
    /// indices are the range itself, with no bits to keep.
    whole: bool,
    /// Threads besides the calling one that large indices are written on (see [`indices_of`]).
    pool: Option<&'a rayon::ThreadPool>,
}

/// A copy of a selection's runs, so that it outlives the buckets' events (see
/// [`crate::retrieval::lease`]): patch `i`'s run is `events[starts[i]..starts[i + 1]]`.
#[derive(Debug)]
pub(crate) struct CopiedRuns {
    starts: Vec<u32>,
    events: Vec<Event>,
}

impl CopiedRuns {
    /// `events` (in stream order) grouped by patch, `patch_of(event) < patches`, each patch's
    /// run in stream order: a counting sort, as the buckets would hold them.
    pub(crate) fn grouped(events: &[Event], patches: usize, patch_of: impl Fn(&Event) -> usize) -> Self {
        let mut starts = STARTS.take(patches + 1);
        starts.resize(patches + 1, 0);
        events.iter().for_each(|event| starts[patch_of(event) + 1] += 1);
        for patch in 0..patches {
            starts[patch + 1] += starts[patch];
        }
        let mut next = starts[..patches].to_vec();
        let mut grouped = EVENTS.take(events.len());
        grouped.resize(events.len(), Event::default());
        for event in events {
            let slot = &mut next[patch_of(event)];
            grouped[*slot as usize] = *event;
            *slot += 1;
        }
        CopiedRuns { starts, events: grouped }
    }
}

impl Drop for CopiedRuns {
    fn drop(&mut self) {
        EVENTS.give(std::mem::take(&mut self.events));
        STARTS.give(std::mem::take(&mut self.starts));
    }
}

impl<'a> Selection<'a> {
    /// The selection of the partitioner's pending tick: from the buckets, global range
    /// `[lo, hi)`, all of it selected if `whole` (see [`Selection`]).
    pub(crate) fn of_buckets(
        buckets: &'a Buckets,
        lookback: &'a [i64],
        t_end: i64,
        (lo, hi): (u64, u64),
        whole: bool,
    ) -> Self {
        let bits = buckets.selected_words(lo, hi);
        Selection { runs: Runs::Buckets { buckets, ends: None }, bits, lookback, t_end, lo, hi, whole, pool: None }
    }

    /// The selection of a window the partitioner emitted earlier, whose patches' entered
    /// events ended at `ends` (see [`Buckets::ends`]), with its `bits` as the tick had them
    /// (if the buckets kept them).
    pub(crate) fn of_leased(
        buckets: &'a Buckets,
        ends: &'a [u64],
        bits: Option<(&'a [u64], u64)>,
        lookback: &'a [i64],
        t_end: i64,
        (range, whole): ((u64, u64), bool),
    ) -> Self {
        let (lo, hi) = range;
        let runs = Runs::Buckets { buckets, ends: Some(ends) };
        Selection { runs, bits, lookback, t_end, lo, hi, whole, pool: None }
    }

    /// The selection `copy` holds, of the window `[t_end - lookback, t_end)`, with its
    /// `bits` if they are known.
    pub(crate) fn of_copy(
        copy: &'a CopiedRuns,
        bits: Option<(&'a [u64], u64)>,
        lookback: &'a [i64],
        t_end: i64,
        (range, whole): ((u64, u64), bool),
    ) -> Self {
        let (lo, hi) = range;
        let runs = Runs::Flat { starts: &copy.starts, events: &copy.events };
        Selection { runs, bits, lookback, t_end, lo, hi, whole, pool: None }
    }

    /// The runs `events[starts[i]..ends[i]]` of events grouped by patch (a whole recording's,
    /// or one window's), whose global indices lie in `range`.
    pub(crate) fn of_ranges(
        starts: &'a [usize],
        ends: &'a [usize],
        events: &'a [Event],
        lookback: &'a [i64],
        t_end: i64,
        range: (u64, u64),
    ) -> Self {
        let (lo, hi) = range;
        let runs = Runs::Ranges { starts, ends, events };
        Selection { runs, bits: None, lookback, t_end, lo, hi, whole: false, pool: None }
    }

    /// The selection with its large indices written on `pool` as well as the calling thread.
    pub(crate) fn on(self, pool: Option<&'a rayon::ThreadPool>) -> Self {
        Selection { pool, ..self }
    }

    /// The buckets of the pending tick's selection (`None` for any other).
    pub(crate) fn buckets(&self) -> Option<&'a Buckets> {
        match self.runs {
            Runs::Buckets { buckets, ends: None } => Some(buckets),
            _ => None,
        }
    }

    /// The selection's bits, where they are kept ready (see [`Selection`]).
    pub(crate) fn bits(&self) -> Option<(&'a [u64], u64)> {
        self.bits
    }

    /// No selected event lies below global index `lo`, all lie below `hi`: `(lo, hi)`.
    pub(crate) fn range(&self) -> (u64, u64) {
        (self.lo, self.hi)
    }

    /// True if every global index of [`Selection::range`] is selected (see [`Selection`]).
    pub(crate) fn is_whole(&self) -> bool {
        self.whole
    }

    /// Copies the selected events (24 bytes each, contiguous per patch).
    pub(crate) fn copy_runs(&self) -> CopiedRuns {
        // Sized exactly before copying (a growing vector would copy a large window several
        // times over, each time into fresh memory): the first pass steps back over each
        // patch's run and keeps its length, the second finds the run again from that length.
        let patches = self.lookback.len();
        let mut starts = STARTS.take(patches + 1);
        starts.push(0);
        let mut total = 0;
        for patch in 0..patches {
            total += self.patch_events(patch).len();
            // A window of more than 2^32 events would need over 96 GiB for this copy alone.
            starts.push(u32::try_from(total).expect("fewer than 2^32 events in one window"));
        }
        let mut events = EVENTS.take(total);
        for (patch, run) in starts.windows(2).enumerate() {
            let selected = (run[1] - run[0]) as usize;
            if selected > 0 {
                events.extend_from_slice(self.newest_of(patch, selected));
            }
        }
        CopiedRuns { starts, events }
    }

    /// The newest `selected` events of a patch's run, known to select that many.
    #[inline]
    fn newest_of(&self, patch: usize, selected: usize) -> &'a [Event] {
        match self.runs {
            Runs::Buckets { buckets, ends } => buckets.newest_of(patch, ends.map(|ends| ends[patch]), selected),
            _ => self.patch_events(patch),
        }
    }

    /// The selected events of one patch, in time (= stream) order.
    #[inline]
    pub fn patch_events(&self, patch: usize) -> &'a [Event] {
        match self.runs {
            Runs::Buckets { buckets, ends: None } => buckets.pending(patch, self.since(patch)),
            Runs::Buckets { buckets, ends: Some(ends) } => buckets.between(patch, self.since(patch), Some(ends[patch])),
            Runs::Flat { starts, events } => &events[starts[patch] as usize..starts[patch + 1] as usize],
            Runs::Ranges { starts, ends, events } => &events[starts[patch]..ends[patch]],
        }
    }

    /// Calls `visit(patch, event)` for every selected event, patch by patch in row-major
    /// order, each patch's events in time order.
    pub fn for_each(&self, mut visit: impl FnMut(usize, &Event)) {
        for patch in 0..self.lookback.len() {
            self.patch_events(patch).iter().for_each(|event| visit(patch, event));
        }
    }

    /// Window start `T_k - L` of a patch.
    #[inline]
    pub fn since(&self, patch: usize) -> i64 {
        self.t_end - self.lookback[patch]
    }

    pub fn t_end(&self) -> i64 {
        self.t_end
    }

    pub fn lookback(&self) -> &'a [i64] {
        self.lookback
    }

    /// Number of selected events.
    pub fn count(&self) -> usize {
        if self.whole {
            return (self.hi - self.lo) as usize;
        }
        match self.bits {
            Some((words, _)) => ones(words),
            None => {
                self.want_bits();
                (0..self.lookback.len()).map(|patch| self.patch_events(patch).len()).sum()
            }
        }
    }

    /// Asks the buckets this selection reads to keep the bits of later ticks' selections.
    fn want_bits(&self) {
        if let Runs::Buckets { buckets, .. } = self.runs {
            buckets.want_bits();
        }
    }

    /// The selected events as bits in stream order, the global index of bit 0, and their
    /// number: the kept ones if any, else made from the runs, which give the events patch by
    /// patch (the bits put them in stream order without a comparison sort, in O(selected +
    /// span / 64)).
    fn bitmap(&self) -> (Cow<'a, [u64]>, u64, usize) {
        if let Some((words, base)) = self.bits {
            return (Cow::Borrowed(words), base, ones(words));
        }
        self.want_bits();
        let span = self.hi.saturating_sub(self.lo) as usize;
        let mut bits = vec![0u64; span.div_ceil(64)];
        let mut count = 0;
        for patch in 0..self.lookback.len() {
            let run = self.patch_events(patch);
            count += run.len();
            for event in run {
                let bit = (event.global - self.lo) as usize;
                bits[bit / 64] |= 1 << (bit % 64);
            }
        }
        (Cow::Owned(bits), self.lo, count)
    }

    /// [`Selection::indices`], or `None` where the process has no room left for them (a memory
    /// or address-space limit), tried before any is made.
    pub fn try_indices(&self) -> Option<Vec<i64>> {
        let room = |count: usize| has_room_for_output(count.saturating_add(INDICES_SLACK), std::mem::size_of::<i64>());
        if self.whole || self.bits.is_none() {
            // Counted from the range or the runs, before a bitmap of their span is made.
            return room(self.count()).then(|| self.indices());
        }
        // The kept bits counted once, for the check and the indices both.
        let (bits, lo, count) = self.bitmap();
        room(count).then(|| indices_of(&bits, lo, count, self.pool))
    }

    /// [`Selection::records`], or `None` where the process has no room left for them.
    pub fn try_records(&self) -> Option<Vec<u8>> {
        let room = |count: usize| has_room_for_output(count, EVENT_RECORD_SIZE);
        if self.whole || self.bits.is_none() {
            return room(self.count()).then(|| self.records());
        }
        let bitmap = self.bitmap();
        room(bitmap.2).then(|| self.records_of(bitmap))
    }

    /// Global indices of the selected events, ascending.
    pub fn indices(&self) -> Vec<i64> {
        if self.whole {
            return (self.lo as i64..self.hi as i64).collect();
        }
        let (bits, lo, count) = self.bitmap();
        indices_of(&bits, lo, count, self.pool)
    }

    /// Writes the global indices of the selected events, ascending, to the front of `out`
    /// and returns how many (the rest of `out` is left as it was); `Err(count)`, with nothing
    /// written, where `out` holds fewer than the `count` selected. A stream that reads every
    /// window's indices into one reused buffer writes warm memory, where each new `Vec` of
    /// [`Selection::indices`] may land in fresh pages the kernel must zero.
    pub fn indices_into(&self, out: &mut [i64]) -> Result<usize, usize> {
        if self.whole {
            let count = (self.hi - self.lo) as usize;
            let out = out.get_mut(..count).ok_or(count)?;
            for (slot, index) in out.iter_mut().zip(self.lo as i64..) {
                *slot = index;
            }
            return Ok(count);
        }
        let (bits, lo, count) = self.bitmap();
        // Cut to the indices, so that no slot past them is written (see [`word_indices`]).
        let out = out.get_mut(..count).ok_or(count)?;
        fill_indices(&bits, lo, count, self.pool, out);
        Ok(count)
    }

    /// The selected events in stream order as packed `EVENT_DTYPE` records
    /// ([`EVENT_RECORD_SIZE`] bytes each).
    pub fn records(&self) -> Vec<u8> {
        self.records_of(match self.whole {
            // The whole range: each event's rank is its offset in it.
            true => (Cow::Borrowed(&[][..]), self.lo, (self.hi - self.lo) as usize),
            false => self.bitmap(),
        })
    }

    /// The records of a selection counted in `bitmap` (see [`Selection::bitmap`]; no words
    /// for a whole range). Each event goes straight to its rank: its offset in a whole range,
    /// else its rank in the bitmap (a prefix count per 64-bit word plus a popcount).
    fn records_of(&self, (bits, lo, count): (Cow<'a, [u64]>, u64, usize)) -> Vec<u8> {
        let mut before = Vec::with_capacity(bits.len());
        let mut running = 0;
        for &word in bits.iter() {
            before.push(running);
            running += word.count_ones() as usize;
        }
        let mut records = vec![0u8; count * EVENT_RECORD_SIZE];
        let whole = self.whole;
        self.for_each(|_, event| {
            let bit = (event.global - lo) as usize;
            let rank = match whole {
                true => bit,
                false => before[bit / 64] + (bits[bit / 64] & ((1u64 << (bit % 64)) - 1)).count_ones() as usize,
            };
            write_record(
                &mut records[rank * EVENT_RECORD_SIZE..][..EVENT_RECORD_SIZE],
                event.x,
                event.y,
                event.t,
                event.p,
            );
        });
        records
    }
}

/// The indices of the `count` set bits of `bits`, bit 0 being global index `lo`. Many of them
/// are written in parts of about equal counts, one per thread of `pool` and one on the calling
/// thread, each into its own stretch of the output: a window's indices are the largest output
/// of a tick, and would be written on one thread while the others wait.
fn indices_of(bits: &[u64], lo: u64, count: usize, pool: Option<&rayon::ThreadPool>) -> Vec<i64> {
    // The slack past the last index (see [`word_indices`]) is written too, then cut off.
    let mut indices = vec![0i64; count + INDICES_SLACK];
    fill_indices(bits, lo, count, pool, &mut indices);
    indices.truncate(count);
    indices
}

/// [`indices_of`] written to the front of `out`, which holds at least `count`; past them, up
/// to [`INDICES_SLACK`] slots may be written too.
fn fill_indices(bits: &[u64], lo: u64, count: usize, pool: Option<&rayon::ThreadPool>, out: &mut [i64]) {
    match pool.filter(|_| count >= PARALLEL_INDICES) {
        None => write_indices(bits, lo, out),
        Some(pool) => {
            let parts = pool.current_num_threads() + 1;
            let (mut words, mut base, mut out) = (bits, lo, out);
            pool.in_place_scope(|scope| {
                for _ in 1..parts {
                    let (len, set) = words_holding(words, count / parts);
                    let (mine, later) = words.split_at(len);
                    let (into, after) = std::mem::take(&mut out).split_at_mut(set);
                    scope.spawn(move |_| write_indices(mine, base, into));
                    (words, base, out) = (later, base + 64 * len as u64, after);
                }
                write_indices(words, base, out);
            });
        }
    }
}

/// How many of the first words of `words` it takes for their set bits to reach `share` (all
/// of them if they hold fewer), and how many set bits those hold.
fn words_holding(words: &[u64], share: usize) -> (usize, usize) {
    let (mut len, mut set) = (0, 0);
    while len < words.len() && set < share {
        set += words[len].count_ones() as usize;
        len += 1;
    }
    (len, set)
}

/// Writes the positions of the set bits of `words` plus `base`, ascending, to the front of
/// `out`, which holds them. Where `out` has [`UNROLLED`] slots to spare past a word's, the
/// word goes by [`word_indices`]; the last words of a part without that slack, bit by bit.
fn write_indices(words: &[u64], base: u64, out: &mut [i64]) {
    let mut written = 0;
    for (word_index, &word) in words.iter().enumerate() {
        if word == 0 {
            continue;
        }
        let base = (base + word_index as u64 * 64) as i64;
        if out.len() - written >= word.count_ones() as usize + UNROLLED {
            written += word_indices(word, base, &mut out[written..]);
            continue;
        }
        let mut rest = word;
        while rest != 0 {
            out[written] = base + i64::from(rest.trailing_zeros());
            rest &= rest - 1;
            written += 1;
        }
    }
}

/// Set bits in `words`.
fn ones(words: &[u64]) -> usize {
    words.iter().map(|word| word.count_ones() as usize).sum()
}

/// Writes the positions of `word`'s set bits plus `base`, ascending, to the front of `out`,
/// and returns how many; `out` must hold [`UNROLLED`] slots past them, which may be written
/// too. Branch-light, since how many bits a word has is data (a sparse window's words hold a
/// few, a dense one's all 64): a word of at most 8 has 8 written unconditionally; a full one
/// is a ramp; any other is written a byte at a time from a table of each byte's bit
/// positions, 8 slots per byte whatever it holds.
#[inline]
fn word_indices(word: u64, base: i64, out: &mut [i64]) -> usize {
    let set = word.count_ones() as usize;
    if set <= UNROLLED {
        let mut rest = word;
        for slot in &mut out[..UNROLLED] {
            *slot = base + i64::from(rest.trailing_zeros());
            rest &= rest.wrapping_sub(1);
        }
    } else if word == u64::MAX {
        // A run of 64 events all selected: most words of a window over a busy stretch.
        for (slot, offset) in out[..64].iter_mut().zip(0..) {
            *slot = base + offset;
        }
    } else {
        let mut written = 0;
        for (byte, value) in word.to_le_bytes().into_iter().enumerate() {
            let (positions, set) = &BYTE_BITS[usize::from(value)];
            let base = base + 8 * byte as i64;
            for (slot, &position) in out[written..written + UNROLLED].iter_mut().zip(positions) {
                *slot = base + i64::from(position);
            }
            written += usize::from(*set);
        }
    }
    set
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Indices from the bitmap equal the sorted globals, for words with 0, 1, 8, 9 and all 64
    /// bits set (the unrolled extraction writes 8 per word unconditionally), from the runs,
    /// from kept bits and, tried for room, the same.
    #[test]
    fn indices_are_the_sorted_globals_at_any_density() {
        let lo = 1_000;
        let mut globals: Vec<u64> = (lo..lo + 64).collect(); // a full word
        globals.extend((lo + 64..lo + 128).step_by(7)); // 10 in a word
        globals.extend((lo + 128..lo + 192).step_by(8)); // 8 in a word
        globals.push(lo + 200); // then one, then an empty word
        globals.extend((lo + 320..lo + 384).step_by(2));
        globals.extend((lo + 384..lo + 448).step_by(4)); // 16 in a word
        globals.extend((lo + 448..lo + 512).step_by(7).take(9)); // 9 in a word

        // Two patches, interleaved in stream order: even positions in patch 0, odd in patch 1.
        let (even, odd): (Vec<_>, Vec<_>) = globals.iter().enumerate().partition(|(i, _)| i % 2 == 0);
        let event = |&(_, &global): &(usize, &u64)| Event { t: 5, global, x: 0, y: 0, p: 1 };
        let mut events: Vec<Event> = even.iter().map(event).collect();
        events.extend(odd.iter().map(event));
        let copy = CopiedRuns { starts: vec![0, even.len() as u32, globals.len() as u32], events };
        let lookback = [10, 10];
        let selection = Selection::of_copy(&copy, None, &lookback, 10, ((lo, lo + 512), false));
        let expected: Vec<i64> = globals.iter().map(|&global| global as i64).collect();
        assert_eq!(selection.indices(), expected);
        assert_eq!(selection.count(), globals.len());

        // The same selection with its bits kept (from a word boundary), and a whole range: the
        // tried outputs, counted once from the bits, equal the plain ones on every path.
        let base = lo - lo % 64;
        let mut words = vec![0u64; (lo + 512 - base).div_ceil(64) as usize];
        for &global in &globals {
            words[((global - base) / 64) as usize] |= 1 << ((global - base) % 64);
        }
        let kept = Selection::of_copy(&copy, Some((&words, base)), &lookback, 10, ((lo, lo + 512), false));
        assert_eq!(kept.records(), selection.records());
        for selection in [&selection, &kept] {
            assert_eq!(selection.try_indices(), Some(expected.clone()));
            assert_eq!(selection.try_records(), Some(selection.records()));
        }
        let run = (lo..lo + 70).map(|global| Event { t: 5, global, x: 0, y: 0, p: 1 }).collect();
        let whole_copy = CopiedRuns { starts: vec![0, 70], events: run };
        let whole = Selection::of_copy(&whole_copy, None, &lookback[..1], 10, ((lo, lo + 70), true));
        assert_eq!(whole.try_indices(), Some((lo as i64..lo as i64 + 70).collect()));
        assert_eq!(whole.try_records().map(|records| records.len()), Some(70 * EVENT_RECORD_SIZE));
        assert_eq!(whole.try_records(), Some(whole.records()));
    }

    /// Indices written in parts, on a pool of one to three threads besides the calling one,
    /// equal those written on the calling thread alone and the set bits' positions: words of
    /// any fill (parts end inside a word's run of full words, or right after an empty one),
    /// counts from one to thousands.
    #[test]
    fn indices_in_parts_equal_those_on_one_thread() {
        let mut random = crate::testing::xorshift();
        let pools: Vec<_> = (1..=3).map(|n| rayon::ThreadPoolBuilder::new().num_threads(n).build().unwrap()).collect();
        for len in [1, 2, 3, 7, 40, 300] {
            for most in [1, 8, 9, 33, 64] {
                let words: Vec<u64> = (0..len)
                    .map(|_| match random() % (most + 2) {
                        0 => 0,
                        bits if bits > most => u64::MAX,
                        bits => {
                            let mut word = 0u64;
                            while word.count_ones() < bits as u32 {
                                word |= 1 << (random() % 64);
                            }
                            word
                        }
                    })
                    .collect();
                let lo = random() % (1 << 40);
                let expected: Vec<i64> = (0..64 * len as u64)
                    .filter(|&bit| words[(bit / 64) as usize] >> (bit % 64) & 1 == 1)
                    .map(|bit| (lo + bit) as i64)
                    .collect();
                let count = ones(&words);
                assert_eq!(indices_of(&words, lo, count, None), expected, "{len} words, at most {most} bits");
                for pool in &pools {
                    let threads = pool.current_num_threads() + 1;
                    assert_eq!(indices_of(&words, lo, count, Some(pool)), expected, "{len} words on {threads} threads");
                }
            }
        }
    }

    /// Each of the three ways a word's indices are written gives its set bits, at densities
    /// from none to all 64 bits, with every byte value among them, and writes no further than
    /// the slack past them.
    #[test]
    fn word_indices_are_the_set_bits_at_every_density() {
        let mut random = crate::testing::xorshift();
        let mut bytes_seen = [false; 256];
        for bits in 0..=64u32 {
            for _ in 0..200 {
                // `bits` distinct positions, drawn at random.
                let mut word = 0u64;
                while word.count_ones() < bits {
                    word |= 1 << (random() % 64);
                }
                word.to_le_bytes().iter().for_each(|&byte| bytes_seen[usize::from(byte)] = true);
                let base = (random() % (1 << 40)) as i64;
                let expected: Vec<i64> = (0..64).filter(|bit| word >> bit & 1 == 1).map(|bit| base + bit).collect();
                // Exactly the slack past them: a write beyond it would panic.
                let mut out = vec![-1i64; expected.len() + UNROLLED];
                assert_eq!(word_indices(word, base, &mut out), expected.len(), "{word:#x}");
                assert_eq!(&out[..expected.len()], &expected[..], "{word:#x}");
            }
        }
        assert!(bytes_seen.iter().all(|&seen| seen), "every byte value was drawn");
    }
}
